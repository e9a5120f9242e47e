"""A figure written as an opaque PNG: RGB, no alpha channel.

Matplotlib writes RGBA PNGs. The report's figures have an opaque white background, so their
alpha channel is 255 everywhere and carries nothing, but it costs twice: the files are larger,
and pdflatex cannot copy an RGBA PNG's compressed data into the PDF as it is. It splits off the
alpha channel and recompresses the image, which took 1.7 of the 1.9 s of compiling the p10
report section. An RGB PNG of the same pixels is copied as it is (0.2 s).
"""

from __future__ import annotations

import io
from pathlib import Path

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
    from PIL import Image, PngImagePlugin

    buf = io.BytesIO()
    # compress_level 0: this PNG is only decoded again below, so not compressing it is cheaper
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches=bbox_inches, pil_kwargs={"compress_level": 0})
    buf.seek(0)
    with Image.open(buf) as rgba:
        rgba.load()
        text, phys = dict(rgba.text), rgba.info.get("dpi")
        if rgba.mode == "RGBA" and rgba.getchannel("A").getextrema()[0] < 255:
            rgba = Image.alpha_composite(Image.new("RGBA", rgba.size, (255, 255, 255, 255)), rgba)
        rgb = rgba.convert("RGB")
    info = PngImagePlugin.PngInfo()
    for key, value in text.items():  # matplotlib's Software entry
        info.add_text(key, value)
    path = Path(path)
    rgb.save(path, format="PNG", pnginfo=info, **({"dpi": phys} if phys else {}))
    return path
