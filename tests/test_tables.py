"""Report tables (adcpkit.report.tables): precision from the SE, compact and full Table 3, no 30-day
trend for short cruises, CSV without the index column, LaTeX that pdflatex compiles."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

import adcpkit
from adcpkit.chain.workbench import RunFolder
from adcpkit.report import tables


@pytest.fixture(scope="module")
def p10():
    return adcpkit.calibrate(adcpkit.open_sample("p10"))


@pytest.mark.parametrize("value, se, expected", [
    (0.991463, 0.000709, ("0.99146", "0.00071")),
    (2.4939, 0.04396, ("2.494", "0.044")),
    (1.0, 0.0996, ("1.00", "0.10")),  # the SE rounds up to a new digit: still two digits
    (37.69, 12.3, ("38", "12")),
    (0.5, 0.0, ("0.5000", "0")),
    (np.nan, 0.01, ("nan", "0.010")),
])
def test_format_value_se(value, se, expected):
    assert tables.format_value_se(value, se) == expected


def test_an_se_is_never_printed_as_zero():
    for se in 10.0 ** np.arange(-9, 1, 0.37):  # SE >= 10 prints as a whole number
        v, s = tables.format_value_se(1.234567, se)
        assert float(s) > 0 and len(s.replace(".", "").lstrip("0")) == 2, (se, s)
        assert len(v.split(".")[-1]) == len(s.split(".")[-1]) or "." not in s


def test_table3_compact_and_full(p10):
    bt = p10.bottomtrack
    compact = tables.table3_report(bt)
    full = tables.table3_report(bt, full=True)
    assert len(compact) == len(full) == len(bt.fits)
    assert len(compact.columns) <= 9 < len(full.columns)
    assert set(compact.columns) < set(full.columns)
    att = compact[compact["dh source"] == "attitude"]
    assert len(att) and all(s.endswith("(attitude part)") for s in att["segment"])
    assert not any("(attitude part) (attitude)" in " ".join(r) for r in compact.astype(str).values)
    f = bt.fits[0].fit
    assert compact.loc[0, "A"] == "{} ± {}".format(*tables.format_value_se(f.amplitude, f.amplitude_se))


def test_table4_trend_only_for_cruises_of_ten_days(p10):
    t4 = p10.watertrack.table4(unrotated=p10.watertrack_unrotated)
    long = tables.table4_report(t4, duration_days=28.0)
    short = tables.table4_report(t4, duration_days=3.0)
    assert "A trend (30 d)" in long.columns and "φ trend (30 d, deg)" in long.columns
    assert not any("trend" in c for c in short.columns)
    assert list(short["selection"]) == list(t4.index)


def test_csv_has_no_index_column(tmp_path, p10):
    run = RunFolder(tmp_path)
    t4 = p10.watertrack.table4()
    run.save_table("table4", t4)
    back = pd.read_csv(tmp_path / "tables" / "table4.csv")
    assert list(back.columns) == ["description"] + list(t4.columns)
    run.save_table("table3", p10.bottomtrack.table3())
    back = pd.read_csv(tmp_path / "tables" / "table3.csv")
    assert list(back.columns) == list(p10.bottomtrack.table3().columns)  # no "Unnamed: 0"


def test_latex_text_has_no_unicode_left():
    tex = tables.latex_text("φ = 2.5 ± 0.1° (dday 1–2, A_1 & 50%)")
    assert r"$\varphi$" in tex and r"$\pm$" in tex and r"\_" in tex and r"\&" in tex and r"\%" in tex
    assert all(ord(ch) < 128 for ch in tex)


def test_latex_tables_compile_with_pdflatex(tmp_path, p10):
    """Table 3 (compact and full) and Table 4 as booktabs tabulars in one pdflatex document.
    Skipped without pdflatex, except under ADCPKIT_REQUIRE_LATEX=1 (.ci/run), where it fails."""
    t4 = p10.watertrack.table4(unrotated=p10.watertrack_unrotated)
    parts = [tables.latex_table(tables.table3_report(p10.bottomtrack), caption="Table 3", label="t3"),
             tables.latex_table(tables.table3_report(p10.bottomtrack, full=True)),
             tables.latex_table(tables.table4_report(t4, duration_days=3.0), caption="Table 4")]
    for tex in parts:
        assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
        assert "φ" not in tex and r"$\varphi$" in tex and all(ord(ch) < 128 for ch in tex)
        body = tex.split(r"\midrule")[1].split(r"\bottomrule")[0]
        assert body.count(r"\\") == (len(t4) if "Table 4" in tex else len(p10.bottomtrack.fits))
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        if os.environ.get("ADCPKIT_REQUIRE_LATEX") == "1":
            pytest.fail("pdflatex is missing but ADCPKIT_REQUIRE_LATEX=1 (apt-get install texlive-latex-recommended)")
        pytest.skip("pdflatex not installed (apt-get install texlive-latex-base texlive-latex-recommended)")
    # the compact Table 3 and Table 4 fit a (landscape) page; the full Table 3 only compiles
    for name, doc in (("report", [parts[0], parts[2]]), ("full", [parts[1]])):
        (tmp_path / f"{name}.tex").write_text(tables.latex_document(*doc))
        proc = subprocess.run([pdflatex, "-interaction=nonstopmode", "-halt-on-error", f"{name}.tex"],
                              cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout[-3000:]
        assert (tmp_path / f"{name}.pdf").stat().st_size > 1000
    log = (tmp_path / "report.log").read_text(errors="replace")
    assert "Overfull \\hbox" not in log, "the compact Table 3 or Table 4 is wider than the page"


def test_phase_sources_name_attitude_rows_once(p10):
    """The sources of the final phase (summary text, summary.json) say "(attitude part)" once,
    not "(attitude part) (attitude)"."""
    bt_sources = [s for s in p10.phase_sources if s.startswith("bottom track")]
    assert bt_sources and all(s.count("attitude") == 1 for s in bt_sources), bt_sources
    assert "(attitude part) (attitude)" not in p10.summary()
