"""Compact figures for Jupyter notebooks: PNGs quantised to a 256-colour palette.

The library's maps (terrain shading, probability images) make large true-colour PNGs,
and a notebook stores every figure it shows. :func:`figure_png` renders a figure as a
palette PNG, about a third of the size at the same resolution; :func:`compact_figures`
makes IPython show every matplotlib figure that way, so an executed notebook stays small
enough to read on a repository page. Nothing here runs JAX.
"""

from __future__ import annotations

import io

from uah_jax._checks import check_int

__all__ = ["figure_png", "compact_figures"]


def figure_png(fig, *, dpi: float = 90, colors: int = 256) -> bytes:
    """``fig`` as a PNG with a palette of at most ``colors`` colours.

    The figure is drawn with matplotlib's Agg renderer at ``dpi`` with a tight bounding
    box (as IPython's inline backend does), composited over white, and quantised with
    Pillow's fast octree (on the library's maps, with their few flat colours, faster than
    median cut, with a smaller file and a smaller colour error).

    Args:
        fig: a matplotlib ``Figure``.
        dpi: resolution.
        colors: palette size, 2 to 256.

    Returns:
        The PNG file's bytes (a ``P``-mode image).

    Raises:
        ValueError: if ``colors`` is not in 2..256.
    """
    from PIL import Image

    check_int("colors", colors, 2, 256)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    buf.seek(0)
    rgba = Image.open(buf).convert("RGBA")
    rgb = Image.alpha_composite(Image.new("RGBA", rgba.size, "white"), rgba).convert("RGB")
    out = io.BytesIO()
    rgb.quantize(colors, method=Image.Quantize.FASTOCTREE).save(out, format="png",
                                                                 optimize=True)
    return out.getvalue()


def compact_figures(dpi: float = 90, colors: int = 256, shell=None) -> bool:
    """Makes IPython show matplotlib figures as palette PNGs (:func:`figure_png`).

    Call it in a notebook's first cell, after ``%matplotlib inline``: the figures that
    the inline backend shows at the end of a cell, and a ``Figure`` returned as a
    cell's value, are then stored as ``image/png`` outputs of about a third of the
    usual size.

    Args:
        dpi: resolution of the PNGs.
        colors: palette size, 2 to 256.
        shell: the IPython shell (default: the running one).

    Returns:
        ``True`` if a shell was found and its PNG formatter now renders figures this
        way; ``False`` outside IPython (nothing changes).

    Raises:
        ValueError: if ``colors`` is not in 2..256.
    """
    from matplotlib.figure import Figure

    check_int("colors", colors, 2, 256)
    if shell is None:
        try:
            from IPython import get_ipython
        except ImportError:
            return False
        shell = get_ipython()
        if shell is None:
            return False
    png = shell.display_formatter.formatters["image/png"]
    png.for_type(Figure, lambda fig: figure_png(fig, dpi=dpi, colors=colors))
    return True
