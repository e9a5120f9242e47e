"""adcpkit.stages.pings.average_pings: raw ENR pings with N1R/N2R logs → ensembles → calibrate.

The raw cruise comes from the simulator's raw mode (adcpkit.simulate.raw): one day of the
``modern`` preset (OS75, 40 bins of 16 m, POS MV attitude with gaps, a bottom-track run,
stations, turns, pitch/roll, bad and weak pings) as ENR files of 10000 pings with their logs,
the first ping of each file duplicating the last of the previous one.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from _compare import assert_variables_close

import adcpkit
from adcpkit.core.interp import interp_circular_deg
from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.simulate.raw import RawFaults, write_raw_pings
from adcpkit.stages.pings import EDIT_TESTS, PingAverageError, average_pings


@pytest.fixture(scope="module")
def raw_day(tmp_path_factory):
    d = tmp_path_factory.mktemp("rawday")
    files, truth = write_raw_pings(d, "modern", 2, duration_days=1.0, n_bins=40, pings_per_file=10000,
                                   duplicate_boundary_pings=True)
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with pytest.warns(CruiseQualityWarning, match="duplicated across file boundaries"):
        ping = average_pings(*paths, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ens = average_pings(*paths, heading="gyro", progress=False)
    return files, truth, ping, ens


def _calibrate(ds):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
        return adcpkit.calibrate(ds)


def test_average_pings_then_calibrate_recovers_truth(raw_day):
    """A and φ (+β) within 3 SE of the truth.

    The SE is the chain's own (water track per-point scatter / √n, combined with the bottom-track
    fit with its AR(1)-inflated error and systematic floor); honest SEs make |error| < 3 SE
    fail in 0.3 % of seeds. The tolerance is therefore 3 SE, not a hand-picked number.
    """
    _, truth, ping, _ = raw_day
    res = _calibrate(ping)
    assert abs(res.amplitude - truth.attrs["amplitude"]) < 3 * res.amplitude_se
    assert abs(res.phase_deg - truth.attrs["phase_deg"]) < 3 * res.phase_se_deg
    assert res.phase_se_deg < 0.3  # a real calibration, not a trivially wide one


def test_heading_correction_applied_once(raw_day):
    """calibrate recomputes exactly the dh_k the ensembles are referred to: no second rotation,
    and none lost (ensembles with attitude get source 0 from the ping-level stream)."""
    _, _, ping, ens = raw_day
    res = _calibrate(ping)
    np.testing.assert_allclose(res.heading.dh.values, ping["ping_dh_reference"].values, atol=1e-9)
    np.testing.assert_array_equal(res.heading.source.values, ping["ping_dh_source"].values)
    assert ping.attrs["heading_correction_level"] == "ping"
    assert ens.attrs["heading_correction_level"] == "ensemble"
    # where every ping has the ensemble's dh (straight steaming, full attitude) the two levels agree
    rot = adcpkit.core.rotation.rotate(ping, dh=res.heading)
    rot_e = adcpkit.core.rotation.rotate(ens, dh=res.heading)
    steady = (ping["heading_attitude_fraction"].values == 1.0)
    dU = np.abs(rot["u"].values - rot_e["u"].values)[steady]
    assert np.nanmedian(dU) < 0.01


def test_heading_source_follows_attitude_fraction(raw_day):
    """Ensembles inside an attitude outage have few pings with an accurate heading, NaN
    heading_attitude and a gap-filled (interpolated or model) dh."""
    _, truth, ping, _ = raw_day
    t = ping["time"].values
    inside = np.zeros(t.size, bool)
    for g0, g1 in zip(truth["gap_start"].values, truth["gap_end"].values):
        inside |= (ping["time_start"].values >= g0) & (t <= g1)
    assert inside.any()
    frac = ping["heading_attitude_fraction"].values
    assert (frac[inside] < 0.5).all()
    assert np.isnan(ping["heading_attitude"].values[inside]).all()
    assert (ping["ping_dh_source"].values[inside] > 0).all()
    assert (ping["ping_dh_source"].values[frac == 1.0] == 0).all()


def test_editing_counts(raw_day):
    """Every ping-bin is counted once: accepted or under its first failing test; each test fires
    where the simulator put its fault."""
    files, truth, ping, _ = raw_day
    nc = ping.sizes["depth_cell"]
    total = ping["n_accepted"] + sum(ping[f"n_rejected_{t}"] for t in EDIT_TESTS)
    np.testing.assert_array_equal(total.values, ping["n_pings"].values * nc)
    for test in ("bad_value", "correlation", "error_velocity", "sidelobe", "top_bins", "spike"):
        assert int(ping[f"n_rejected_{test}"].sum()) > 0, test
    # bin 1 of every ping, unless an earlier test (bad value, correlation, error velocity) already
    # took it: at most the bad, weak and dropout shares plus 40 % of the burst pings' bins
    f = RawFaults()
    taken = f.bad_ping_fraction + f.weak_ping_fraction + f.dropout_fraction + 0.4 * f.burst_ping_fraction
    top = ping["n_rejected_top_bins"].values
    assert (top <= ping["n_pings"].values).all() and top.sum() > (1 - taken) * ping["n_pings"].values.sum()
    shallow = np.isfinite(ping["bt_depth"].values)
    assert (ping["n_rejected_sidelobe"].values[~shallow] == 0).all()
    assert (ping["n_rejected_sidelobe"].values[shallow] > 0).all()
    # duplicated boundary pings: one per file after the first
    assert ping.attrs["n_duplicate_pings"] == len(files["enr"]) - 1
    assert ping.attrs["n_pings_used"] == truth.attrs["n_pings"]
    # BT averaged to ship velocity over ground within the BT run
    assert shallow.sum() >= 30
    assert np.nanmax(np.hypot(ping["bt_u"], ping["bt_v"])) < 8.0


def test_ping_level_not_worse_than_ensemble_level(raw_day):
    """The light version of the Monte Carlo in benchmarks/bench_pings.py (--mc): on this cruise
    the ping-level phase error is not larger than the ensemble-level one by more than 0.5 SE
    (one seed cannot show the improvement; the benchmark quotes the RMSEs of each estimate over
    32 seeds, with BT turns inside the ensembles: docs/calibration.md)."""
    _, truth, ping, ens = raw_day
    rp, re_ = _calibrate(ping), _calibrate(ens)
    phi = truth.attrs["phase_deg"]
    assert abs(rp.phase_deg - phi) <= abs(re_.phase_deg - phi) + 0.5 * rp.phase_se_deg


@pytest.fixture(scope="module")
def raw_short(tmp_path_factory):
    """72 minutes in files of 300 pings (10 min); file 3 missing."""
    d = tmp_path_factory.mktemp("rawshort")
    files, truth = write_raw_pings(d, "modern", 5, duration_days=0.05, n_bins=30, pings_per_file=300, course_deg=60.0,
                                   drop_files=(3,))
    return files, truth


def test_missing_file_gives_gap_warning(raw_short):
    files, _ = raw_short
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with pytest.warns(CruiseQualityWarning, match=r"1 time gap\(s\).*\(60[0-9] s\)") as rec:
        ds = average_pings(*paths, progress=False)
    assert ds.attrs["n_gaps"] == 1
    assert not any("duplicated" in str(w.message) for w in rec)


def test_order_and_chunking_do_not_matter(raw_short):
    """Files in any order and batches of any size give the same ensembles (batches cross file
    boundaries; incomplete ensembles are carried over)."""
    files, _ = raw_short
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        a = average_pings(*paths, progress=False, chunk_pings=20000)
        b = average_pings(*reversed(paths), progress=False, chunk_pings=128)
    np.testing.assert_array_equal(a["time"].values, b["time"].values)
    np.testing.assert_allclose(a["u"].values, b["u"].values, atol=1e-6, equal_nan=True)
    np.testing.assert_array_equal(a["n_rejected_spike"].values, b["n_rejected_spike"].values)


def test_input_files_untouched_and_no_navigation_warns(raw_short):
    """ENR files alone: averaged with clear warnings (no navigation, PC clock taken as UTC); the
    positions are NaN and the Dataset says so. Inputs are never modified."""
    files, _ = raw_short
    digest = [hashlib.sha256(p.read_bytes()).hexdigest() for p in files["enr"]]
    with pytest.warns(CruiseQualityWarning) as rec:
        ds = average_pings(*files["enr"][:2], progress=False)
    text = " ".join(str(w.message) for w in rec)
    assert "no navigation" in text and "PC clock is taken as UTC" in text
    assert np.isnan(ds["lon"].values).all()
    assert ds.attrs["position_source"] == "none"
    assert [hashlib.sha256(p.read_bytes()).hexdigest() for p in files["enr"]] == digest


def test_damaged_pings_and_log_lines_dropped_and_counted(raw_short, tmp_path):
    """A corrupted ping (bad checksum) and a corrupted log line are dropped, counted and warned
    about, as in the readers; the rest averages as before."""
    import shutil

    files, _ = raw_short
    enr = tmp_path / files["enr"][0].name
    blob = bytearray(files["enr"][0].read_bytes())
    blob[5000] ^= 0xFF  # inside the 4th or so ping: its checksum no longer matches
    enr.write_bytes(bytes(blob))
    n2r = tmp_path / files["n2r"][0].name
    text = files["n2r"][0].read_text().replace("$HEHDT,", "$HEHDT,9", 1)  # checksum now wrong
    n2r.write_text(text)
    n1r = tmp_path / files["n1r"][0].name
    shutil.copy(files["n1r"][0], n1r)
    with pytest.warns(CruiseQualityWarning) as rec:
        ds = average_pings(enr, n1r, n2r, progress=False)
    text = " ".join(str(w.message) for w in rec)
    assert "1 damaged pings" in text and "1 damaged NMEA log line" in text
    assert ds.attrs["n_damaged_pings"] == 1 and ds.attrs["n_bad_log_lines"] == 1
    assert ds.attrs["n_pings_used"] == 299


def test_errors():
    with pytest.raises(PingAverageError, match="at least one ENR"):
        average_pings()
    with pytest.raises(ValueError, match="heading must be"):
        average_pings("x.ENR", heading="best")


def test_cli_average(raw_short, tmp_path, capsys):
    from adcpkit.ui.cli import main

    files, _ = raw_short
    out = tmp_path / "cruise.nc"
    args = ["average", *map(str, files["enr"] + files["n1r"] + files["n2r"]), "--ensemble-seconds",
            "300", "--out", str(out), "--no-progress", "--scheduler", "synchronous", "--n-chunks", "2"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        assert main(args) == 0
    assert "ensembles of 300 s" in capsys.readouterr().out
    ds = adcpkit.open_cruise(out)
    assert ds.attrs["heading_correction_level"] == "ping" and ds.sizes["time"] >= 12
    assert ds.attrs["n_chunks"] == 2 and ds.attrs["stream_seconds"] == 10.0
    assert main(args[:-4] + ["--workers", "0"]) == 2  # a usage error, one line


def test_notebook_00_and_raw_file_run_configuration(tmp_path):
    """`adcpkit run` with a raw-file configuration runs notebooks/00_pings_to_ensembles on the
    shipped raw sample (papermill) and hands the averaged cruise to the chain; the committed
    notebook is clean with a parameters cell of literals."""
    import nbformat

    from adcpkit.chain.runner import RAW_NOTEBOOK, load_config, notebook_dir, run_chain

    nb = nbformat.read(str(notebook_dir() / f"{RAW_NOTEBOOK}.ipynb"), 4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code)
    assert "parameters" in code[0].metadata.get("tags", [])
    assert not any("def " in c.source for c in code)
    summary = run_chain({"raw_files": "sample:raw", "cruise_id": "rawsample", "runs_dir": str(tmp_path),
                         "notebooks": [], "raw_parameters": {"ensemble_seconds": 300.0}})
    # the raw stage writes beside the run folder, never into it; the averaged cruise is the
    # run's recorded input
    out = tmp_path / "rawsample.pings" / "data" / "cruise_pings.nc"
    assert summary["run_dir"] == str(tmp_path / "rawsample") and out.exists()
    assert (tmp_path / "rawsample.pings" / "notebooks" / f"{RAW_NOTEBOOK}.ipynb").exists()
    manifest = json.loads((tmp_path / "rawsample" / "manifest.json").read_text())
    assert "../rawsample.pings/data/cruise_pings.nc" in json.dumps(manifest["inputs"])  # relative to the run
    with pytest.raises(adcpkit.chain.runner.RunError, match="already holds outputs; give --overwrite"):  # before any raw read
        run_chain({"raw_files": "sample:raw", "cruise_id": "rawsample", "runs_dir": str(tmp_path),
                   "notebooks": []})
    ds = adcpkit.open_cruise(out)
    assert ds.sizes["time"] == 72 and ds.attrs["heading_correction_level"] == "ping"
    cfg = load_config({"cruise": str(out), "runs_dir": str(tmp_path)})
    assert cfg.cruise == str(out)
    with pytest.raises(adcpkit.chain.runner.RunError, match="give either cruise"):
        run_chain({"raw_files": "sample:raw", "cruise": str(out), "runs_dir": str(tmp_path)})


def test_vmdas02_without_logs_warns_missing_navigation():
    """The real Ocean Surveyor ENR (../shared/data/vmdas02_os.ENR: 690 beam-coordinate pings, no
    navigation block, no N1R/N2R logs) averages to ensembles with a warning that names the
    missing navigation; positions are NaN, velocities are not."""
    from _shared_data import shared

    with pytest.warns(CruiseQualityWarning) as rec:
        ds = adcpkit.average_pings(shared("vmdas02_os.ENR"), progress=False)
    text = " ".join(str(w.message) for w in rec)
    assert "no navigation" in text and np.isnan(ds["lon"].values).all()
    assert ds.attrs["n_pings_used"] >= 600 and np.isfinite(ds["u"].values).any()



def test_option_objects_carry_the_keyword_defaults():
    """The option objects the internals pass instead of loose keywords (PingEditOptions,
    HeadingOptions, AverageOptions) default to the defaults of average_pings' keywords, and the
    editing thresholds resolve by instrument family as edit_defaults does."""
    import inspect

    from adcpkit.stages.pings import EDIT_DEFAULTS, edit_defaults
    from adcpkit.stages.pings.attitude import HeadingOptions
    from adcpkit.stages.pings.editing import PingEditOptions
    from adcpkit.stages.pings.options import AverageOptions

    kw = {k: p.default for k, p in inspect.signature(average_pings).parameters.items() if p.kind is p.KEYWORD_ONLY}
    edit = PingEditOptions()
    assert {name: getattr(edit, name) for name in EDIT_DEFAULTS} == {name: kw[name] for name in EDIT_DEFAULTS}
    h = HeadingOptions()
    assert (h.mode, h.gyro, h.attitude_max_gap_s, h.despike_window, h.despike_tol_deg, h.attitude_min_fraction,
            h.heading_params) == (kw["heading"], kw["gyro"], kw["attitude_max_gap_s"], kw["attitude_despike_window"],
                                  kw["attitude_despike_tol_deg"], kw["attitude_min_fraction"], kw["heading_params"])
    opts = AverageOptions()
    for name in ("ensemble_seconds", "stream_seconds", "ping", "alignment", "use_tilts", "pc_clock_offset",
                 "max_fix_gap_s", "gap_warn_s", "chunk_pings", "transducer_depth", "cruise_id", "instrument"):
        assert getattr(opts, name) == kw[name], name
    for fw, freq in (("23.10", 75), ("16.30", 300), ("5.55", 150)):  # Ocean Surveyor, Workhorse, BroadBand
        attrs = {"firmware_version": fw, "frequency": freq}
        family = edit_defaults(attrs)
        got = edit.resolved(attrs)
        names = ("correlation_min", "error_velocity_max", "weak_profile_percent")
        assert tuple(getattr(got, n) for n in names) == tuple(family[n] for n in names)
        mine = PingEditOptions(correlation_min=50, error_velocity_max="0.3", weak_profile_percent=40).resolved(attrs)
        assert (mine.correlation_min, mine.error_velocity_max, mine.weak_profile_percent) == (50.0, 0.3, 40.0)
    # UHDAS's ping_editparams: a Workhorse 70 counts, 0.5 m/s and 50 %; an Ocean Surveyor 120, 0.8, 30
    wh = edit.resolved({"firmware_version": "16.30", "frequency": 300})
    os_ = edit.resolved({"firmware_version": "23.10", "frequency": 75})
    assert tuple(getattr(wh, n) for n in names) == (70.0, 0.5, 50.0)
    assert tuple(getattr(os_, n) for n in names) == (120.0, 0.8, 30.0)
    assert got.to_attrs()["ping_edit_reference_bins"] == [2, 20] and got.to_attrs()["ping_edit_sidelobe"] == 1

# ---------------------------------------------------------------------------------------------
# bounded memory: logs read alongside the pings, decimated streams, chunks over dask workers


def test_windowed_despike_equals_whole_stream(monkeypatch):
    """The attitude despike run per log window (as the pings advance) flags exactly the samples
    the despike of the whole stream flags, and gives the same dh: windows of any size, with a
    long attitude outage that forces the window to reach back over several logs for its context.

    Synthetic streams (1 Hz attitude with spikes, 1 Hz HDT) split into 8 "logs" of 10 min; a
    small despike window (41 samples) so the context crosses log boundaries."""
    from adcpkit.stages.pings import despike_dh
    from adcpkit.stages.pings import logs as pings_logs
    from adcpkit.stages.pings.plan import LogSpan

    NS = 1_000_000_000
    rng = np.random.default_rng(3)
    t0 = np.datetime64("2024-05-30T00:00:00", "ns").astype(np.int64)
    t = t0 + np.arange(4800, dtype=np.int64) * NS
    gyro = (40.0 + 30.0 * np.sin(np.arange(t.size) / 900.0)) % 360.0
    dh = 1.2 + 0.6 * np.sin(np.arange(t.size) / 300.0) + rng.normal(0, 0.05, t.size)
    spikes = rng.choice(t.size, 60, replace=False)
    dh[spikes] += rng.choice([-1, 1], 60) * rng.uniform(1.5, 5.0, 60)
    have = np.ones(t.size, bool)
    have[1300:2150] = False  # an outage longer than a log, across which dh steps by 3°
    dh[2150:] += 3.0
    valid = rng.random(t.size) > 0.02  # QC failures
    dh[2150] += 1.6  # a spike only the context before the outage reveals
    valid[2150] = True
    acc = (gyro - dh) % 360.0
    logs, spans = {}, []
    for i in range(8):
        s = slice(600 * i, 600 * (i + 1))
        a = have[s]
        name = Path(f"log{i}.N2R")
        logs[name] = ({"hdt": (t[s], gyro[s]),
                       "attitude": {"kind": "posmv", "t": t[s][a], "heading": acc[s][a], "valid": valid[s][a]}}, 0)
        spans.append(LogSpan(name, int(t[s][0]), int(t[s][-1]), None, None))
    # LogWindow reads each log through logs.log_streams: the synthetic streams instead
    monkeypatch.setattr(pings_logs, "log_streams",
                        lambda path, ref=None: (logs[path][0], pings_logs.LogNote(str(path), 0, {}, {})))
    # the whole stream
    whole = pings_logs.merge_streams([logs[s.path][0] for s in spans])
    at = whole["attitude"]
    g = interp_circular_deg(at["t"], whole["hdt"][0], whole["hdt"][1], max_gap_s=5.0)
    d = adcpkit.stages.heading.wrap_deg(g - at["heading"])
    ok = at["valid"] & np.isfinite(d)
    spike, ref = despike_dh(at["t"][ok], d[ok], 41, 1.0)
    assert spike.sum() >= 40 and spike[np.searchsorted(at["t"][ok], t[2150])]
    t_all, d_all = at["t"][ok][~spike], adcpkit.stages.heading.wrap_deg(d[ok][~spike] - ref)
    for lo_i, hi_i in ((0, 300), (590, 1250), (2140, 2200), (2300, 3700), (4500, 4799), (1000, 4000)):
        win = pings_logs.LogWindow(spans)
        lo, hi = int(t[lo_i]), int(t[hi_i])
        win.ensure_time(lo - 60 * NS, hi + 60 * NS)
        tw, dw, rw, _ = win.despiked(lo, hi, (lo, hi), 41, 1.0, 5.0)
        sel = (t_all >= lo - 5 * NS) & (t_all <= hi + 5 * NS)
        np.testing.assert_array_equal(tw, t_all[sel])
        np.testing.assert_array_equal(adcpkit.stages.heading.wrap_deg(dw + rw - ref), d_all[sel])


def test_chunks_on_dask_equal_serial_and_logs_read_once(raw_short):
    """The cruise split into 3 time chunks at ensemble boundaries (dask, synchronous scheduler)
    gives the serial result: every variable to 1e-12 and every count. The serial run reads each
    log once (log prefetch in 2 processes changes nothing either)."""
    files, _ = raw_short
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        a = average_pings(*paths, progress=False)
        b = average_pings(*paths, progress=False, scheduler="synchronous", n_chunks=3)
        c = average_pings(*paths, progress=False, log_workers=2)
    assert b.attrs["n_chunks"] == 3 and a.attrs["n_chunks"] == 1
    n_logs = len(files["n1r"] + files["n2r"])
    assert a.attrs["n_log_reads"] == c.attrs["n_log_reads"] == n_logs  # each log read once
    # chunks also read the neighbouring files within clock_margin_s (600 s: here whole 10-min files)
    assert n_logs < b.attrs["n_log_reads"] < 3 * n_logs
    for other in (b, c):
        assert set(other.variables) == set(a.variables)
        assert_variables_close(a, other, atol=1e-12)
        for key in ("n_pings_read", "n_pings_used", "n_duplicate_pings", "n_gaps", "attitude_samples",
                    "attitude_despiked", "attitude_qc_rejected", "n_bad_log_lines"):
            assert other.attrs[key] == a.attrs[key], key
    assert a.attrs["n_gaps"] == 1  # the missing file, found across the chunks too


def test_decimated_streams_calibrate_as_ping_level(raw_day):
    """The streams kept for calibrate (attitude means over 10-s blocks, a fix per 10 s) are
    per-ensemble in size, and the calibration from them equals that from the full ping-level
    attitude stream and every 1-Hz fix (stream_seconds=0) within a quarter of its SE (the
    difference is the decimation's, far below the noise: 0.05 SE in A, 0.02 SE in φ here)."""
    files, _, ping, _ = raw_day
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        full = average_pings(*paths, progress=False, stream_seconds=0)
    ne = ping.sizes["time"]
    assert ping.sizes["attitude_time"] <= 31 * ne < full.sizes["attitude_time"]
    assert ping.sizes["fix_time"] <= 31 * ne < full.sizes["fix_time"]
    np.testing.assert_array_equal(ping["u"].isel(time=ping["heading_attitude_fraction"] == 1.0).isnull(),
                                  full["u"].isel(time=full["heading_attitude_fraction"] == 1.0).isnull())
    r, rf = _calibrate(ping), _calibrate(full)
    assert abs(r.amplitude - rf.amplitude) < 0.25 * rf.amplitude_se
    assert abs(r.phase_deg - rf.phase_deg) < 0.25 * rf.phase_se_deg
    np.testing.assert_allclose(ping["ping_dh_reference"], full["ping_dh_reference"], atol=0.05)


def test_vmdas_reader_helpers_are_public_and_old_names_work(raw_short):
    """The log helpers pings.py uses are public reader functions of adcpkit.io.vmdas; the old
    private names are the same functions."""
    from adcpkit.io import vmdas

    for new, old in (("classify_files", "_classify"), ("open_nmea", "_open_nmea"),
                     ("nmea_streams", "_nmea_streams"), ("unwrap_lon", "_unwrap_lon")):
        assert getattr(vmdas, old) is getattr(vmdas, new) and new in vmdas.__all__
        assert getattr(vmdas, new).__doc__
    files, _ = raw_short
    pd0, logs = vmdas.classify_files(files["n2r"][:1] + files["enr"][:1])
    assert pd0 == files["enr"][:1] and logs == files["n2r"][:1]
    st = vmdas.nmea_streams(vmdas.open_nmea(logs))
    assert {"hdt", "attitude", "padcp"} <= set(st) and np.all(np.diff(st["hdt"][0]) > 0)
    np.testing.assert_allclose(vmdas.unwrap_lon([179.5, -179.5, np.nan, -178.0]), [179.5, 180.5, np.nan, 182.0])

# ---------------------------------------------------------------------------------------------
# UHDAS cruise directories (issue 22): average_pings on a cruise directory, its CLI, run
# configuration and notebook 00; the amplitude edits of both raw paths


@pytest.fixture(scope="module")
def uhdas_day(tmp_path_factory):
    """One day of the ``modern`` preset (seed 2, the cruise of ``raw_day``) as a UHDAS cruise
    directory with the default clock faults of adcpkit.simulate.uhdas (PC clock 1 s fast,
    100 ppm drift, NTP steps every 6 h, +25 s at 9 h; monotonic clock 40 ppm fast), echo
    intensity with interference and a wire on station, averaged with the default editing."""
    from adcpkit.simulate.uhdas import write_uhdas_cruise

    root = tmp_path_factory.mktemp("uhdasday") / "sm2024"
    files, truth = write_uhdas_cruise(root, "modern", 2, duration_days=1.0, n_bins=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ping = average_pings(root, instrument="os75", progress=False)
    return root, truth, ping


def test_uhdas_directory_average_then_calibrate_recovers_truth(uhdas_day):
    """A UHDAS directory through average_pings and calibrate: A and φ (+β) within 3 SE of the
    truth (the SEs are the chain's own, as in the VmDas test above), the ping times from UHDAS's
    clock fit (the PC clock was up to 28 s off UTC), the devices named."""
    _, truth, ping = uhdas_day
    res = _calibrate(ping)
    assert abs(res.amplitude - truth.attrs["amplitude"]) < 3 * res.amplitude_se
    assert abs(res.phase_deg - truth.attrs["phase_deg"]) < 3 * res.phase_se_deg
    assert res.phase_se_deg < 0.3
    a = ping.attrs
    assert a["source_program"] == "UHDAS (single pings)" and a["instrument"].startswith("os75")
    assert (a["uhdas_position_device"], a["uhdas_heading_device"], a["uhdas_attitude_device"]) == (
        "gpsnav:gps", "gyro:hdg", "posmv:pmv")
    assert a["uhdas_pc_minus_utc_max_s"] > 20 and a["pc_clock_offset_source"].startswith("UHDAS clock")
    assert a["gyro_source"].startswith("NMEA HDT interpolated to the pings") and a["n_pings_used"] == truth.sizes["ping"]
    # every ensemble ends on a true ping time (to the fit's ~0.1 s)
    tt = truth["ping_time"].values
    i = np.clip(np.searchsorted(tt, ping["time"].values), 1, tt.size - 1)
    near = np.minimum(np.abs(tt[i] - ping["time"].values), np.abs(tt[i - 1] - ping["time"].values))
    assert near.max() < np.timedelta64(200, "ms")


def test_uhdas_amplitude_edits_fire_where_the_faults_are(uhdas_day):
    """With echo intensity the amplitude spike test catches the simulated interference (about as
    many ping-bins as the simulator corrupted, with their neighbours), the bottom test agrees with
    bottom track's side-lobe test (it finds few bins the BT test left), and nothing is counted
    twice."""
    _, truth, ping = uhdas_day
    nc = ping.sizes["depth_cell"]
    total = ping["n_accepted"] + sum(ping[f"n_rejected_{t}"] for t in EDIT_TESTS)
    np.testing.assert_array_equal(total.values, ping["n_pings"].values * nc)
    n_amp = int(ping["n_rejected_amplitude"].sum())
    n_int = truth.attrs["n_interference_pings"]
    assert n_int > 50 and 2 * n_int < n_amp < 12 * n_int  # 2-5 bins each, slid one bin up and down
    assert int(ping["n_rejected_bottom"].sum()) < 0.2 * int(ping["n_rejected_sidelobe"].sum())
    assert ping.attrs["ping_edit_amplitude_spike_max"] == 40.0 and ping.attrs["ping_edit_bottom_bump_min"] == 55.0


def test_uhdas_wire_test_on_station(uhdas_day):
    """The CODAS wire test (off by default, as CODAS starts it): on station the simulated wire in
    beam 1's upper bins biases the error velocity; with wire_error_velocity_max=0.12 the bins are
    rejected on station only, and the on-station reference-layer velocity moves towards the
    truth."""
    root, truth, ping = uhdas_day
    assert int(ping["n_rejected_wire"].sum()) == 0 and truth.attrs["n_wire_pings"] > 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        wired = average_pings(root, progress=False, wire_error_velocity_max=0.12)
    n = wired["n_rejected_wire"].values
    assert n.sum() > 0
    speed = np.hypot(np.diff(wired["lon"].values) * 111e3 * np.cos(np.deg2rad(wired["lat"].values[1:])),
                     np.diff(wired["lat"].values) * 111e3) / 300.0
    assert (speed[n[1:] > 0] < 1.5).all()


def _batch(n, nc, amp, k_ens=None, error=None):
    from adcpkit.stages.pings.batch import PingBatch

    return PingBatch(utc=np.arange(n, dtype=np.int64) * 2 * 10**9, gyro=np.zeros(n), dh=np.full(n, np.nan),
                     U=np.zeros((n, nc), np.complex64), code=np.zeros((n, nc), np.int8),
                     bt=np.full(n, np.nan + 0j), bt_depth=np.full(n, np.nan),
                     error=np.zeros((n, nc), np.float32) if error is None else error.astype(np.float32),
                     amp=amp.astype(np.uint8))


def test_amplitude_spike_test_unbiased_on_pure_noise():
    """On pure noise (amplitude noise of 4 counts, no spikes) the 40-count test rejects nothing,
    so it cannot bias the velocity mean; injected spikes of 45-90 counts are all found, with their
    depth neighbours, and nothing else."""
    from adcpkit.stages.pings.amplitude import amplitude_spikes

    rng = np.random.default_rng(0)
    n, nc = 600, 40
    amp = np.clip(150 - 2 * np.arange(nc)[None, :, None] + rng.normal(0, 4, (n, nc, 4)), 0, 255).astype(np.uint8)
    k = np.arange(n) // 150
    mask, _ = amplitude_spikes(amp, k, 40.0)
    assert not mask.any()
    hits = [(rng.integers(n), rng.integers(1, nc - 1), rng.integers(4)) for _ in range(30)]
    spiky = amp.astype(int)
    for i, j, b in hits:
        spiky[i, j, b] += rng.uniform(50, 90)
    mask, clean = amplitude_spikes(np.clip(spiky, 0, 255).astype(np.uint8), k, 40.0)
    want = np.zeros((n, nc), bool)
    for i, j, _ in hits:
        want[i, max(j - 1, 0):j + 2] = True
    np.testing.assert_array_equal(mask, want)
    assert np.abs(clean.astype(int) - amp.astype(int)).max() < 20  # spikes replaced by the neighbours


def _bump_reference(ampq, d, beam_angle):
    """The bump coefficient from its definition, loop by loop (a second implementation)."""
    n, nc, nb = ampq.shape
    out = np.zeros(ampq.shape)
    hw = [max(1, int(round((1 - np.cos(np.deg2rad(beam_angle))) * x + 1))) for x in d]
    for j in range(hw[0], nc):
        h = hw[j]
        if j - h < 0:
            continue
        x = np.linspace(-1, 1, 2 * h + 1) * np.pi
        w_full = 0.42 + 0.5 * np.cos(x) + 0.08 * np.cos(2 * x)
        for i in range(n):
            for b in range(nb):
                ys, ws = [], []
                for jj in range(j - h, min(j + h + 1, nc)):
                    ys.append(ampq[i, jj, b])
                    ws.append(w_full[jj - (j - h)])
                ys, ws = np.array(ys), np.array(ws)
                if len(ys) > 1:  # covariance over variance of the window
                    out[i, j, b] = np.mean((ws - ws.mean()) * (ys - ys.mean())) / np.mean((ws - ws.mean()) ** 2)
    return out


def test_bump_coefficient_two_implementations():
    from adcpkit.stages.pings.amplitude import bump_coefficient

    rng = np.random.default_rng(1)
    ampq = rng.normal(100, 10, (3, 30, 4))
    d = 2.7 + np.arange(30)
    for angle in (20.0, 30.0):
        np.testing.assert_allclose(bump_coefficient(ampq, d, angle), _bump_reference(ampq, d, angle), atol=1e-9)


@pytest.mark.parametrize("beam_angle,bin_m,bin1", [(30.0, 16.0, 20.0), (20.0, 8.0, 12.0), (30.0, 5.0, 13.7)])
def test_bottom_from_amplitude_against_the_side_lobe_limit(beam_angle, bin_m, bin1):
    """The bottom found in the amplitude, for an echo of another form than the simulator's
    Blackman bump: the side-lobe return rising linearly by 40 counts from depth·cos θ to the
    bottom, a Gaussian main return of 80 counts (σ 0.6 bin) at the bottom, over an exponentially
    decaying water column, noise of 3 counts; 40 depths across the profile, 40 pings each. Found in
    at least 90 % of the pings at every depth (worst 92.5 %, 5-m bins), and the last good bin is
    within -2..+1 bins of the strict side-lobe limit (the deepest bin whose lower edge is above
    depth·cos θ): UHDAS's margin of a quarter cell plus pulse keeps at most one bin more than the
    strict limit. (A bottom echo without the side-lobe rise, a bare narrow peak, is missed at long
    range: the detector's window widens with range as the side-lobe rise does.)"""
    from adcpkit.stages.pings.amplitude import BeamGeometry, bottom_last_good_bin

    rng = np.random.default_rng(2)
    nc, n = 60, 40
    dist = bin1 + bin_m * np.arange(nc)
    geom = BeamGeometry(beam_angle, bin1 / bin_m, 0.5)
    cosb = np.cos(np.deg2rad(beam_angle))
    for depth in np.linspace(dist[10], dist[-3], 40):
        water = 170 - 44.4 * np.log10(dist / bin_m) - 25 * (1 - np.exp(-dist / 400.0))
        ramp = 40 * np.clip((dist - depth * cosb) / (depth * (1 - cosb)), 0, 1)
        bottom = ramp + 80 * np.exp(-0.5 * ((dist - depth) / (0.6 * bin_m)) ** 2)
        amp = np.where(dist[:, None] > depth + bin_m, 60.0, water[:, None] + bottom[:, None])
        amp = np.clip(amp[None] + rng.normal(0, 3, (n, nc, 4)), 0, 255).astype(np.uint8)
        lgb = bottom_last_good_bin(amp, np.zeros(n, np.int64), geom, 55.0)
        true_lgb = int(np.flatnonzero(dist + 0.5 * bin_m <= depth * cosb).max())
        found = lgb >= 0
        assert found.mean() >= 0.9, (depth, found.mean())
        assert (lgb[found] - true_lgb).min() >= -2 and (lgb[found] - true_lgb).max() <= 1, depth


def test_bottom_from_amplitude_on_the_real_ocean_surveyor_file():
    """The real OS75 ENR (../shared/data/vmdas02_os.ENR) has bottom track and echo intensity: the
    last good bin from the amplitude agrees with the one from the bottom-track range (range·cos θ
    less half a cell) to -2..+4 bins, median +1 (the amplitude's bottom is its strongest bin, a
    little deeper than the first return bottom track ranges to); found in 88 % of the pings."""
    from _shared_data import shared

    from adcpkit.io.pd0 import read_pd0
    from adcpkit.stages.pings.amplitude import BeamGeometry, amplitude_spikes, bottom_last_good_bin

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0(shared("vmdas02_os.ENR"))
    amp = ds["echo_intensity"].transpose("time", "depth_cell", "beam").values
    geom = BeamGeometry.from_attrs(ds.attrs, ds["cell_distance"].values)
    assert geom.ocean_surveyor and geom.beam_angle == 30.0
    k = ds["time"].values.astype("datetime64[ns]").astype(np.int64) // (300 * 10**9)
    _, clean = amplitude_spikes(amp, k, 40.0)
    lgb = bottom_last_good_bin(clean, k, geom, 55.0)
    rmin = np.nanmin(ds["bt_range"].values, axis=1)
    d0, cell = ds["cell_distance"].values, ds.attrs["cell_size"]
    bt = np.array([np.flatnonzero(d0 + 0.5 * cell <= r * np.cos(np.deg2rad(30.0))).max() for r in rmin])
    ok = lgb >= 0
    assert ok.mean() > 0.85
    diff = lgb[ok] - bt[ok]
    assert np.median(diff) <= 1 and diff.min() >= -3 and diff.max() <= 4


def test_uhdas_weak_profile_method():
    """UHDAS's weak-profile test: a ping with fewer good bins than 30 % of the bins down to the
    ensemble's typical profile depth is weak; the others are not."""
    from dataclasses import replace

    from adcpkit.stages.pings.amplitude import ensemble_edits
    from adcpkit.stages.pings.editing import PingEditOptions, edit_code

    n, nc = 50, 30
    b = _batch(n, nc, np.zeros((n, 0, 0)))
    code = b.code.copy()
    code[:, 20:] = edit_code("bad_value")  # the profile reaches bin 20
    code[7, 4:] = edit_code("correlation")  # a weak ping: 4 good bins of 20
    b = replace(b, code=code)
    out = ensemble_edits(b, np.zeros(n, np.int64), PingEditOptions(weak_profile_method="uhdas", weak_profile_percent=30.0), None)
    weak = (out.code == edit_code("weak_profile")).any(axis=1)
    assert list(np.flatnonzero(weak)) == [7]
    ref = ensemble_edits(b, np.zeros(n, np.int64), PingEditOptions(), None)
    assert not (ref.code == edit_code("weak_profile")).any()  # the reference method runs per ping


def test_wire_test_units():
    """The wire test: an on-station ensemble (fixes at one place) with a mean error velocity of
    0.2 m/s in bins 3-5 loses bins 2-6; the same ensemble underway (2 m/s) loses nothing."""
    from adcpkit.stages.pings.amplitude import ensemble_edits
    from adcpkit.stages.pings.editing import PingEditOptions, edit_code

    n, nc = 100, 30
    err = np.zeros((n, nc))
    err[:, 2:5] = 0.2
    b = _batch(n, nc, np.zeros((n, 0, 0)), error=err)
    opts = PingEditOptions(wire_error_velocity_max=0.12, amplitude_spike_max=0, bottom_bump_min=0)
    t = np.arange(-10, 300, 1, dtype=np.int64) * 10**9
    still = (t, np.full(t.size, -150.0), np.full(t.size, 20.0))
    moving = (t, -150.0 + 2.0 * (t / 1e9) / 104600.0, np.full(t.size, 20.0))
    k = np.zeros(n, np.int64)
    on = ensemble_edits(b, k, opts, None, still)
    assert ((on.code == edit_code("wire")).all(axis=0) == np.isin(np.arange(nc), [1, 2, 3, 4, 5])).all()
    off = ensemble_edits(b, k, opts, None, moving)
    assert not (off.code == edit_code("wire")).any()


def test_cli_average_uhdas_directory(tmp_path, capsys):
    """`adcpkit average CRUISE_DIR --instrument os75` on the shipped UHDAS sample; a folder that
    is not a cruise directory, or --device for VmDas files, is a one-line usage error."""
    from adcpkit.io.inputs import raw_files
    from adcpkit.ui.cli import main

    (cruise_dir,) = raw_files("sample:uhdas")
    out = tmp_path / "uhdas.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        assert main(["average", str(cruise_dir), "--instrument", "os75", "--device", "attitude=posmv",
                     "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "UHDAS os75: positions gpsnav:gps, gyro gyro:hdg, attitude posmv:pmv" in text
    ds = adcpkit.open_cruise(out)
    assert ds.sizes["time"] == 36 and ds.attrs["uhdas_log_source"] == "rbin"
    assert main(["average", str(tmp_path), "--out", str(tmp_path / "x.nc")]) == 2
    assert "not a UHDAS cruise directory" in capsys.readouterr().err
    assert main(["average", str(cruise_dir), "--instrument", "wh300", "--out", str(tmp_path / "y.nc")]) == 2
    assert "no raw/wh300" in capsys.readouterr().err


def test_run_configuration_and_notebook_00_on_a_uhdas_directory(tmp_path):
    """A run configuration with raw_files: CRUISE_DIR and raw_parameters: {instrument: os75} runs
    notebook 00 on the UHDAS sample and hands the averaged cruise to the chain."""
    from adcpkit.chain.runner import RAW_NOTEBOOK, run_chain
    from adcpkit.io.inputs import raw_files

    (cruise_dir,) = raw_files("sample:uhdas")
    summary = run_chain({"raw_files": str(cruise_dir), "cruise_id": "uhdassample", "runs_dir": str(tmp_path),
                         "notebooks": [], "raw_parameters": {"instrument": "os75", "devices": {"heading": "gyro"}}})
    out = tmp_path / "uhdassample.pings" / "data" / "cruise_pings.nc"
    assert summary["run_dir"] == str(tmp_path / "uhdassample") and out.exists()
    assert (tmp_path / "uhdassample.pings" / "notebooks" / f"{RAW_NOTEBOOK}.ipynb").exists()
    ds = adcpkit.open_cruise(out)
    assert ds.sizes["time"] == 36 and ds.attrs["uhdas_instrument"] == "os75"


def test_uhdas_sample_on_dask_equals_serial():
    """The UHDAS sample over two dask chunks (processes) gives the serial result: the UHDAS
    files and logs travel to the workers like ENR files and logs."""
    from adcpkit.io.inputs import raw_files

    (cruise_dir,) = raw_files("sample:uhdas")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        a = average_pings(cruise_dir, progress=False)
        b = average_pings(cruise_dir, progress=False, workers=2, scheduler="processes", n_chunks=2)
    assert b.attrs["n_chunks"] == 2 and a.attrs["n_pings_used"] == b.attrs["n_pings_used"] == 5399
    assert_variables_close(a, b, atol=1e-12)


def test_vmdas_enr_with_echo_intensity_gets_the_amplitude_edits(tmp_path):
    """The amplitude edits run on the VmDas path too: ENR files with echo intensity
    (write_raw_pings(echo=True)) get the amplitude and bottom tests, counted; the same files
    with the tests switched off have those bins accepted or counted elsewhere, and the total is
    the same."""
    files, truth = write_raw_pings(tmp_path, "modern", 3, duration_days=0.2, n_bins=30, pings_per_file=4000,
                                   echo=True)
    paths = files["enr"] + files["n1r"] + files["n2r"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        on = average_pings(*paths, progress=False)
        off = average_pings(*paths, progress=False, amplitude_spike_max=0, bottom_bump_min=0)
    assert int(on["n_rejected_amplitude"].sum()) > 2 * truth.attrs["n_interference_pings"] > 0
    assert int(off["n_rejected_amplitude"].sum()) == int(off["n_rejected_bottom"].sum()) == 0
    np.testing.assert_array_equal(on["n_pings"].values, off["n_pings"].values)
    assert int(on["n_accepted"].sum()) < int(off["n_accepted"].sum())

# ---------------------------------------------------------------------------------------------
# editing and averaging unbiased on pure noise (issue 18 §1: no truth needed)

def _noise_ensembles(U0: complex, seed: int, *, n_ens: int = 100, m: int = 60, nc: int = 24,
                     sigma: float = 0.45):
    """Ensemble means (ne, nc) from the package's spike test and ping accumulator, of pings that
    are `U0` plus isotropic noise `sigma` per component, with ping-bins dropped at random: at a
    rate that varies from ping to ping (0-5 %, and 5-40 % in 30 % of the pings) and, in the last
    six bins, in a share of the pings growing to 70 % (a range tail); some dropped bins have one
    part NaN, as a bad beam gives."""
    from adcpkit.core.missing import COMPLEX_NAN
    from adcpkit.stages.pings.accumulate import EnsembleAccumulator
    from adcpkit.stages.pings.batch import PingBatch
    from adcpkit.stages.pings.editing import PingEditOptions, edit_code
    from adcpkit.stages.pings.options import AverageOptions

    rng = np.random.default_rng(seed)
    n = n_ens * m
    U = (U0 + sigma * (rng.standard_normal((n, nc)) + 1j * rng.standard_normal((n, nc)))).astype(np.complex64)
    rate = np.where(rng.uniform(size=n) < 0.3, rng.uniform(0.05, 0.4, n), rng.uniform(0.0, 0.05, n))
    tail = 0.7 * np.clip((np.arange(nc) - (nc - 7)) / 6.0, 0.0, 1.0)
    drop = rng.uniform(size=(n, nc)) < np.maximum(rate[:, None], tail[None, :])
    code = np.where(drop, edit_code("correlation"), 0).astype(np.int8)
    half = drop & (rng.uniform(size=(n, nc)) < 0.3)
    U[half] = U[half].real + 1j * np.float32(np.nan)
    opts = AverageOptions(ensemble_seconds=300.0, stream_seconds=0.0, ping_dt=5 * 10**9)
    t = np.arange(n, dtype=np.int64) * (300 // m) * 10**9 + 10**9
    batch = PingBatch(utc=t, gyro=np.zeros(n), dh=np.full(n, np.nan), U=U, code=code,
                      bt=np.full(n, COMPLEX_NAN), bt_depth=np.full(n, np.nan),
                      error=np.zeros((n, nc), np.float32), amp=np.zeros((n, 0, 0), np.uint8))
    acc = EnsembleAccumulator(nc, opts, PingEditOptions(reference_bins=(2, 20)).resolved({}))
    acc.add(batch, t // opts.ensemble_ns, None)
    R = acc.result()
    with np.errstate(invalid="ignore", divide="ignore"):
        return R["S0"] / R["ngood"], R


@pytest.mark.parametrize("speed, direction", [(0.0, 0.0), (1.5, 90.0), (6.0, 0.0), (6.0, 90.0), (6.0, 45.0),
                                              (6.0, 200.0), (4.0, 290.0), (8.0, 135.0)])
def test_editing_and_averaging_unbiased_on_noise(speed, direction):
    """Pings of a uniform flow U0 (any speed and direction; the water relative to a steaming ship
    is 4-8 m/s) plus isotropic noise, with ping-bins dropped at random in a share that varies from
    ping to ping and bin to bin: the spike test and the ensemble averaging leave the mean of the
    ensemble means unbiased in u and in v.

    Nothing here needs a truth beyond U0 itself: the noise is symmetric, so any bias is the
    editing's. Tolerance: 4 standard errors of the mean of the ensemble means, the SE from their
    own scatter (std / √N over the ~2400 ensemble-bins; the bins and ensembles are independent),
    0.002-0.003 m/s here; the pre-fix fill (rejected bins nan + 0j) biased v by 0.023-0.066 m/s
    (12-20 SE) wherever the flow had a north part, and never u.
    """
    U0 = speed * np.exp(1j * np.deg2rad(90.0 - direction))  # direction clockwise from north
    mean, R = _noise_ensembles(U0, seed=int(10 * speed + direction))
    ok = np.isfinite(mean)
    m = mean[ok]
    se_u, se_v = m.real.std(ddof=1) / np.sqrt(m.size), m.imag.std(ddof=1) / np.sqrt(m.size)
    bias = m.mean() - U0
    assert abs(bias.real) < 4 * se_u, (bias, se_u)
    assert abs(bias.imag) < 4 * se_v, (bias, se_v)
    from adcpkit.stages.pings.editing import edit_code

    assert R["codes"][:, edit_code("spike")].sum() > 0  # the spike test fired (column = its edit code)
    assert ok.mean() > 0.99  # and left a mean in (nearly) every ensemble-bin, the tail bins included
    # and bin by bin in the range tail (the bins dropped in most pings), with their own SEs
    for j in range(mean.shape[1] - 3, mean.shape[1]):
        col = mean[:, j][np.isfinite(mean[:, j])]
        se = np.hypot(col.real.std(ddof=1), col.imag.std(ddof=1)) / np.sqrt(col.size)
        assert abs(col.mean() - U0) < 4 * se, (j, col.mean() - U0, se)
