"""The transducer-offset figure (notebook 05): the offset of the transducer from the GPS antenna
(starboard, forward) with its 1- and 2-SE ellipses."""

from __future__ import annotations

import matplotlib
import numpy as np

from adcpkit.report.figures.axes import EDITED_COLOR, FONT, new_figure, style_axes

__all__ = ["transducer_offset_figure"]


def transducer_offset_figure(offset, *, fig=None) -> matplotlib.figure.Figure:
    """The transducer offset (starboard, forward) relative to the GPS antenna: the geometry
    (left, antenna at the origin) and a zoom on the estimate with its 1- and 2-SE ellipses
    (right), for a :class:`~adcpkit.stages.offset.TransducerOffset`.

    Parameters
    ----------
    offset : TransducerOffset
        Result of :func:`adcpkit.stages.offset.transducer_offset`.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default a new one).
    """
    fig = new_figure(fig, 3.2)
    ax, ax_z = fig.subplots(1, 2)
    ax.plot([0], [0], marker="^", color="k", ls="none", label="GPS antenna")
    if offset.usable:
        sx, sy, r = offset.starboard_se_m, offset.forward_se_m, offset.correlation
        r = 0.0 if not np.isfinite(r) else r
        cov = np.array([[sx * sx, r * sx * sy], [r * sx * sy, sy * sy]])
        vals, vecs = np.linalg.eigh(cov)
        t = np.linspace(0, 2 * np.pi, 100)
        circle = np.stack([np.cos(t), np.sin(t)])
        lab = f"transducer ({offset.starboard_m:.1f} ± {sx:.1f}, {offset.forward_m:.1f} ± {sy:.1f}) m"
        for a in (ax, ax_z):
            a.plot([offset.starboard_m], [offset.forward_m], "o", color=EDITED_COLOR, ms=4,
                   label=lab if a is ax else None)
        if not offset.significant:  # where "no offset" sits against the ellipses
            ax_z.plot([0], [0], marker="^", color="k", ls="none", label="no offset")
        for k, ls in ((1, "-"), (2, "--")):
            e = vecs @ (k * np.sqrt(np.maximum(vals, 0))[:, None] * circle)
            ax_z.plot(offset.starboard_m + e[0], offset.forward_m + e[1], ls=ls, lw=0.8, color=EDITED_COLOR,
                      label=f"{k} SE")
        span = max(abs(offset.starboard_m), abs(offset.forward_m)) * 1.2 + 5
        zs = 3 * max(sx, sy)
        if not offset.significant:  # the zoom shows the origin too
            zs = max(zs, 1.15 * max(abs(offset.starboard_m), abs(offset.forward_m)))
        ax_z.set_xlim(offset.starboard_m - zs, offset.starboard_m + zs)
        ax_z.set_ylim(offset.forward_m - zs, offset.forward_m + zs)
        ax_z.legend(fontsize=FONT["legend"], loc="upper right", framealpha=0.8)
    else:
        ax_z.text(0.5, 0.5, "weak signal: no estimate", transform=ax_z.transAxes, ha="center",
                  fontsize=FONT["label"])
        span = 10.0
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    for a in (ax, ax_z):
        a.set_aspect("equal", adjustable="box")
        a.set_xlabel("starboard [m]", fontsize=FONT["label"])
        style_axes(a)
    ax.set_ylabel("forward [m]", fontsize=FONT["label"])
    ax.legend(fontsize=FONT["legend"], loc="upper left", framealpha=0.8)
    test = ""
    if offset.usable and np.isfinite(offset.p_value):
        p = "p < 0.001" if offset.p_value < 0.001 else f"p = {offset.p_value:.2g}"
        test = f"\n(joint test of no offset: {p})"
    ax.set_title(f"{offset.method} fit, {offset.n_turns} turns: {offset.strength}{test}", fontsize=FONT["title"],
                 loc="left", pad=3)
    ax_z.set_title("zoom on the estimate", fontsize=FONT["title"], loc="left", pad=3)
    return fig
