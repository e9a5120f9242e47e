"""Batch runs of a notebook chain with papermill: good run, bad parameter, failing stage,
process-pool batch and a dask.distributed batch (tiny notebooks made in the test)."""

from __future__ import annotations

import json

import nbformat
import pytest
import yaml

from adcpkit.chain.runner import SUMMARY_KEYS, RunError, load_config, run_batch, run_chain
from adcpkit.ui.cli import main


def _notebook(path, params_src, body_src):
    nb = nbformat.v4.new_notebook()
    p = nbformat.v4.new_code_cell(params_src)
    p.metadata["tags"] = ["parameters"]
    nb.cells = [p, nbformat.v4.new_code_cell(body_src)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, str(path))


@pytest.fixture()
def chain(tmp_path):
    d = tmp_path / "nbs"
    d.mkdir()
    _notebook(d / "first.ipynb", 'cruise = ""\nrun_dir = ""\nscale = 1.0',
              "import json, pathlib\n"
              "if scale <= 0:\n    raise ValueError(f'scale must be positive; found {scale}')\n"
              "pathlib.Path(run_dir, 'first.json').write_text(json.dumps({'scale': scale, 'cruise': cruise}))")
    keys = ", ".join(f"'{k}': 1.0" for k in SUMMARY_KEYS)
    _notebook(d / "second.ipynb", 'run_dir = ""',
              "import json, pathlib\n"
              "first = json.loads(pathlib.Path(run_dir, 'first.json').read_text())\n"
              f"s = {{{keys}}}\ns['amplitude'] = first['scale']\n"
              "pathlib.Path(run_dir, 'summary.json').write_text(json.dumps(s))")
    _notebook(d / "broken.ipynb", 'run_dir = ""', "raise RuntimeError('stage exploded')")
    return d


def _config(tmp_path, chain, name="c1", **extra):
    cfg = {"cruise": "sample:modern", "cruise_id": name, "runs_dir": str(tmp_path / "runs"),
           "notebook_dir": str(chain), "notebooks": ["first", "second"], "cell_timeout_s": 120}
    cfg.update(extra)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_good_run(tmp_path, chain):
    path = _config(tmp_path, chain, notebook_parameters={"first": {"scale": 2.5}})
    summary = run_chain(path)
    assert summary["amplitude"] == 2.5
    run_dir = tmp_path / "runs" / "c1"
    assert json.loads((run_dir / "summary.json").read_text())["amplitude"] == 2.5
    assert (run_dir / "notebooks" / "first.ipynb").exists()
    assert (run_dir / "notebooks" / "second.ipynb").exists()
    assert set(SUMMARY_KEYS) <= set(summary)


def test_unknown_parameter_rejected_before_running(tmp_path, chain):
    path = _config(tmp_path, chain, parameters={"scal": 2.0})
    with pytest.raises(RunError, match="scal"):
        load_config(path)
    assert not (tmp_path / "runs").exists()
    assert main(["run", str(path)]) == 2


