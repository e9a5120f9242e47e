"""The damaged-input corpus (issue 20): damaged copies of the raw sample through average_pings.

Every mutation of tests/_damage.py declares what it must end in: the clean set's numbers, a
count (the Dataset's counter rose by exactly the number of damaged items, with a warning that
names them), a warning naming what was wrong, or a one-line error. None may change a number
silently. The random mutations (byte damage of an ENR file or a log, lines deleted, duplicated
or cut) must end in "identical" or a count/warning, and a damaged ENR file may change only the
ensembles that hold its damaged pings. benchmarks/fuzz_raw.py runs hundreds of them.
"""

from __future__ import annotations

import numpy as np
import pytest
from _damage import (
    BINARY_KINDS,
    Mutation,
    check_expectation,
    classify,
    copy_raw_set,
    damage_binary,
    named_mutations,
    pd0_ensembles,
    random_mutation,
    recording_files,
    run_set,
)

from adcpkit.io.pd0 import read_pd0
from adcpkit.stages.pings import raw_files

NAMED = named_mutations()


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The raw sample, copied with its logs decompressed, and its average (no warning)."""
    files = copy_raw_set(raw_files("sample:raw"), tmp_path_factory.mktemp("clean"))
    out = run_set(files)
    assert out.error is None and out.warnings == [], (out.error, out.warnings)
    return files, out.ds


def _mutated(mut: Mutation, tmp_path, seed: int = 0):
    files = copy_raw_set(raw_files("sample:raw"), tmp_path / "set")
    mut.apply(files, np.random.default_rng(seed))
    return files


@pytest.mark.parametrize("mut", NAMED, ids=[m.name for m in NAMED])
def test_named_mutation_ends_as_declared(mut, clean, tmp_path):
    """Issue 20's six cases and the other damage found on the raw sample: each ends in its
    declared count, warning, error or the clean numbers (tests/_damage.py)."""
    out = run_set(_mutated(mut, tmp_path))
    check_expectation(mut, out, clean[1])


def test_the_six_cases_say_what_was_wrong(clean, tmp_path):
    """The numbers behind the declarations of issue 20's cases 2 and 3: the N1R without dates
    gives every position (dated from its N2R); the N2R that stops a third of the way in says in
    gyro_source which pings used what, with the fractions."""
    by = {m.name: m for m in NAMED}
    out = run_set(_mutated(by["n1r_without_dates"], tmp_path / "a"))
    assert np.isfinite(out.ds["lon"].values).all() and out.ds.attrs["n_undated_log_lines"] == 0
    out = run_set(_mutated(by["n2r_stops_early"], tmp_path / "b"))
    src = out.ds.attrs["gyro_source"]
    n = out.ds.attrs["n_pings_used"]
    leader = out.ds.attrs["n_leader_heading_pings"]
    assert f"{n - leader} of {n} pings ({(n - leader) / n:.1%})" in src and f"{leader} ({leader / n:.1%})" in src
    assert 0.6 < leader / n < 0.7


@pytest.fixture(scope="module")
def clean_recordings(tmp_path_factory):
    """The average of each of the sample's three recordings alone (no warning)."""
    out = {}
    for r in range(3):
        got = run_set(copy_raw_set(recording_files(raw_files("sample:raw"), r), tmp_path_factory.mktemp(f"rec{r}")))
        assert got.error is None and got.warnings == [], (got.error, got.warnings)
        out[r] = got.ds
    return out


@pytest.mark.parametrize("seed", range(6))
def test_random_damage_is_never_silent(seed, clean_recordings, tmp_path):
    """A random damage of one file of one recording (tests/_damage.py random_mutation):
    identical, counted or warned; never silent, never a crash."""
    mut = random_mutation(np.random.default_rng(1000 + seed))
    files = copy_raw_set(recording_files(raw_files("sample:raw"), mut.recording), tmp_path / "set")
    mut.apply(files, np.random.default_rng(seed))
    out = run_set(files)
    cls, detail = classify(out, clean_recordings[mut.recording])
    assert cls in ("identical", "counted", "warned", "refused"), (mut.name, cls, detail)


@pytest.mark.parametrize("seed", range(3))
def test_damaged_enr_changes_only_its_own_ensembles(seed, clean, tmp_path):
    """Byte damage in the middle ENR file (no cut): the damaged pings are counted and only the
    ensembles that hold them (or border them) change; every other ensemble is bit-identical."""
    rng = np.random.default_rng(seed)
    kinds = [k for k in BINARY_KINDS if k != "cut"]
    ops = [(kinds[int(rng.integers(0, len(kinds)))], float(rng.uniform(0.1, 0.9)), int(rng.integers(0, 256)))
           for _ in range(2)]
    files = copy_raw_set(raw_files("sample:raw"), tmp_path / "set")
    p = files["enr"][1]
    data = p.read_bytes()
    starts = np.array(pd0_ensembles(data))
    pc = read_pd0(p)["rtc_time"].values.astype("datetime64[ns]").astype(np.int64)
    hit = []
    for kind, frac, _ in ops:  # the ensembles at the damaged bytes (later ops shift positions)
        j = int(np.searchsorted(starts, int(frac * len(data)), side="right")) - 1
        hit += [max(j - 1, 0), min(j + 1, starts.size - 1)]
    p.write_bytes(damage_binary(data, ops))
    out = run_set(files)
    cls, detail = classify(out, clean[1])
    assert cls in ("identical", "counted"), (ops, cls, detail)
    ds, ref = out.ds, clean[1]
    if ds.sizes["time"] != ref.sizes["time"]:
        return  # the damage removed or split an ensemble: counted above
    changed = np.flatnonzero(np.any([~np.isclose(ds[v].values, ref[v].values, equal_nan=True, rtol=0, atol=0)
                                     .reshape(ds.sizes["time"], -1).any(axis=1)
                                     for v in ("u", "v", "pg", "n_pings", "heading")], axis=0))
    ens_ns = int(300e9)
    utc = pc - int(2.5e9)  # the sample's PC clock is 2.5 s ahead of UTC
    lo, hi = utc[min(hit)] - ens_ns, utc[max(hit)] + ens_ns
    t = ref["time"].values.astype("datetime64[ns]").astype(np.int64)
    assert ((t[changed] >= lo) & (t[changed] <= hi + ens_ns)).all(), (ops, t[changed], lo, hi)
