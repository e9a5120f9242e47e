"""A figure written as an opaque PNG: RGB, no alpha channel.

Matplotlib writes RGBA PNGs. Here the figure is rendered to raw RGBA pixels (``savefig``'s
"rgba" format: no PNG is encoded and decoded on the way) and written by Pillow as RGB. The report's figures have an opaque white background, so their
alpha channel is 255 everywhere and carries nothing, but it costs twice: the files are larger,
and pdflatex cannot copy an RGBA PNG's compressed data into the PDF as it is. It splits off the
alpha channel and recompresses the image, which took 1.7 of the 1.9 s of compiling the p10
report section. An RGB PNG of the same pixels is copied as it is (0.2 s).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

__all__ = ["write_png"]


def write_png(fig, path, *, dpi: float, bbox_inches=None) -> Path:
    """Write `fig` to `path` as an RGB PNG of the pixels matplotlib renders.

    Pixels with an alpha below 255 (a figure or axes with a transparent face colour) are
    composited over white first, as a viewer shows them on a white page.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; not modified.
    path : str or path-like
        The ``.png`` file written.
    dpi : float, keyword-only
        Pixels per inch of figure size, 1/inch.
    bbox_inches : matplotlib.transforms.Bbox or "tight" or None, keyword-only
        The part of the figure written, inch (as :meth:`~matplotlib.figure.Figure.savefig`).

    Returns
    -------
    pathlib.Path
        `path`.
    """
    import matplotlib
    from PIL import Image, PngImagePlugin

    rgba = _rendered_rgba(fig, dpi, bbox_inches)
    if rgba is None:  # the size of the raw pixels was not what the box gives: decode a PNG
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches=bbox_inches, pil_kwargs={"compress_level": 1})
        buf.seek(0)
        with Image.open(buf) as png:
            rgba = np.asarray(png.convert("RGBA"))
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    path = Path(path)
    Image.fromarray(_opaque(rgba), "RGB").save(path, format="PNG", pnginfo=info, dpi=(dpi, dpi))
    return path


def _rendered_rgba(fig, dpi, bbox_inches):
    """The RGBA pixels ``savefig(format="rgba")`` renders, as a (rows, columns, 4) array; None
    when their count does not match the size the box gives (the caller decodes a PNG)."""
    from matplotlib.transforms import Bbox

    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi, bbox_inches=bbox_inches)
    raw = np.frombuffer(buf.getbuffer(), np.uint8)
    if isinstance(bbox_inches, Bbox):
        width_in, height_in = bbox_inches.width, bbox_inches.height
    elif bbox_inches is None:
        width_in, height_in = fig.get_size_inches()
    else:
        return None
    # matplotlib's Agg renderer truncates the canvas size to whole pixels (a product in its
    # transform may land a pixel either side of this one): the one size that fits, or none
    w0, h0 = int(width_in * dpi), int(height_in * dpi)
    sizes = [(w, h) for w in (w0 - 1, w0, w0 + 1) for h in (h0 - 1, h0, h0 + 1)
             if w > 0 and h > 0 and w * h * 4 == raw.size]
    if len(sizes) != 1:
        return None
    w, h = sizes[0]
    return raw.reshape(h, w, 4)


def _opaque(rgba: np.ndarray) -> np.ndarray:
    """RGB of RGBA pixels over white (alpha 255: the RGB as it is)."""
    alpha = rgba[..., 3:4]
    if (alpha == 255).all():
        return np.ascontiguousarray(rgba[..., :3])
    a = alpha.astype(np.float64) / 255.0
    return np.round(rgba[..., :3] * a + 255.0 * (1.0 - a)).astype(np.uint8)
