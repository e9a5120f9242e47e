"""The calibration section of a cruise report, written from a run folder in one call.

``adcpkit report RUN_DIR`` and ``adcpkit.report(RUN_DIR)`` (the :mod:`adcpkit.report` package
is callable; it calls :func:`write_report`) write ``RUN_DIR/report/``:

- ``calibration.html``: one self-contained page (images inlined, no script, no external
  resource), readable offline;
- ``calibration.tex`` and, when pdflatex is installed, ``calibration.pdf``.

Both hold the same text (:mod:`~adcpkit.report.section_text`: what was done, the final A and
φ with their SEs and sources, the consistency test, the check after rotation, the values for
the acquisition system, the warnings), Tables 3 and 4 and the figures with captions. The run
folder's other files are only read. ``adcpkit run`` and ``adcpkit demo`` write the report at
their end.
"""

from __future__ import annotations

import json
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

from adcpkit.exceptions import AdcpkitWarning
from adcpkit.report.section_html import html_page
from adcpkit.report.section_latex import compile_pdf, latex_source
from adcpkit.report.section_text import read_run_folder, section_paragraphs

__all__ = ["write_report", "ReportFiles", "ReportWarning", "REPORT_DIR"]

REPORT_DIR = "report"
"""Folder of the report inside a run folder."""


class ReportWarning(AdcpkitWarning):
    """The report was written without one of its parts (no pdflatex: no PDF)."""


@dataclass(frozen=True)
class ReportFiles:
    """The files :func:`write_report` wrote.

    Attributes
    ----------
    html, tex : pathlib.Path
        ``report/calibration.html`` and ``report/calibration.tex``.
    pdf : pathlib.Path or None
        ``report/calibration.pdf``; None when pdflatex is not installed or ``pdf=False``.
    pdf_pages : int
        Pages of the PDF (0 without one).
    """

    html: Path
    tex: Path
    pdf: Path | None
    pdf_pages: int = 0


def _meta(run_dir: Path, summary: dict) -> str:
    man = {}
    if (run_dir / "manifest.json").exists():
        try:
            man = json.loads((run_dir / "manifest.json").read_text())
        except json.JSONDecodeError:
            man = {}
    version = (man.get("versions") or {}).get("adcpkit")
    when = str(man.get("ended_utc") or "")[:16].replace("T", " ")
    parts = [f"run {summary.get('run_id', run_dir.name)}", f"input {summary.get('cruise', '?')}"]
    if when:
        parts.append(f"processed {when} UTC")
    if version:
        parts.append(f"adcpkit {version}")
    return ", ".join(parts)


def write_report(run_dir, *, pdf: bool = True) -> ReportFiles:
    """Write the calibration section of a complete run folder to ``run_dir/report/``.

    Parameters
    ----------
    run_dir : path
        A run folder written by ``adcpkit run`` or ``adcpkit demo``.
    pdf : bool, keyword-only
        Also compile ``calibration.pdf`` with pdflatex (default True; without pdflatex on PATH
        the ``.tex`` is written and a :class:`ReportWarning` says so).

    Returns
    -------
    ReportFiles
        The paths written.

    Raises
    ------
    adcpkit.report.section_text.ReportInputError
        Not a complete run folder.
    adcpkit.report.section_latex.LatexError
        pdflatex failed (the HTML and the ``.tex`` are written first and stay).
    """
    rec = read_run_folder(run_dir)
    paragraphs = section_paragraphs(rec)
    title = f"ADCP calibration, cruise {rec.cruise_id}"
    meta = _meta(rec.run_dir, rec.summary)
    out = rec.run_dir / REPORT_DIR
    out.mkdir(exist_ok=True)
    html_path = out / "calibration.html"
    html_path.write_text(html_page(rec, paragraphs, title=title, meta=meta), encoding="utf-8")
    tex_path = out / "calibration.tex"
    tex_path.write_text(latex_source(rec, paragraphs, title=title, meta=meta), encoding="utf-8")
    pdf_path, pages = None, 0
    (out / "calibration.pdf").unlink(missing_ok=True)  # never a PDF of an earlier report beside this one
    if pdf:
        if shutil.which("pdflatex"):
            pdf_path, pages = compile_pdf(tex_path)
        else:
            warnings.warn(f"pdflatex is not installed: wrote {tex_path} but no PDF (Debian: apt-get install "
                          "texlive-latex-recommended texlive-latex-extra)", ReportWarning, stacklevel=2)
    return ReportFiles(html=html_path, tex=tex_path, pdf=pdf_path, pdf_pages=pages)
