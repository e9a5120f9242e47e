"""The notebook stages of :mod:`adcpkit.chain.workbench` beyond what the notebook chain tests
(test_notebooks.py) show: the GPS clock offset that stage 2 takes from the water track."""

from __future__ import annotations

import json

from adcpkit.chain.workbench import stage_bottom_track, stage_load_and_heading


def test_notebook_chain_bottom_track_gets_the_clock_offset(tmp_path):
    """Stage 2 runs before the water track of stage 3, so it asks the water track (defaults)
    for the GPS clock offset itself: fixes stamped 30 s early (the simulator's
    ``clock_offset_s``, pitfall 5; the cruise of test_calibration's clock-offset test) give a
    median dt within 3 SE of −30 s, applied to the BT fixes and recorded in bottomtrack.json;
    ``clock_offset=None`` applies none."""
    import warnings

    import numpy as np
    from _benchmarks import load_benchmark

    import adcpkit
    from adcpkit.io import save_cruise

    mc = load_benchmark("mc_se_honesty")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, _ = adcpkit.simulate.cruise("p10", seed=3, **{**mc.BASE, "clock_offset_s": 30.0})
    path = save_cruise(ds, tmp_path / "clock.nc")
    run_dir = tmp_path / "run"
    stage_load_and_heading(path, run_dir=run_dir)
    out = stage_bottom_track(run_dir)
    c = json.loads((run_dir / "bottomtrack.json").read_text())["clock_offset"]
    assert c["applied"] and c["source"] == "water track"
    assert abs(c["fix_time_offset_s"] + 30.0) < 3 * c["dt_se_s"]
    assert out["bottomtrack"].thresholds["fix_time_offset_s"] == c["fix_time_offset_s"]
    assert any("GPS clock offset" in n for n in out.notes)
    stage_bottom_track(run_dir, clock_offset=None)
    c = json.loads((run_dir / "bottomtrack.json").read_text())["clock_offset"]
    assert not c["applied"] and c["fix_time_offset_s"] == 0.0 and np.isnan(c["dt_median_s"])