def test_bad_parameter_value_fails_clearly(tmp_path, chain, capsys):
    path = _config(tmp_path, chain, notebook_parameters={"first": {"scale": -1.0}})
    assert main(["run", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "scale must be positive" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("engine", ["kernel", "papermill"])
def test_failing_stage_keeps_notebook(tmp_path, chain, engine):
    """Both engines keep papermill's semantics: the injected parameters cell after the
    parameters cell, the failing notebook saved with its error and the cells before it."""
    path = _config(tmp_path, chain, notebooks=["first", "broken"], engine=engine,
                   notebook_parameters={"first": {"scale": 3.0}})
    with pytest.raises(RunError, match="broken failed in cell 3") as info:
        run_chain(path)
    assert "stage exploded" in str(info.value)
    kept = nbformat.read(str(tmp_path / "runs" / "c1" / "notebooks" / "broken.ipynb"), 4)
    outputs = [o for c in kept.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert any(o.get("output_type") == "error" and o["evalue"] == "stage exploded" for o in outputs)
    first = nbformat.read(str(tmp_path / "runs" / "c1" / "notebooks" / "first.ipynb"), 4)
    tags = [c.metadata.get("tags", []) for c in first.cells]
    assert tags[:2] == [["parameters"], ["injected-parameters"]]
    assert "scale = 3.0" in first.cells[1].source
    assert first.metadata["papermill"]["parameters"]["scale"] == 3.0


def test_one_kernel_resets_the_namespace(tmp_path):
    """The kernel engine runs the chain in one kernel; a name defined by one notebook is gone
    in the next (each notebook sees only its own parameters), imports stay loaded."""
    d = tmp_path / "nbs"
    d.mkdir()
    _notebook(d / "a.ipynb", 'run_dir = ""', "import os, sys\nleftover = 1\npid = os.getpid()\n"
              "open(os.path.join(run_dir, 'pid'), 'w').write(str(pid))")
    _notebook(d / "b.ipynb", 'run_dir = ""',
              "import os, sys\nassert 'leftover' not in globals()\n"
              "assert open(os.path.join(run_dir, 'pid')).read() == str(os.getpid())")
    path = _config(tmp_path, d, notebooks=["a", "b"])
    run_chain(path)


def test_run_folder_never_mixes_runs(tmp_path, chain, capsys):
    """A second run into the same folder is refused (naming --overwrite); with it, the first
    run's outputs move to previous/<UTC time>/ and the folder holds only the new run."""
    path = _config(tmp_path, chain, notebook_parameters={"first": {"scale": 2.0}})
    first = run_chain(path)
    run_dir = tmp_path / "runs" / "c1"
    (run_dir / "stale.txt").write_text("from an earlier run")
    assert main(["run", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "already holds outputs (a finished run); give --overwrite" in err and len(err.splitlines()) == 1
    second = run_chain(path, overwrite=True)
    assert second["run_id"] != first["run_id"]
    previous = list((run_dir / "previous").iterdir())
    assert len(previous) == 1
    assert (previous[0] / "stale.txt").exists() and (previous[0] / "summary.json").exists()
    assert json.loads((previous[0] / "manifest.json").read_text())["run_id"] == first["run_id"]
    assert not (run_dir / "stale.txt").exists()
    assert json.loads((run_dir / "manifest.json").read_text())["run_id"] == second["run_id"]


def test_failed_run_is_marked_incomplete_without_summary(tmp_path, chain, capsys):
    """second writes summary.json, then broken fails: the folder keeps the INCOMPLETE marker,
    the manifest says failed, and no summary.json claims a result. The failed run is the user's
    to rerun: the same command, without --overwrite, moves its outputs to previous/ and runs."""
    path = _config(tmp_path, chain, notebooks=["first", "second", "broken"])
    with pytest.raises(RunError):
        run_chain(path)
    run_dir = tmp_path / "runs" / "c1"
    assert (run_dir / "INCOMPLETE").exists() and not (run_dir / "summary.json").exists()
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "failed" and "stage exploded" in man["error"]
    fixed = _config(tmp_path, chain, notebooks=["first", "second"])
    assert main(["run", str(fixed)]) == 0  # no --overwrite needed
    assert "earlier outputs moved to" in capsys.readouterr().out
    (previous,) = (run_dir / "previous").iterdir()
    assert json.loads((previous / "manifest.json").read_text())["status"] == "failed"
    assert (run_dir / "summary.json").exists() and not (run_dir / "INCOMPLETE").exists()
    # a finished run is not rerun without --overwrite, and neither is one that has not ended
    with pytest.raises(RunError, match=r"already holds outputs \(a finished run\); give --overwrite"):
        run_chain(fixed)
    (run_dir / "INCOMPLETE").write_text("running")
    man = json.loads((run_dir / "manifest.json").read_text())
    (run_dir / "manifest.json").write_text(json.dumps({**man, "status": "incomplete"}))
    with pytest.raises(RunError, match="a run that has not finished: if it is still going, wait for it"):
        run_chain(fixed)


def test_manifest_and_verify(tmp_path, chain, capsys):
    """manifest.json: versions, inputs with size and sha256, full resolved parameters, start/end
    UTC, every output with its sha256; ``adcpkit verify`` rechecks the checksums and reruns."""
    import hashlib

    from adcpkit.io.sample import sample_path

    path = _config(tmp_path, chain, notebook_parameters={"first": {"scale": 2.0}})
    summary = run_chain(path)
    run_dir = tmp_path / "runs" / "c1"
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "complete" and man["run_id"] == summary["run_id"]
    assert man["run_id"].startswith("c1-") and man["started_utc"] < man["ended_utc"]
    assert man["versions"]["adcpkit"] and man["versions"]["numpy"] and man["versions"]["nbclient"]
    roles = {r["role"]: r for r in man["inputs"]}
    cruise = sample_path("modern")
    assert (run_dir / roles["cruise"]["path"]).resolve() == cruise.resolve()
    assert roles["cruise"]["source"] == "sample:modern"
    assert roles["cruise"]["size"] == cruise.stat().st_size
    assert roles["cruise"]["sha256"] == hashlib.sha256(cruise.read_bytes()).hexdigest()
    assert roles["configuration"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert man["parameters"] == {"first": {"scale": 2.0}, "second": {}}
    outputs = {r["path"]: r for r in man["outputs"]}
    assert {"summary.json", "first.json", "notebooks/first.ipynb"} <= set(outputs)
    assert outputs["first.json"]["sha256"] == hashlib.sha256((run_dir / "first.json").read_bytes()).hexdigest()
    assert not (run_dir / "INCOMPLETE").exists()

    assert main(["verify", str(run_dir), "--no-progress"]) == 0
    assert "OK, checksums match and the rerun gives the same numbers" in capsys.readouterr().out
    (run_dir / "first.json").write_text("{}")
    assert main(["verify", str(run_dir), "--no-rerun"]) == 1
    assert "output first.json changed since the run" in capsys.readouterr().err


def test_config_errors(tmp_path, chain):
    with pytest.raises(RunError, match="not found"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(RunError, match="unknown configuration key"):
        load_config({"cruise": "sample:p10", "crusie_id": "x"})
    with pytest.raises(RunError, match="cruise: missing; the configuration needs 'cruise'"):
        load_config({"cruise_id": "x"})
    with pytest.raises(RunError, match="not found"):
        load_config({"cruise": str(tmp_path / "missing.nc")})


def test_process_pool_batch(tmp_path, chain):
    paths = [_config(tmp_path, chain, name=f"c{i}", notebook_parameters={"first": {"scale": 1.0 + i}})
             for i in range(3)]
    table = run_batch(paths, workers=2)
    assert list(table["cruise_id"]) == ["c0", "c1", "c2"]
    assert table["ok"].all()
    assert list(table["amplitude"]) == [1.0, 2.0, 3.0]
    assert (tmp_path / "runs" / "batch_summary.csv").exists()


def test_batch_reports_failures(tmp_path, chain, capsys):
    good = _config(tmp_path, chain, name="good")
    bad = _config(tmp_path, chain, name="bad", notebooks=["first", "broken"])
    assert main(["batch", str(good), str(bad), "--workers", "2"]) == 1
    out = capsys.readouterr()
    assert "1 of 2 cruise(s) failed" in out.err
    assert "1.0" in out.out and "1.0000000" not in out.out  # estimates rounded by their SE


def test_dask_batch(tmp_path, chain):
    """The same batch on a dask.distributed cluster (a local one with two worker processes)."""
    import distributed  # the dask extra; ./adcpkit.sh installs it

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        paths = [_config(tmp_path, chain, name=f"d{i}") for i in range(2)]
        table = run_batch(paths, scheduler=cluster.scheduler_address)
    assert table["ok"].all() and len(table) == 2


def test_cli_run_terminal_is_clean(tmp_path, chain):
    """``adcpkit run`` as a user sees it: nothing on stderr (the kernel's own log, e.g. its
    "running over TCP without encryption" warning, goes to notebooks/kernel.log)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    path = _config(tmp_path, chain)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.run([sys.executable, "-m", "adcpkit", "run", str(path), "--no-progress"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "run folder" in proc.stdout and "without encryption" not in proc.stdout
    assert (tmp_path / "runs" / "c1" / "notebooks" / "kernel.log").exists()


def test_batch_workers_reuse_their_kernel(tmp_path, monkeypatch):
    """A process-pool worker keeps one kernel for all its cruises: 3 cruises on 2 workers run
    in at most 2 kernels, each cruise in its own run folder (the kernel's working folder) with a
    clean namespace. The kernels' temporary log folders go when the workers exit."""
    import tempfile

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # the forked workers' mkdtemp too
    d = tmp_path / "nbs"
    d.mkdir()
    _notebook(d / "a.ipynb", 'run_dir = ""',
              "import json, os\nassert 'leftover' not in globals()\nleftover = 1\n"
              "assert os.path.samefile(os.getcwd(), run_dir)\n"
              "s = {k: 1.0 for k in %r}\ns['kernel_pid'] = os.getpid()\n"
              "open(os.path.join(run_dir, 'summary.json'), 'w').write(json.dumps(s))" % (SUMMARY_KEYS,))
    paths = [_config(tmp_path, d, name=f"k{i}", notebooks=["a"]) for i in range(3)]
    table = run_batch(paths, workers=2)
    assert table["ok"].all(), table["error"].tolist()
    pids = {json.loads((tmp_path / "runs" / f"k{i}" / "summary.json").read_text())["kernel_pid"] for i in range(3)}
    assert len(pids) < 3
    assert list(scratch.glob("adcpkit-kernel-*")) == []


# ---------------------------------------------------------------------------------------------
# one writer per run folder; failures that name what failed (issue 20)


def _slow_chain(tmp_path, release):
    """A chain of one notebook that holds its run until the file `release` exists (at most
    300 s), then writes the summary with its `scale` as the amplitude."""
    d = tmp_path / "slow"
    d.mkdir(exist_ok=True)
    keys = ", ".join(f"'{k}': 1.0" for k in SUMMARY_KEYS)
    _notebook(d / "slow.ipynb", 'run_dir = ""\nscale = 1.0',
              f"import json, pathlib, time\nt0 = time.monotonic()\n"
              f"while not pathlib.Path({str(release)!r}).exists() and time.monotonic() - t0 < 300:\n"
              "    time.sleep(0.1)\n"
              f"s = {{{keys}}}\ns['amplitude'] = scale\n"
              "pathlib.Path(run_dir, 'summary.json').write_text(json.dumps(s))")
    return d


def test_two_runs_on_one_folder_one_refused(tmp_path):
    """Two ``adcpkit run --overwrite`` on one run folder, started 0.3 s apart with different
    parameters: the second is refused with one line naming the first (its PID and start time);
    the first finishes with its own result, its manifest complete in the folder (not in
    previous/). The first holds its run until the second has been refused (a release file, not
    a fixed sleep that a loaded machine's slow start of the second could outlast)."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    release = tmp_path / "release"
    d = _slow_chain(tmp_path, release)
    a = _config(tmp_path, d, name="c1", notebooks=["slow"], notebook_parameters={"slow": {"scale": 2.0}})
    b = tmp_path / "b.yaml"
    b.write_text(a.read_text().replace("scale: 2.0", "scale: 3.0"))
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    cmd = [sys.executable, "-m", "adcpkit", "run", "--overwrite", "--no-progress"]
    first = subprocess.Popen(cmd + [str(a)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / "runs" / "c1" / "LOCK"
    deadline = time.monotonic() + 120
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    second = subprocess.run(cmd + [str(b)], env=env, capture_output=True, text=True, timeout=300)
    release.write_text("1")
    out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert second.returncode == 2
    line = second.stderr.strip()
    assert len(line.splitlines()) == 1, line
    assert f"is in use by another run: PID {first.pid} on" in line and "started 20" in line, line
    run_dir = tmp_path / "runs" / "c1"
    summary = json.loads((run_dir / "summary.json").read_text())
    man = json.loads((run_dir / "manifest.json").read_text())
    assert summary["amplitude"] == 2.0 and man["status"] == "complete" and man["run_id"] == summary["run_id"]
    assert not (run_dir / "previous").exists() and not lock.exists()
    assert "LOCK" not in {r["path"] for r in man["outputs"]}


def test_lock_refuses_a_second_writer_and_a_stage_from_elsewhere(tmp_path):
    """The lock in one process: a second lock is refused naming the holder; a notebook stage
    writing into the folder from another process is refused too; released, the folder is free."""
    import os
    import subprocess
    import sys

    from adcpkit.chain.manifest import RunFolderBusyError, lock_run_dir

    run_dir = tmp_path / "runs" / "x"
    lock = lock_run_dir(run_dir, run_id="x-1")
    with pytest.raises(RunFolderBusyError, match=f"in use by another run: PID {os.getpid()} on .* \\(run x-1\\)"):
        lock_run_dir(run_dir)
    stage = ("import sys\nfrom adcpkit.chain.runfolder import RunFolder\n"
             "try:\n    RunFolder(sys.argv[1])\nexcept ValueError as e:\n    print(e)\n    sys.exit(3)\n")
    # a process that is not the holder nor its child (a JupyterLab kernel, another shell)
    code = (f"import subprocess, sys\nsys.exit(subprocess.run([sys.executable, '-c', {stage!r}, sys.argv[1]])"
            ".returncode)")
    proc = subprocess.run([sys.executable, "-c", code, str(run_dir)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3 and "is being written by another run: PID" in proc.stdout, proc.stdout + proc.stderr
    lock.release()
    assert not (run_dir / "LOCK").exists()
    proc = subprocess.run([sys.executable, "-c", code, str(run_dir)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with lock_run_dir(run_dir):
        pass


def test_stale_lock_of_a_killed_run_is_broken_with_a_note(tmp_path, chain):
    """A run killed while holding the lock (SIGKILL: no clean-up) leaves LOCK behind; the next
    run breaks it, says so (RunFolderWarning) and records the note in its manifest."""
    import os
    import signal
    import subprocess
    import sys

    from adcpkit.exceptions import RunFolderWarning

    path = _config(tmp_path, chain)
    run_dir = tmp_path / "runs" / "c1"
    code = ("import sys, time\nfrom adcpkit.chain.manifest import lock_run_dir\n"
            "lock_run_dir(sys.argv[1], run_id='c1-dead')\nprint('locked', flush=True)\ntime.sleep(120)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(run_dir)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(RunError, match=f"PID {holder.pid}"):
        run_chain(path)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=60)
    assert (run_dir / "LOCK").exists()
    with pytest.warns(RunFolderWarning, match=f"broke the stale lock .*PID {holder.pid}.*run c1-dead"):
        run_chain(path)
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "complete" and "broke the stale lock" in man["notes"][0]
    assert not (run_dir / "LOCK").exists()


def test_killed_kernel_points_to_a_kernel_log_that_exists(tmp_path):
    """A kernel that dies (SIGKILL) mid-chain: the run fails with one line naming the notebook
    and a kernel log in the run folder that exists, alone and in a batch (whose workers' kernels
    log to their own temporary folders)."""
    import re

    d = tmp_path / "nbs"
    d.mkdir()
    _notebook(d / "die.ipynb", 'run_dir = ""', "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)")
    path = _config(tmp_path, d, name="k1", notebooks=["die"])
    with pytest.raises(RunError, match="notebook die did not complete") as info:
        run_chain(path)
    log = re.search(r"kernel log (\S+)$", str(info.value)).group(1)
    assert log == str(tmp_path / "runs" / "k1" / "notebooks" / "kernel.log")
    from pathlib import Path
    assert Path(log).is_file()
    table = run_batch([_config(tmp_path, d, name="k2", notebooks=["die"])], workers=1)
    error = table["error"][0]
    log = re.search(r"kernel log (\S+)$", error).group(1)
    assert log == str(tmp_path / "runs" / "k2" / "notebooks" / "kernel.log") and Path(log).is_file(), error


def test_full_disk_names_the_file_and_the_notebook(tmp_path, chain, monkeypatch):
    """"No space left on device" (a real ENOSPC, from /dev/full): written by the runner, the
    error line names the file; written by a notebook through RunFolder, it names the notebook
    and the file. Nothing claims a result."""
    import os
    import tempfile as _tempfile

    from adcpkit.chain import manifest

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    real = _tempfile.mkstemp

    def full_summary(*args, prefix="", **kw):
        fd, name = real(*args, prefix=prefix, **kw)
        if prefix.startswith("summary.json"):
            os.close(fd)
            fd = os.open("/dev/full", os.O_WRONLY)
        return fd, name

    monkeypatch.setattr(manifest.tempfile, "mkstemp", full_summary)
    path = _config(tmp_path, chain)
    with pytest.raises(RunError) as info:
        run_chain(path)
    msg = str(info.value)
    assert "No space left on device (writing " in msg and "summary.json" in msg and "\n" not in msg, msg
    run_dir = tmp_path / "runs" / "c1"
    assert (run_dir / "INCOMPLETE").exists() and not (run_dir / "summary.json").exists()
    monkeypatch.undo()
    d = tmp_path / "nbs2"
    d.mkdir()
    _notebook(d / "full.ipynb", 'run_dir = ""',
              "import os\nfrom adcpkit.chain.runfolder import RunFolder\nrf = RunFolder(run_dir)\n"
              "os.symlink('/dev/full', os.path.join(run_dir, 'codas', 'x.txt'))\nrf.save_text('x.txt', 'abc' * 10000)")
    path = _config(tmp_path, d, name="c2", notebooks=["full"])
    with pytest.raises(RunError, match=r"notebook full failed in cell \d+ \(OSError: \[Errno 28\] No space left on "
                                       r"device: '.*codas/x.txt'\)"):
        run_chain(path)


def test_truncated_cruise_refused_before_anything_is_written(tmp_path, chain):
    """A truncated cruise netCDF (its first bytes intact) with cruise_id given: refused with one
    line before the run folder exists."""
    from adcpkit.io.sample import sample_path

    data = sample_path("modern").read_bytes()
    cut = tmp_path / "cut.nc"
    cut.write_bytes(data[:len(data) // 2])
    path = _config(tmp_path, chain, cruise=str(cut), cruise_id="cut")
    # refused by the configuration check (chain/checks.py), which reads the cruise whole
    with pytest.raises(RunError, match="damaged or was not written in full") as info:
        run_chain(path)
    assert "\n" not in str(info.value) and "cut.nc" in str(info.value)
    assert not (tmp_path / "runs").exists()
    with pytest.raises(RunError, match="damaged or was not written in full"):
        run_batch([path], workers=1)
    assert not (tmp_path / "runs").exists()


def test_no_absolute_path_and_a_moved_run_folder_still_verifies(tmp_path, chain, capsys):
    """manifest.json and summary.json hold no absolute path: the inputs are relative to the run
    folder (the sample also by its source), so that the project moved as a whole verifies and
    reruns; the run folder moved alone still finds the sample, and names the notebooks it no
    longer finds, relative to the run folder."""
    import shutil

    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copytree(chain, proj / "nbs")
    path = _config(proj, proj / "nbs", notebook_parameters={"first": {"scale": 2.0}})
    summary = run_chain(path)
    run_dir = proj / "runs" / "c1"
    assert summary["run_dir"] == str(run_dir)  # the returned summary says where the folder is
    for name in ("manifest.json", "summary.json"):
        text = (run_dir / name).read_text()
        assert str(tmp_path) not in text, name
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["config"]["notebook_dir"] == "../../nbs" and man["config"]["source"] == "../../c1.yaml"

    shutil.move(str(proj), str(tmp_path / "moved"))
    assert main(["verify", str(tmp_path / "moved" / "runs" / "c1"), "--no-progress"]) == 0
    assert "OK, checksums match and the rerun gives the same numbers" in capsys.readouterr().out

    alone = tmp_path / "elsewhere" / "deeper" / "c1"
    shutil.copytree(tmp_path / "moved" / "runs" / "c1", alone)
    assert main(["verify", str(alone), "--no-rerun"]) == 1
    err = capsys.readouterr().err
    assert "input ../../nbs/first.ipynb (relative to the run folder) is missing" in err
    assert "cruise" not in err and "modern" not in err  # the sample is found by its source


@pytest.mark.parametrize("engine", ["kernel", "papermill"])
def test_ctrl_c_says_interrupted(tmp_path, chain, engine):
    """Ctrl-C at the terminal (SIGINT to the whole process group, the kernel included) during a
    notebook: one line saying "interrupted", where, and that the folder reruns without
    --overwrite (not "did not complete (DeadKernelError: Kernel died)"); exit 130; the manifest
    says interrupted; the next run needs no --overwrite."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    _notebook(chain / "slow.ipynb", 'run_dir = ""',
              "import pathlib, time\npathlib.Path(run_dir, 'started').write_text('1')\ntime.sleep(120)")
    path = _config(tmp_path, chain, notebooks=["first", "slow"], engine=engine)
    run_dir = tmp_path / "runs" / "c1"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, "-m", "adcpkit", "run", str(path), "--no-progress"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not (run_dir / "started").exists():
            assert proc.poll() is None and time.monotonic() - t0 < 240, proc.communicate()
            time.sleep(0.2)
        time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (out, err)
    lines = err.strip().splitlines()
    # the papermill engine's kernel writes its own stderr to the terminal (the kernel engine
    # sends it to notebooks/kernel.log): the runner's line is the last
    assert len(lines) == 1 or engine == "papermill", err
    assert lines[-1].startswith("adcpkit run: interrupted during notebook slow (Ctrl-C)"), err
    assert "DeadKernelError" not in err and "run the same command again" in lines[-1]
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "interrupted" and (run_dir / "INCOMPLETE").exists()
    run_chain(_config(tmp_path, chain, notebooks=["first"]))  # no overwrite needed


def test_orphaned_kernel_alive_poll_is_not_printed(caplog):
    """nbclient's kernel-alive poll of a cell interrupted by Ctrl-C fails on its cleaned-up client;
    asyncio's "Task exception was never retrieved" for it is dropped, and only for it: any other
    task's unretrieved exception is still logged."""
    import asyncio
    import gc
    import logging

    from adcpkit.chain.engines import quiet_orphan_polls

    class NotebookClient:  # the shape of nbclient's method name
        async def _async_poll_kernel_alive(self):
            raise AssertionError

    async def other_task():
        raise AssertionError("a real failure")

    loop = asyncio.new_event_loop()
    try:
        quiet_orphan_polls(loop)
        quiet_orphan_polls(loop)  # once
        with caplog.at_level(logging.ERROR, logger="asyncio"):
            for coro in (NotebookClient()._async_poll_kernel_alive(), other_task()):
                task = loop.create_task(coro)
                loop.run_until_complete(asyncio.sleep(0.01))
                assert task.done()
                del task
                gc.collect()
    finally:
        loop.close()
    logged = [r.getMessage() for r in caplog.records if r.name == "asyncio"]
    assert len(logged) == 1 and "never retrieved" in logged[0]
    assert "other_task" in "".join(str(r.__dict__) for r in caplog.records)


def test_dead_kernel_cell_task_dropped_only_after_ctrl_c(caplog, monkeypatch):
    """papermill's cell task that a Ctrl-C killed (DeadKernelError) is not printed after the
    runner's line; the same failure without a Ctrl-C still is."""
    import asyncio
    import gc
    import logging

    from nbclient.exceptions import DeadKernelError

    from adcpkit.chain.engines import SigintSeen, quiet_orphan_polls

    class NotebookClient:
        async def async_execute_cell(self):
            raise DeadKernelError("Kernel died")

    logged = []
    for seen in (True, False):
        monkeypatch.setattr(SigintSeen, "seen", seen)
        loop = asyncio.new_event_loop()
        try:
            quiet_orphan_polls(loop)
            caplog.clear()
            with caplog.at_level(logging.ERROR, logger="asyncio"):
                task = loop.create_task(NotebookClient().async_execute_cell())
                loop.run_until_complete(asyncio.sleep(0.01))
                del task
                gc.collect()
            logged.append(sum("never retrieved" in r.getMessage() for r in caplog.records if r.name == "asyncio"))
        finally:
            loop.close()
    assert logged == [0, 1]


def _pair_chain(tmp_path):
    """Notebooks named 01, 02 and 03 of the chain: 03 (which starts first, in the first kernel)
    waits (up to 60 s) for 02 to start beside it, then fails while 02 still runs."""
    d = tmp_path / "pair"
    d.mkdir()
    _notebook(d / "01_load_and_heading.ipynb", 'run_dir = ""',
              "import pathlib\npathlib.Path(run_dir, 'one.txt').write_text('1')")
    _notebook(d / "02_bottom_track.ipynb", 'run_dir = ""',
              "import json, os, pathlib, time\np = pathlib.Path(run_dir)\nassert (p / 'one.txt').exists()\n"
              "(p / 'bt.start').write_text(str(os.getpid()))\ntime.sleep(0.5)\n"
              "(p / 'bt.json').write_text(json.dumps({'pid': os.getpid()}))")
    _notebook(d / "03_water_track.ipynb", 'run_dir = ""',
              "import os, pathlib, time\np = pathlib.Path(run_dir)\nt0 = time.time()\n"
              "while not (p / 'bt.start').exists() and time.time() - t0 < 60:\n    time.sleep(0.05)\n"
              "(p / 'wt.pid').write_text(str(os.getpid()))\nraise RuntimeError('water track exploded')")
    return d


def test_side_by_side_failure_is_reported_and_the_other_notebook_kept(tmp_path, monkeypatch):
    """02 and 03 run side by side, each in a kernel of its own (03 sees 02 start); 03 fails:
    the run fails with 03's one line, its notebook kept with the error, and 02, which ran to its
    end beside it, keeps its outputs and its executed notebook; the manifest says failed."""
    from adcpkit.chain import engines

    monkeypatch.setattr(engines, "cpu_to_spare", lambda: True)
    monkeypatch.setattr(engines, "SECOND_KERNEL_NICE", 0)  # a loaded test machine: no CPU to spare
    d = _pair_chain(tmp_path)
    path = _config(tmp_path, d, name="p1", notebooks=["01_load_and_heading", "02_bottom_track", "03_water_track"])
    with pytest.raises(RunError, match=r"p1: notebook 03_water_track failed in cell 3 \(RuntimeError: water "
                                       r"track exploded\); executed notebook kept at") as info:
        run_chain(path)
    assert "02_bottom_track" not in str(info.value)
    run_dir = tmp_path / "runs" / "p1"
    bt = json.loads((run_dir / "bt.json").read_text())
    assert bt["pid"] != int((run_dir / "wt.pid").read_text())
    kept = nbformat.read(str(run_dir / "notebooks" / "03_water_track.ipynb"), 4)
    assert any(o.get("evalue") == "water track exploded" for c in kept.cells if c.cell_type == "code"
               for o in c.get("outputs", []))
    done = nbformat.read(str(run_dir / "notebooks" / "02_bottom_track.ipynb"), 4)
    assert all(o.get("output_type") != "error" for c in done.cells if c.cell_type == "code" for o in c.outputs)
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["status"] == "failed" and "03_water_track failed" in man["error"]
    outputs = {r["path"] for r in man["outputs"]}
    assert {"bt.json", "notebooks/02_bottom_track.ipynb", "notebooks/03_water_track.ipynb"} <= outputs
    assert (run_dir / "INCOMPLETE").exists() and not (run_dir / "summary.json").exists()


def test_side_by_side_steps():
    """Only a declared pair, one right after the other, runs side by side; a batch worker's
    shared kernel never does."""
    from adcpkit.chain.engines import side_by_side_steps

    chain = ["01_load_and_heading", "02_bottom_track", "03_water_track", "04_final_rotation"]
    assert side_by_side_steps(chain) == [("01_load_and_heading",), ("02_bottom_track", "03_water_track"),
                                         ("04_final_rotation",)]
    assert side_by_side_steps(["03_water_track", "02_bottom_track"]) == [("03_water_track",), ("02_bottom_track",)]
    assert side_by_side_steps(["a", "b", "c"], pairs=[("b", "c")]) == [("a",), ("b", "c")]
    assert side_by_side_steps(["a", "b", "c"], pairs=[("a", "b"), ("b", "c")]) == [("a", "b"), ("c",)]


def test_ctrl_c_stops_both_notebooks_side_by_side(tmp_path, monkeypatch):
    """A Ctrl-C (SIGINT) while 02 and 03 run side by side stops both at once: RunInterrupted
    naming the first in chain order, both notebooks kept, the manifest says interrupted."""
    import os
    import signal
    import threading
    import time

    from adcpkit.chain import engines
    from adcpkit.chain.runner import RunInterrupted

    monkeypatch.setattr(engines, "cpu_to_spare", lambda: True)
    monkeypatch.setattr(engines, "SECOND_KERNEL_NICE", 0)
    d = tmp_path / "pair"
    d.mkdir()
    _notebook(d / "01_load_and_heading.ipynb", 'run_dir = ""', "x = 1")
    for name, mark in (("02_bottom_track", "bt"), ("03_water_track", "wt")):
        _notebook(d / f"{name}.ipynb", 'run_dir = ""',
                  f"import pathlib, time\npathlib.Path(run_dir, '{mark}.start').write_text('1')\ntime.sleep(120)")
    path = _config(tmp_path, d, name="cc", notebooks=["01_load_and_heading", "02_bottom_track", "03_water_track"])
    run_dir = tmp_path / "runs" / "cc"

    def interrupt():
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120 and not all((run_dir / f).exists() for f in ("bt.start", "wt.start")):
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(RunInterrupted, match="during notebook 02_bottom_track \\(Ctrl-C\\)"):
        run_chain(path)
    assert time.monotonic() - t0 < 60
    assert (run_dir / "notebooks" / "02_bottom_track.ipynb").exists()
    assert (run_dir / "notebooks" / "03_water_track.ipynb").exists()
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "interrupted"
