"""Everything that renders a result: figures, tables, CODAS-format text, summaries, and the
calibration section of a cruise report.

- :mod:`~adcpkit.report.figures`: the cruise-report figures, one module per stage
  (``*_figure`` functions);
- :mod:`~adcpkit.report.tables`: Tables 3 and 4 and the summary table (CSV, Markdown, LaTeX);
- :mod:`~adcpkit.report.codas`: the CODAS-format text files (``ens_hcorr.asc``,
  ``btcaluv.out``, ``.cal``, ``adcpcal.out``, ...);
- :mod:`~adcpkit.report.history`: the calibration history written out (CSV, Markdown,
  netCDF, trend figures);
- :mod:`~adcpkit.report.summary`: one-paragraph text summaries of a cruise and its truth;
- :mod:`~adcpkit.report.section`: the calibration section of a cruise report from a run folder
  (HTML, LaTeX, PDF), with its text (:mod:`~adcpkit.report.section_text`) and renderers
  (:mod:`~adcpkit.report.section_html`, :mod:`~adcpkit.report.section_latex`).

The package itself is callable: ``adcpkit.report(run_dir)`` is
:func:`adcpkit.report.section.write_report` (``adcpkit report RUN_DIR`` on the command line), so
that the one call a user needs has the name of what it makes, while ``adcpkit.report.tables``
and the other modules stay where they are.

The stages never import this package: it reads their result objects.
"""

import sys
import types

from adcpkit._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "markdown_table": "tables", "latex_table": "tables", "table3": "tables", "table4": "tables",
    "cruise_summary": "summary", "format_estimate": "summary", "write_history": "history",
    "write_report": "section",
}, submodules=("figures", "tables", "codas", "history", "summary", "section", "section_text",
               "section_html", "section_latex"))


class _CallablePackage(types.ModuleType):
    """The report package, callable as ``adcpkit.report(run_dir, *, pdf=True)``."""

    def __call__(self, run_dir, *, pdf: bool = True):
        """Write the calibration section of a run folder (:func:`adcpkit.report.section.write_report`)."""
        from adcpkit.report.section import write_report

        return write_report(run_dir, pdf=pdf)


sys.modules[__name__].__class__ = _CallablePackage
