"""The calibration section of a cruise report (adcpkit.report.section and its text, HTML and
LaTeX modules): written at the end of a run, by ``adcpkit.report(run_dir)`` and by ``adcpkit
report RUN_DIR``; its words follow the run's numbers; bad folders and a failing pdflatex are
said, and nothing already written is lost.

The run folder is the session's ``modern_run`` (the chain on the modern sample); the tests that
need other numbers change a copy of its JSON files, so they need no simulator truth: the text
must follow whatever the numbers are.
"""

from __future__ import annotations

import json
import re
import shutil
import warnings
from dataclasses import replace

import pytest

import adcpkit
from adcpkit.report import section as section_mod
from adcpkit.report.section import ReportFiles, ReportWarning, write_report
from adcpkit.report.section_html import markdown_table_html
from adcpkit.report.section_latex import LatexError
from adcpkit.report.section_text import FIGURES, ReportInputError, estimate_text, read_run_folder, section_paragraphs
from adcpkit.report.summary import format_estimate
from adcpkit.ui.cli import main


@pytest.fixture()
def run_copy(modern_run, tmp_path):
    """A copy of the modern run folder, without its report (the tests write their own)."""
    _, run_dir, _ = modern_run
    dst = tmp_path / run_dir.name
    shutil.copytree(run_dir, dst, ignore=shutil.ignore_patterns("report", "previous"))
    return dst


def _text(paragraphs, heading=None) -> str:
    return "\n".join(p.text for p in paragraphs if heading is None or p.heading == heading)


def test_run_writes_the_report(modern_run):
    """The chain's end writes report/: a self-contained HTML page (every PNG of the run's figures
    inlined, no external resource, no script), the .tex and a compiled PDF of several pages; the
    report is a rendering, not one of the run's checksummed outputs."""
    summary, run_dir, _ = modern_run
    report = run_dir / "report"
    html = (report / "calibration.html").read_text(encoding="utf-8")
    pdf = report / "calibration.pdf"
    assert pdf.read_bytes().startswith(b"%PDF") and pdf.read_bytes().rstrip().endswith(b"%%EOF")
    assert not (report / "calibration.log").exists()  # kept only when pdflatex fails
    assert "<script" not in html and not re.search(r"(src|href)=\"(https?:)?//", html)
    figures = [e.stem for e in FIGURES if (run_dir / "figures" / f"{e.stem}.png").exists()]
    assert len(figures) >= 5
    assert html.count("src=\"data:image/png;base64,") == len(figures)
    for stem in ("table3", "table4"):
        n_rows = sum(1 for ln in (run_dir / "tables" / f"{stem}.md").read_text().splitlines()
                     if ln.startswith("|")) - 2  # header and rule
        assert n_rows >= 1
    assert html.count("<tr>") >= 2 + 2  # two header rows and at least a row each
    tex = (report / "calibration.tex").read_text(encoding="utf-8")
    assert r"\usepackage{booktabs}" in tex and tex.count(r"\includegraphics") == len(figures)
    assert tex.count(r"\caption{") == len(figures) + 2
    man = json.loads((run_dir / "manifest.json").read_text())
    assert not [r for r in man["outputs"] if r["path"].startswith("report")]


def test_text_numbers_are_the_runs(modern_run):
    """Every headline number of the text is the run's, rounded as everywhere else (by its SE):
    A, φ, the check, the water-track counts and the acquisition line."""
    summary, run_dir, _ = modern_run
    paras = section_paragraphs(read_run_folder(run_dir))
    final = _text(paras, "Final calibration")
    for value, se in ((summary["amplitude"], summary["amplitude_se"]), (summary["phase_deg"], summary["phase_se_deg"])):
        assert format_estimate(value, se).replace(" +/- ", " ± ").replace("-", "−") in final
    assert summary["amplitude_source"].split()[0] in final
    check = _text(paras, "Check after rotation")
    assert estimate_text(summary["check_amplitude"], summary["check_amplitude_se"]) in check
    wt = _text(paras, "Water tracking")
    assert f"{summary['n_wt_used']} of them" in wt and f"found {summary['n_wt_total']}" in wt
    acquisition = summary["acquisition"]["text"].rstrip(".")
    assert re.sub(r"(?<![\w.])-(?=\d)", "−", acquisition) in _text(paras, "Values for the acquisition system")
    headings = [p.heading for p in paras]
    assert headings[:7] == ["Method", "Heading correction", "Bottom tracking", "Water tracking",
                            "Final calibration", "Check after rotation", "Values for the acquisition system"]
    assert headings[-1] == "Warnings"


