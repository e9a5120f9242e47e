"""Run-folder provenance written stage by stage (a run in JupyterLab, not by ``adcpkit run``):
every stage of :mod:`adcpkit.chain.workbench` records itself in ``manifest.json``; ``adcpkit verify``
checks such a folder's checksums, and a finished run changed by hand says so. The runner's own
manifest is tested in test_runner.py."""

from __future__ import annotations

import hashlib
import json

from adcpkit.chain import manifest
from adcpkit.chain.workbench import stage_bottom_track, stage_load_and_heading
from adcpkit.io.sample import sample_path
from adcpkit.ui.cli import main


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_interactive_stages_write_a_manifest(tmp_path, capsys, monkeypatch):
    run_dir = tmp_path / "runs" / "modern"
    monkeypatch.setenv("JPY_SESSION_NAME", "/home/me/notebooks/01_load_and_heading.ipynb")
    stage_load_and_heading("sample:modern", run_dir=run_dir, qc="auto")
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["mode"] == "interactive" and man["status"] == "interactive"
    assert man["run_id"].startswith("modern-") and man["run_id"].endswith("-interactive")
    assert man["versions"]["adcpkit"] and man["versions"]["numpy"]
    (cruise,) = man["inputs"]
    assert cruise["role"] == "cruise" and cruise["sha256"] == _sha(sample_path("modern"))
    (st,) = man["stages"]
    assert st["stage"] == "01_load_and_heading" and st["parameters"] == {"qc": "auto"}
    assert st["notebook"].endswith("01_load_and_heading.ipynb")
    outputs = {r["path"]: r["sha256"] for r in man["outputs"]}
    assert outputs["data/cruise_corrected.nc"] == _sha(run_dir / "data" / "cruise_corrected.nc")
    assert "manifest.json" not in outputs

    monkeypatch.delenv("JPY_SESSION_NAME")
    stage_bottom_track(run_dir, min_speed=2.5)
    man = json.loads((run_dir / "manifest.json").read_text())
    assert [s["stage"] for s in man["stages"]] == ["01_load_and_heading", "02_bottom_track"]
    assert man["stages"][1]["parameters"] == {"min_speed": 2.5} and "notebook" not in man["stages"][1]
    assert len(man["inputs"]) == 1  # the cruise once
    assert "bottomtrack.json" in {r["path"] for r in man["outputs"]}

    assert main(["verify", str(run_dir)]) == 0
    out = capsys.readouterr().out
    assert "OK, checksums match" in out and "no configuration to rerun" in out
    (run_dir / "heading.json").write_text("{}")
    assert main(["verify", str(run_dir), "--no-rerun"]) == 1
    assert "output heading.json changed since the run" in capsys.readouterr().err


def test_stage_rerun_in_a_finished_run_marks_it_modified(tmp_path):
    run_dir = tmp_path / "run"
    stage_load_and_heading("sample:modern", run_dir=run_dir)
    man = json.loads((run_dir / "manifest.json").read_text())
    runner_like = {k: v for k, v in man.items() if k not in ("mode", "stages")}
    (run_dir / "manifest.json").write_text(json.dumps(dict(runner_like, status="complete")))
    assert manifest.check_manifest(run_dir) == []
    stage_bottom_track(run_dir)
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "modified" and man["stages"][-1]["stage"] == "02_bottom_track"
    (problem,) = manifest.check_manifest(run_dir)
    assert "modified by hand" in problem and "02_bottom_track" in problem


def test_a_run_in_progress_keeps_its_manifest(tmp_path):
    """While ``adcpkit run`` is running (status incomplete) the runner owns the manifest."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    started = manifest.utc_now()
    manifest.start_manifest(run_dir, run_id="x-1", started=started, inputs=[], config={}, parameters={})
    before = (run_dir / "manifest.json").read_text()
    assert manifest.record_stage(run_dir, "02_bottom_track") is None
    assert (run_dir / "manifest.json").read_text() == before

