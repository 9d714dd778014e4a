"""``python -m uah_jax.cli``: the same as the ``uah-jax`` console script."""

import sys

from uah_jax.cli import main

sys.exit(main())
