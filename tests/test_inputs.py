"""adcpkit.io.inputs.resolve_input: every form of a cruise or raw-ping input, read once."""

from __future__ import annotations

from pathlib import Path

import pytest

from adcpkit.io.inputs import (
    RAW_SAMPLE,
    InputFiles,
    cruise_id_of,
    raw_files,
    resolve_input,
    sample_name,
    sample_source,
)
from adcpkit.io.sample import SAMPLES, sample_dir, sample_path


def test_sample_names():
    assert sample_name("sample:p10") == "p10" and sample_name("sample:raw") == "raw"
    assert sample_name("cruise.nc") is None and sample_name(Path("sample.nc")) is None
    assert sample_name(["sample:raw"]) is None
    assert sample_source("modern") == "sample:modern"


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_cruise(name):
    found = resolve_input(f"sample:{name}")
    assert found == InputFiles("cruise", (sample_path(name),), name)
    assert found.path == sample_path(name) and found.source == f"sample:{name}"


def test_unknown_sample_and_bad_forms():
    with pytest.raises(ValueError, match=r"unknown sample 'sample:p11'; samples: sample:p10, sample:modern"):
        resolve_input("sample:p11")
    with pytest.raises(ValueError, match="unknown sample 'sample:raw'"):  # raw pings are not a cruise
        resolve_input("sample:raw")
    with pytest.raises(ValueError, match="a cruise is one netCDF path"):
        resolve_input(["a.nc", "b.nc"])
    with pytest.raises(ValueError, match="kind must be"):
        resolve_input("a.nc", kind="pings")
    with pytest.raises(ValueError, match="not one cruise file"):
        resolve_input("sample:raw", kind="raw").path


def test_cruise_path_relative_to_a_base(tmp_path, monkeypatch):
    """A cruise path is relative to `base` (a configuration's folder) and resolved there;
    without a base it is left as given; ``~`` is expanded. It is not opened."""
    assert resolve_input("runs/../x.nc", base=tmp_path).path == tmp_path / "x.nc"
    assert resolve_input("x.nc").path == Path("x.nc")
    assert resolve_input(tmp_path / "y.nc", base="/elsewhere").source == str(tmp_path / "y.nc")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert resolve_input("~/z.nc").path == tmp_path / "z.nc"


def test_raw_sample():
    found = resolve_input("sample:raw", kind="raw")
    assert found.kind == "raw" and found.sample == "raw"
    expected = sorted((sample_dir() / "raw").glob(f"{RAW_SAMPLE}_*"))
    assert list(found.files) == raw_files("sample:raw") == expected
    assert {p.suffix for p in found.files} == {".ENR", ".gz"}


def test_the_pings_stage_uses_this_one():
    """One raw-file resolver: the name the pings stage exports is this function."""
    from adcpkit.stages.pings import raw_files as pings_raw_files

    assert pings_raw_files is raw_files


@pytest.fixture()
def raw_folder(tmp_path):
    d = tmp_path / "raw"
    d.mkdir()
    for name in ("c1_000.ENR", "c1_000.N1R", "c1_000.N2R.gz", "c1_001.ENR", "c1_001.nmea", "notes.txt",
                 "c1_000.LTA"):
        (d / name).write_bytes(b"x")
    (d / "sub.ENR").mkdir()  # a folder is never a raw file
    return d


def test_raw_forms(raw_folder, tmp_path):
    """A folder (its raw files, .gz allowed), a glob, a file, a list of them (joined, sorted, no
    duplicates), relative to a base."""
    names = ["c1_000.ENR", "c1_000.N1R", "c1_000.N2R.gz", "c1_001.ENR", "c1_001.nmea"]
    assert [p.name for p in resolve_input(raw_folder, kind="raw").files] == names
    assert [p.name for p in resolve_input(str(raw_folder / "*.ENR"), kind="raw").files] == ["c1_000.ENR",
                                                                                         "c1_001.ENR"]
    assert resolve_input(raw_folder / "notes.txt", kind="raw").files == (raw_folder / "notes.txt",)  # a file as it is
    both = resolve_input([str(raw_folder / "c1_000.*"), str(raw_folder)], kind="raw")
    assert [p.name for p in both.files] == names and both.sample is None
    rel = resolve_input(["raw/c1_001.*"], kind="raw", base=tmp_path)
    assert [p.name for p in rel.files] == ["c1_001.ENR", "c1_001.nmea"]


def test_no_raw_files(raw_folder):
    with pytest.raises(FileNotFoundError, match=r"no raw ENR/N1R/N2R files for .*\*\.LTA.*looked for '\*\.LTA'"):
        resolve_input(str(raw_folder / "*.LTA"), kind="raw")
    with pytest.raises(FileNotFoundError, match="no raw ENR/N1R/N2R files"):
        resolve_input(raw_folder / "empty", kind="raw")


def test_cruise_id_of(tmp_path):
    """The cruise_id attribute, read with netCDF4 without loading the data; the stem without it."""
    import netCDF4

    assert cruise_id_of("sample:p10") == "p10sim" and cruise_id_of("sample:modern") == "modernsim"
    with netCDF4.Dataset(tmp_path / "plain.nc", "w") as f:
        f.title = "no cruise id"
    assert cruise_id_of("plain.nc", base=tmp_path) == "plain"
    with pytest.raises(OSError):
        cruise_id_of(tmp_path / "missing.nc")