def test_words_follow_the_numbers(modern_run):
    """Changed numbers change the words: an inconsistent combination, a check 5 SE off, few
    attitude headings, few water-track points kept and a stage note all reach the warnings;
    without bottom-track segments the text says so."""
    _, run_dir, _ = modern_run
    rec = read_run_folder(run_dir)
    s = dict(rec.summary, combination_consistent=False, combination_p_value=0.001,
             phase_sources=["water track no attitude gaps (19 of 19 points)", "bottom track segment 1"],
             check_phase_deg=5 * rec.summary["check_phase_se_deg"], n_wt_used=3, n_wt_total=19,
             notes=["a note from the final rotation"])
    s["by_depth"] = dict(rec.summary["by_depth"], p_amplitude=0.001, p_phase=0.5)
    heading = dict(rec.heading, counts={"attitude": 10, "interpolated": 0, "model": 90, "none": 0})
    bad = replace(rec, summary=s, heading=heading)
    paras = section_paragraphs(bad)
    warn = _text(paras, "Warnings")
    assert "inconsistent (p = 0.001)" in warn and "5.0 SE from" in warn
    assert "only 10 %" in warn and "only 3 of 19" in warn and "a note from the final rotation" in warn
    assert "changes with depth (p = 0.001)" in warn
    assert "not consistent with a calibration constant with depth" in _text(paras, "Further checks")
    assert "do not agree" in _text(paras, "Final calibration")
    assert "did not remove" in _text(paras, "Check after rotation")
    assert "model of the gyro error fitted to the attitude data for 90 (90 %)" in _text(paras, "Heading correction")
    no_bt = replace(rec, bottomtrack={"estimates": [], "notes": ["no segment of 10 ensembles"]})
    paras = section_paragraphs(no_bt)
    assert "No bottom-track segment was usable (no segment of 10 ensembles)" in _text(paras, "Bottom tracking")
    assert "rests on the water track alone" in _text(paras, "Warnings")
    good = section_paragraphs(rec)
    assert _text(good, "Warnings").startswith("No warning bears on the result")


def test_report_call_and_command(run_copy, capsys):
    """``adcpkit.report(run_dir)`` (the package is callable) and ``adcpkit report RUN_DIR`` write
    the same files; the submodules stay reachable; ``--no-pdf`` removes a stale PDF."""
    files = adcpkit.report(run_copy)
    assert isinstance(files, ReportFiles) and files.pdf is not None and files.pdf.exists()
    assert files.pdf_pages >= 1 + len([e for e in FIGURES if (run_copy / "figures" / f"{e.stem}.png").exists()]) // 2
    assert adcpkit.report.tables.latex_text("φ") == r"$\varphi$"  # the package is still the package
    html_first = files.html.read_text(encoding="utf-8")
    assert main(["report", str(run_copy)]) == 0
    out = capsys.readouterr().out.split()
    assert out == [str(files.html), str(files.tex), str(files.pdf)]
    assert files.html.read_text(encoding="utf-8") == html_first  # the same run, the same page
    assert main(["report", str(run_copy), "--no-pdf"]) == 0
    assert not files.pdf.exists()


def test_bad_folders_are_refused(run_copy, tmp_path, capsys):
    """A missing folder, an incomplete run and a summary without the final values give one line
    each and exit 2 (nothing is written)."""
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such run folder" in capsys.readouterr().err
    (run_copy / "INCOMPLETE").write_text("run x failed\n")
    assert main(["report", str(run_copy)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the run is incomplete" in err
    (run_copy / "INCOMPLETE").unlink()
    s = json.loads((run_copy / "summary.json").read_text())
    del s["phase_se_deg"]
    (run_copy / "summary.json").write_text(json.dumps(s))
    with pytest.raises(ReportInputError, match="lacks phase_se_deg"):
        write_report(run_copy)
    assert not (run_copy / "report").exists()


def test_failing_pdflatex_keeps_html_and_tex(run_copy):
    """A table pdflatex cannot typeset: LatexError with the log's first error line; the HTML
    and the .tex are already written, and the log stays for the user."""
    (run_copy / "tables" / "table3.tex").write_text("\\begin{tabular}{l}\n\\nosuchcommand\n\\end{tabular}\n")
    with pytest.raises(LatexError, match="Undefined control sequence"):
        write_report(run_copy)
    report = run_copy / "report"
    assert (report / "calibration.html").stat().st_size > 0 and (report / "calibration.tex").exists()
    assert (report / "calibration.log").exists() and not (report / "calibration.pdf").exists()


def test_no_pdflatex_is_a_warning(run_copy, monkeypatch):
    """Without pdflatex the HTML and .tex are written and a ReportWarning says what to install."""
    monkeypatch.setattr(section_mod.shutil, "which", lambda name: None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        files = write_report(run_copy)
    assert files.pdf is None and files.tex.exists()
    assert [w.category for w in caught] == [ReportWarning] and "pdflatex" in str(caught[0].message)


def test_markdown_table_html():
    """A pipe table with its notes: header cells, body rows, the notes below, text escaped."""
    md = "| a | φ (deg) |\n|---|---|\n| 1 | -1.5 ± 0.2 |\n| <2> | 3 |\n\nnote: x & y\n"
    out = markdown_table_html(md, caption="Table 4. c")
    assert out.count("<th>") == 2 and out.count("<td>") == 4
    assert "&lt;2&gt;" in out and "note: x &amp; y" in out and "<caption>Table 4. c</caption>" in out


def test_run_and_demo_print_the_report_path(modern_run, capsys):
    """``adcpkit run`` and ``demo`` end with the path of the report they wrote (the same helper
    prints it for both)."""
    from adcpkit.ui.cli import _print_report_paths

    _, run_dir, _ = modern_run
    _print_report_paths(run_dir)
    out = capsys.readouterr().out
    assert out.startswith(f"cruise-report section: {run_dir / 'report' / 'calibration.html'} and calibration.pdf")
