"""Report tables (adcpkit.report.tables): Tables 3 and 4 from the results, one Markdown renderer,
precision from the SE, compact and full Table 3, no 30-day trend for short cruises, CSV without
the index column, LaTeX that pdflatex compiles.

The tests marked "the same as the result methods" compare with the methods these functions
replace (``BottomTrackResult.table3``, ``WaterTrackResult.table4``, ``watertrack.markdown_table``,
...) on the p10 and modern samples; they go when the methods do."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import warnings

import numpy as np
import pandas as pd
import pytest

import adcpkit
from adcpkit.chain.workbench import RunFolder
from adcpkit.report import tables


@pytest.fixture(scope="module")
def p10():
    return adcpkit.calibrate(adcpkit.open_sample("p10"))


@pytest.fixture(scope="module")
def modern():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adcpkit.calibrate(adcpkit.open_sample("modern"))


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
    t4 = tables.table4(p10.watertrack, p10.watertrack_unrotated)
    long = tables.table4_report(t4, duration_days=28.0)
    short = tables.table4_report(t4, duration_days=3.0)
    assert "A trend (30 d)" in long.columns and "φ trend (30 d, deg)" in long.columns
    assert not any("trend" in c for c in short.columns)
    assert list(short["selection"]) == list(t4.index)


def test_csv_has_no_index_column(tmp_path, p10):
    run = RunFolder(tmp_path)
    t4 = tables.table4(p10.watertrack)
    run.save_table("table4", t4)
    back = pd.read_csv(tmp_path / "tables" / "table4.csv")
    assert list(back.columns) == ["description"] + list(t4.columns)
    run.save_table("table3", tables.table3(p10.bottomtrack))
    back = pd.read_csv(tmp_path / "tables" / "table3.csv")
    assert list(back.columns) == list(tables.table3(p10.bottomtrack).columns)  # no "Unnamed: 0"


def test_latex_text_has_no_unicode_left():
    tex = tables.latex_text("φ = 2.5 ± 0.1° (dday 1–2, A_1 & 50%)")
    assert r"$\varphi$" in tex and r"$\pm$" in tex and r"\_" in tex and r"\&" in tex and r"\%" in tex
    assert all(ord(ch) < 128 for ch in tex)


def test_latex_tables_compile_with_pdflatex(tmp_path, p10):
    """Table 3 (compact and full) and Table 4 as booktabs tabulars in one pdflatex document.
    Skipped without pdflatex, except under ADCPKIT_REQUIRE_LATEX=1 (.ci/run), where it fails."""
    t4 = tables.table4(p10.watertrack, p10.watertrack_unrotated)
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


def test_table4_notes_under_the_markdown(p10):
    """A withheld SE: the reason is in attrs["notes"]; table4_markdown lists it under the table,
    markdown_table only when asked (notes=True)."""
    few = p10.watertrack.subset(time_range=(284.0, 285.5), warn=False)  # 8 points within a day
    t4 = tables.table4(few)
    assert np.isnan(t4.loc["all points", "SE slope φ (30 d)"]) and "all points" in t4.attrs["notes"]
    md = tables.table4_markdown(t4)
    assert f"\n- all points: {t4.attrs['notes']['all points']}\n" in md
    plain = tables.markdown_table(t4, tables.TABLE4_FORMATS)
    assert md.startswith(plain) and "- all points" not in plain
    assert tables.markdown_table(t4, tables.TABLE4_FORMATS, notes=True) == md


# --------------------------------------------------------------------------------------------
# Tables 3 and 4 on their own
# --------------------------------------------------------------------------------------------

def test_table3_columns_and_values(p10):
    bt = p10.bottomtrack
    t3 = tables.table3(bt, attitude_label="Ashtech")
    assert list(t3.columns) == ["segment", "start dday", "n ensembles", "ensemble length", "amplitude",
                                "phase (deg)", "SE amplitude", "SE phase (deg)", "SE amplitude (white)",
                                "SE phase (white, deg)", "residual (m)", "heading correction",
                                "amplitude (gyro only)", "phase (gyro only, deg)", "residual (gyro only, m)"]
    assert list(t3["segment"]) == [1, 2, 3, 3, 4, 4]
    assert t3.attrs == {"se": bt.thresholds["se"], "method": bt.thresholds["method"],
                        "caption": tables.TABLE3_CAPTION}
    assert "(gyro only) columns: the same fits with no heading correction (gyro only)" in tables.TABLE3_CAPTION
    assert (t3["heading correction"] == "Ashtech").sum() == sum(f.heading_source == "attitude" for f in bt.fits)
    assert t3.loc[0, "phase (deg)"] == bt.fits[0].fit.phase_deg
    assert t3.loc[0, "start dday"] == pytest.approx(284.556308, abs=5e-7)
    md = tables.table3_markdown(bt, attitude_label="Ashtech").strip().split("\n")
    assert len(md) == 2 + 6 and md[0].startswith("| segment | start dday | n ensembles | ensemble length |")
    assert md[1].startswith("|---:|---:|---:|:---|")  # numbers right, labels left
    assert "| 284.556308 |" in md[2] and "Ashtech" in md[5]
    tex = tables.table3_latex(bt)
    assert "\\begin{tabular}" in tex and "284.556308" in tex and "\\toprule" in tex
    back = pd.read_csv(io.StringIO(t3.to_csv(index=False)))
    np.testing.assert_allclose(back["phase (deg)"], t3["phase (deg)"])


def test_ensemble_length_labels_of_table3():
    bt = type("BT", (), {})()
    fit = type("Fit", (), dict(amplitude=1.0, phase_deg=0.0, amplitude_se=0.1, phase_se_deg=0.1,
                               amplitude_se_white=0.1, phase_se_deg_white=0.1, rms_2d_m=1.0))()
    row = dict(segment=1, start_dday=1.0, n_ensembles=3, heading_source="model", fit=fit, fit_unrotated=fit)
    bt.fits = [type("Row", (), {**row, "ensemble_seconds": s})() for s in (300.0, 301.0, 150.0, 59.6, 60.0)]
    bt.thresholds = {}
    assert list(tables.table3(bt)["ensemble length"]) == ["5 min", "5 min", "150 s", "60 s", "1 min"]
    for r in bt.fits:
        r.kind, r.end_dday = "segment", 2.0
    got = tables.table3_report(bt, full=True)  # the report's table says the same ("2 min" for 150 s before)
    assert list(got["ensemble length"]) == ["5 min", "5 min", "150 s", "60 s", "1 min"]


def test_table4_rows_columns_and_values(p10):
    wt, wtu = p10.watertrack, p10.watertrack_unrotated
    t4 = tables.table4(wt, wtu)
    assert list(t4.index) == ["all points", "no attitude gaps", "all, no heading correction (gyro only)"]
    assert t4.index.name == "description" and tables.GYRO_ONLY_ROW == "all, no heading correction (gyro only)"
    assert t4.attrs["caption"] == tables.TABLE4_CAPTION and "no heading correction (gyro only)" in tables.TABLE4_CAPTION
    assert tuple(t4.columns) == tables.TABLE4_COLUMNS
    nog = wt.subset(source_max=1, warn=False)
    assert t4.loc["all points", "n of N"] == "242 of 251" == f"{wt.n_used} of {wt.n_total}"
    assert (t4.loc["no attitude gaps", "n"], t4.loc["no attitude gaps", "N"]) == (nog.n_used, nog.n_total)
    assert t4.loc[tables.GYRO_ONLY_ROW, "mean φ"] == wtu.phase_deg
    assert t4.loc["all points", "slope A (30 d)"] == pytest.approx(30 * wt.amplitude_slope_per_day)
    assert set(t4.attrs["units"]) == {"A", "φ", "slope"}
    assert tables.table4(wt).shape[0] == 2
    md = tables.table4_markdown(t4).strip().splitlines()
    assert len(md) == 5 and md[0].startswith("| description | n | N | n of N | mean A | SE A |")
    assert all(ln.count("|") == len(tables.TABLE4_COLUMNS) + 2 for ln in md)
    assert f"| {wt.amplitude:.4f} | {wt.amplitude_se:.5f} | {wt.phase_deg:.3f} |" in md[2]


def test_markdown_table_cells():
    df = pd.DataFrame({"x": [1.23456, np.nan], "n": [3, 4], "s": ["a|b", "c"]}, index=pd.Index(["r1", "r2"], name="row"))
    df.attrs["notes"] = {"r2": "why"}
    assert tables.markdown_table(df, {"x": "{:.2f}"}) == (
        "| row | x | n | s |\n|---|---|---|---|\n| r1 | 1.23 | 3 | a\\|b |\n| r2 | nan | 4 | c |\n")
    assert tables.markdown_table(df, {"n": "{:03d}"}, index=False, align={"x": "right", "s": "left"}) == (
        "| x | n | s |\n|---:|---|:---|\n| 1.23456 | 003 | a\\|b |\n| nan | 004 | c |\n")
    assert tables.markdown_table(df, notes=True).endswith("| r2 | nan | 4 | c |\n\n- r2: why\n")


def test_table3_csv_markdown_and_latex_have_the_same_columns(tmp_path, p10):
    """tables/table3.csv, .md and .tex as stage 2 writes them: one set of columns, in one order
    (the Markdown used to be the compact report table); no "unrotated" anywhere."""
    from adcpkit.chain.workbench import stage_bottom_track, stage_load_and_heading

    run = tmp_path / "run"
    stage_load_and_heading("sample:p10", run)
    stage_bottom_track(run)
    csv = pd.read_csv(run / "tables" / "table3.csv")
    md = (run / "tables" / "table3.md").read_text().splitlines()
    tex = (run / "tables" / "table3.tex").read_text()
    head_md = [c.strip() for c in md[0].strip("|").split("|")]
    assert head_md == list(csv.columns)
    head_tex = tex.split("\\toprule\n", 1)[1].split(" \\\\", 1)[0].split(" & ")
    assert head_tex == [tables.latex_text(c) for c in csv.columns]
    assert len(md) == 2 + len(csv) and tex.count("\\\\") == 1 + len(csv)
    for text in (md[0], tex, ",".join(csv.columns)):
        assert "unrotated" not in text
    assert "gyro only" in md[0]


def test_latex_minus_signs(tmp_path):
    """Numbers print with a proper minus ($-$), not a hyphen; hyphens between digits (dates,
    ranges) and in words stay; the result compiles."""
    tex = tables.latex_text("-0.0016 ± 0.0005, (-2.5), −1.0; 1993-10-12, bins 5-20, dh-source, e-mail")
    assert tex.startswith("$-$0.0016 $\\pm$ 0.0005, ($-$2.5), $-$1.0;")
    assert "1993-10-12" in tex and "5-20" in tex and "dh-source" in tex and "e-mail" in tex
    assert "-0" not in tex.replace("$-$0", "")
    df = pd.DataFrame({"A": ["-0.0016 ± 0.0005"], "φ (deg)": ["-1.35 ± 0.04"]})
    body = tables.latex_table(df)
    assert "$-$0.0016 $\\pm$ 0.0005" in body and "$-$1.35" in body
    pdflatex = shutil.which("pdflatex")
    if pdflatex is None:
        if os.environ.get("ADCPKIT_REQUIRE_LATEX") == "1":
            pytest.fail("pdflatex is missing but ADCPKIT_REQUIRE_LATEX=1")
        pytest.skip("pdflatex not installed")
    (tmp_path / "m.tex").write_text(tables.latex_document(body))
    proc = subprocess.run([pdflatex, "-interaction=nonstopmode", "-halt-on-error", "m.tex"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert (tmp_path / "m.pdf").stat().st_size > 1000
