"""Planning on top of the paper's optimisers: is a plan safe and flyable (``assess``)."""

from uah_jax.plan.assess import Assessment, assess

__all__ = ["Assessment", "assess"]
