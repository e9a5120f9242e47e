"""The calibration section as a LaTeX document (pdflatex, booktabs, graphicx) and its PDF.

The tables are the run folder's booktabs tabulars (``tables/table3.tex``, ``table4.tex``, as
:func:`adcpkit.report.tables.latex_table` wrote them), put in table floats with captions and
scaled down to the text width when wider; the figures are the run folder's PNGs, referenced
relative to ``report/`` (``../figures/...``), so that the ``.tex`` compiles where it is.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from adcpkit.report.section_text import TABLES, Paragraph, RunRecord
from adcpkit.report.tables import latex_text

__all__ = ["latex_source", "compile_pdf", "LatexError", "PDFLATEX_TIMEOUT_S"]

PDFLATEX_TIMEOUT_S = 120
"""Longest a pdflatex pass may take, s."""


class LatexError(RuntimeError):
    """pdflatex failed; the message holds the first error of its log."""


_PREAMBLE = r"""\documentclass[11pt,a4paper]{article}
\usepackage{textcomp}
\usepackage{booktabs}
\usepackage{graphicx}
\usepackage{caption}
\usepackage[margin=2.2cm]{geometry}
\captionsetup{font=small,labelfont=bf}
\newsavebox{\adcptablebox}
\newcommand{\fittable}[1]{\sbox{\adcptablebox}{#1}%
  \ifdim\wd\adcptablebox>\linewidth\resizebox{\linewidth}{!}{\usebox{\adcptablebox}}%
  \else\usebox{\adcptablebox}\fi}
"""


_MORE_SYMBOLS = {"χ": r"$\chi$", "“": "``", "”": "''", "…": r"\dots{}", "×": r"$\times$"}


#: Formulas of the section's text (section_text.FORMULAS) typeset as math.
_FORMULA_TEX = {"Uc = A·e^(iφ)·U": r"$U_c = A\,e^{i\varphi}\,U$", "A·e^(iφ)·BT": r"$A\,e^{i\varphi}\cdot\mathrm{BT}$",
                "U = u + iv": r"$U = u + iv$", "100·(A − 1)": r"$100\,(A - 1)$"}


def _tex(text: str) -> str:
    """:func:`adcpkit.report.tables.latex_text`, the formulas as math and the few symbols of
    the section's text that latex_text leaves."""
    marks = {f"FORMULA{i}X": tex for i, tex in enumerate(_FORMULA_TEX.values())}
    for mark, formula in zip(marks, _FORMULA_TEX):
        text = text.replace(formula, mark)
    out = latex_text(text)
    for mark, tex in marks.items():
        out = out.replace(mark, tex)
    for sym, tex in _MORE_SYMBOLS.items():
        out = out.replace(sym, tex)
    return out.replace("$$", "")


def _tabular(tex: str) -> str:
    """The ``tabular`` environment of a table file (a bare tabular or one inside a float)."""
    m = re.search(r"\\begin\{tabular\}.*?\\end\{tabular\}", tex, flags=re.S)
    return m.group(0) if m else tex


def latex_source(rec: RunRecord, paragraphs: list[Paragraph], *, title: str, meta: str,
                 figure_dir: str = "../figures") -> str:
    """The section as a pdflatex document.

    Parameters
    ----------
    rec, paragraphs : RunRecord, list of Paragraph
        What to render, as for :func:`adcpkit.report.section_html.html_page`.
    title, meta : str
        Title and a line under it (run id, software version).
    figure_dir : str, keyword-only
        Path of the figures relative to the ``.tex`` file.
    """
    out = [_PREAMBLE, rf"\title{{{_tex(title)}}}", rf"\date{{{_tex(meta)}}}", r"\author{}",
           r"\begin{document}", r"\maketitle"]
    last = None
    for p in paragraphs:
        if p.heading != last:
            out.append(rf"\subsection*{{{_tex(p.heading)}}}")
            last = p.heading
        out.append(_tex(p.text) + "\n")
    for entry in TABLES:
        if entry.stem in rec.tables:
            out += [r"\begin{table}[htbp]", r"\centering", r"\small",
                    rf"\setcounter{{table}}{{{entry.number - 1}}}",
                    rf"\caption{{{_tex(entry.caption)}}}", rf"\label{{tab:{entry.stem}}}",
                    r"\fittable{" + _tabular(rec.tables[entry.stem][1]).strip() + "}", r"\end{table}", ""]
    for entry, path in rec.figures:
        out += [r"\begin{figure}[htbp]", r"\centering",
                rf"\includegraphics[width=\linewidth,height=0.62\textheight,keepaspectratio]{{{figure_dir}/{path.name}}}",
                rf"\caption{{\textbf{{{_tex(entry.title)}.}} {_tex(entry.caption)}}}",
                rf"\label{{fig:{entry.stem}}}", r"\end{figure}", ""]
    out.append(r"\end{document}")
    return "\n".join(out) + "\n"


def compile_pdf(tex_path: Path, *, pdflatex: str | None = None) -> tuple[Path, int]:
    """Compile `tex_path` with pdflatex in its folder; return the PDF's path and its pages.

    The auxiliary files are removed; the log is kept (``.log``) only when pdflatex fails.

    Parameters
    ----------
    tex_path : pathlib.Path
        The ``.tex`` file.
    pdflatex : str, keyword-only
        The pdflatex executable (default: found on PATH).

    Raises
    ------
    FileNotFoundError
        No pdflatex.
    LatexError
        pdflatex failed (the first error of its log in the message) or took longer than
        :data:`PDFLATEX_TIMEOUT_S`.
    """
    exe = pdflatex or shutil.which("pdflatex")
    if not exe:
        raise FileNotFoundError("pdflatex is not installed (Debian: apt-get install texlive-latex-recommended)")
    tex_path = Path(tex_path)
    cmd = [exe, "-interaction=nonstopmode", "-halt-on-error", "-file-line-error", tex_path.name]
    try:
        proc = subprocess.run(cmd, cwd=tex_path.parent, capture_output=True, text=True, errors="replace",
                              timeout=PDFLATEX_TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise LatexError(f"pdflatex took longer than {PDFLATEX_TIMEOUT_S} s on {tex_path}") from None
    log = tex_path.with_suffix(".log")
    pdf = tex_path.with_suffix(".pdf")
    for suffix in (".aux", ".out"):
        tex_path.with_suffix(suffix).unlink(missing_ok=True)
    if proc.returncode != 0 or not pdf.exists():
        lines = (log.read_text(errors="replace") if log.exists() else proc.stdout).splitlines()
        first = next((ln for ln in lines if ln.startswith("!") or ": error" in ln.lower()
                      or re.match(r".*:\d+: ", ln)), "no error line in the log")
        raise LatexError(f"pdflatex failed on {tex_path}: {first.strip()} (see {log})")
    log.unlink(missing_ok=True)
    pages = re.search(r"Output written on .*?\((\d+) pages?", proc.stdout.replace("\n", ""))
    return pdf, int(pages.group(1)) if pages else 0
