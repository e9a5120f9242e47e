"""The command line: python -m adcpkit demo | simulate | check."""

from __future__ import annotations

import adcpkit
from adcpkit.__main__ import main


def test_verify_sample_modern(capsys):
    assert main(["verify-sample", "--sample", "modern"]) == 0
    out = capsys.readouterr().out
    assert "sample check: OK" in out
    assert "modernsim" in out and "amplitude A = 1.0061" in out


def test_simulate_and_check(tmp_path, capsys):
    assert main(["simulate", "--preset", "modern", "--seed", "3", "--out", str(tmp_path),
                 "--name", "x"]) == 0
    assert (tmp_path / "x.nc").exists() and (tmp_path / "x_truth.nc").exists()
    assert main(["check", str(tmp_path / "x.nc")]) == 0
    assert "check_cruise: OK" in capsys.readouterr().out
    # refuses to overwrite: exit code 2 with a one-line reason
    assert main(["simulate", "--preset", "modern", "--seed", "3", "--out", str(tmp_path),
                 "--name", "x"]) == 2
    assert "exists" in capsys.readouterr().err


def test_check_reports_bad_file(tmp_path, capsys):
    ds, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2)
    ds = ds.assign(u=ds["u"] * 100)
    adcpkit.save_cruise(ds, tmp_path / "bad.nc")
    assert main(["check", str(tmp_path / "bad.nc")]) == 2
    assert "cm/s" in capsys.readouterr().err
