"""The vectorised kernels of the ping averaging against plain per-ensemble references: the group
median, the spike test, the per-bin sums and counts, the running median of the clock tests
(two independent implementations agreeing, bit for bit)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from adcpkit.core.missing import COMPLEX_NAN
from adcpkit.stages.pings import accumulate
from adcpkit.stages.pings.accumulate import ensemble_bin_sums, flag_spikes, group_median
from adcpkit.stages.pings.clock import running_median
from adcpkit.stages.pings.editing import EDIT_TESTS, PingEditOptions, edit_code


def _ensembles(rng, n_ens: int, m: int):
    """Ensemble sizes 1 … m (some short), with g, pos and starts."""
    counts = rng.integers(1, m + 1, n_ens)
    counts[rng.random(n_ens) < 0.5] = m
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    g = np.repeat(np.arange(n_ens), counts)
    pos = np.arange(g.size) - starts[g]
    return g, pos, starts, counts


def _pings(rng, n: int, nc: int):
    """Velocities (complex64, a few spikes, missing in both parts) and edit codes."""
    U = (rng.normal(0, 0.2, (n, nc)) + 1j * rng.normal(0, 0.2, (n, nc))).astype(np.complex64)
    U[rng.random((n, nc)) < 0.03] += np.complex64(3 - 2j)
    code = np.where(rng.random((n, nc)) < 0.3, rng.integers(1, len(EDIT_TESTS), (n, nc)), 0).astype(np.int8)
    bad = code == 1
    U[bad] = COMPLEX_NAN
    code[: max(n // 10, 1), :] = 2  # whole rejected pings: an empty reference layer
    return U, code


def _median_reference(x, g, ne):
    out = np.full((ne, x.shape[1]), np.nan, np.float32)
    for e in range(ne):
        for j in range(x.shape[1]):
            v = x[g == e, j].astype(np.float32)
            v = np.sort(v[np.isfinite(v)])
            if v.size:
                lo, hi = v[(v.size - 1) // 2], v[v.size // 2]
                out[e, j] = np.float32(0.5) * (lo + hi)
    return out


def _spikes_reference(U, code, g, ne, edit):
    acc = code == 0
    r0, r1 = edit.reference_bins
    ref = slice(r0 - 1, min(r1, U.shape[1]))
    Ua = np.where(acc & np.isfinite(U.real) & np.isfinite(U.imag), U, np.complex64(COMPLEX_NAN))
    zr = Ua[:, ref]
    ok = np.isfinite(zr.real)
    n = ok.sum(axis=1)
    s = np.where(ok, zr, 0).astype(complex).sum(axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        uref = np.where(n > 0, s / np.where(n > 0, n, 1).astype(float), COMPLEX_NAN)
        dev = Ua - uref[:, None]
        med = _median_reference(dev.real, g, ne) + 1j * _median_reference(dev.imag, g, ne)
        d = np.abs(dev - med[g])
    out = code.copy()
    out[acc & (d > edit.spike_max)] = edit_code("spike")
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_group_median_matches_a_loop(seed):
    rng = np.random.default_rng(seed)
    g, pos, starts, counts = _ensembles(rng, 7, 9)
    x = rng.normal(size=(g.size, 5))
    x[rng.random(x.shape) < 0.3] = np.nan
    x[g == 2, 1] = np.nan  # a bin without a value
    got = group_median(x, g, pos, 7, int(counts.max()))
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, _median_reference(x, g, 7))


@pytest.mark.parametrize("block", [1, 600, 1 << 17])
def test_flag_spikes_matches_the_reference_in_any_blocks(block, monkeypatch):
    rng = np.random.default_rng(5)
    g, pos, starts, counts = _ensembles(rng, 9, 40)
    U, code = _pings(rng, g.size, 30)
    edit = PingEditOptions(correlation_min=0.0, error_velocity_max=1.0, spike_max=0.8)
    want = _spikes_reference(U, code, g, 9, edit)
    assert (want == edit_code("spike")).sum() > 10
    monkeypatch.setattr(accumulate, "BLOCK_PING_BINS", block)
    U0, code0 = U.copy(), code.copy()
    got = flag_spikes(U, code, g, pos, 9, int(counts.max()), edit)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(U, U0)  # inputs not modified
    np.testing.assert_array_equal(code, code0)


@pytest.mark.parametrize("block", [1, 600, 1 << 17])
def test_ensemble_bin_sums_match_a_loop(block, monkeypatch):
    rng = np.random.default_rng(7)
    g, pos, starts, counts = _ensembles(rng, 8, 25)
    U, code = _pings(rng, g.size, 12)
    rotated = rng.random(g.size) < 0.8
    rot = np.where(rotated, np.exp(1j * rng.normal(0, 0.1, g.size)), 1.0)
    nk = len(EDIT_TESTS) + 1
    monkeypatch.setattr(accumulate, "BLOCK_PING_BINS", block)
    S1, S0, ngood, codes = ensemble_bin_sums(U, code, rotated, rot, starts, nk)
    assert (S1.dtype, S0.dtype, ngood.dtype, codes.dtype) == (np.complex64, np.complex64, np.int32, np.int64)
    for e in range(8):
        sel = g == e
        acc = code[sel] == 0
        u = np.where(acc, U[sel], np.complex64(0))
        w1 = rotated[sel, None] & acc
        r = rot[sel].astype(np.complex64)[:, None]
        p1 = np.where(w1, u * r, np.complex64(0))
        p0 = np.where(w1, np.complex64(0), u)
        # one ensemble at a time (np.add.reduceat's own order of the additions, which is not the
        # sequential one: the same numbers as the cruise-length sums before the blocks)
        np.testing.assert_array_equal(S1[e], np.add.reduceat(p1, [0], axis=0)[0])
        np.testing.assert_array_equal(S0[e], np.add.reduceat(p0, [0], axis=0)[0])
        np.testing.assert_allclose(S1[e], p1.astype(complex).sum(axis=0), rtol=0, atol=1e-5)
        np.testing.assert_array_equal(ngood[e], acc.sum(axis=0))
        np.testing.assert_array_equal(codes[e], [(code[sel] == j).sum() for j in range(nk)])


@pytest.mark.parametrize("n", [1, 2, 3, 20, 21, 22, 500])
def test_running_median_matches_the_nan_aware_window(n):
    x = np.random.default_rng(n).normal(size=n)
    pad = np.concatenate([np.full(10, np.nan), x, np.full(10, np.nan)])
    want = np.nanmedian(np.lib.stride_tricks.sliding_window_view(pad, 21), axis=1)
    np.testing.assert_array_equal(running_median(x), want)


@pytest.mark.parametrize("nc", [1, 2, 30])
@pytest.mark.parametrize("cs", ["beam", "instrument"])
def test_earth_velocity_matches_the_float64_transform(nc, cs):
    from adcpkit.io.transform import beam_matrix, rotation_matrix
    from adcpkit.stages.pings.transform import earth_matrices, earth_velocity

    rng = np.random.default_rng(nc)
    n = 40
    v = rng.normal(0, 0.5, (n, nc, 4)).astype(np.float32)
    h, p, r = rng.uniform(0, 360, n), rng.normal(0, 2, n), rng.normal(0, 2, n)
    attrs = {"coordinate_system": cs, "beam_angle": 30.0, "beam_pattern": "convex", "orientation": "down"}
    got = earth_velocity(v, earth_matrices(attrs, h, p, r, alignment=1.5, use_tilts=True))
    bm = beam_matrix(30.0, "convex") if cs == "beam" else np.eye(4)
    m = rotation_matrix(h + 1.5, p, r, orientation="down", gimbal_pitch=True)
    inst = np.einsum("ij,ncj->nci", bm, v.astype(float))
    want = np.concatenate([np.einsum("nij,ncj->nci", m, inst[..., :3]), inst[..., 3:]], axis=-1)
    assert got.dtype == np.float32 and got.shape == v.shape
    np.testing.assert_allclose(got, want, rtol=0, atol=5e-6)


def test_group_median_of_full_ensembles_in_any_order():
    rng = np.random.default_rng(11)
    g = np.repeat(np.arange(4), 6)
    pos = np.tile(np.arange(6), 4)
    x = rng.normal(size=(24, 3))
    x[rng.random(x.shape) < 0.2] = np.nan
    want = _median_reference(x, g, 4)
    np.testing.assert_array_equal(group_median(x, g, pos, 4, 6), want)  # in order: the copy
    o = rng.permutation(24)
    np.testing.assert_array_equal(group_median(x[o], g[o], pos[o], 4, 6), want)  # shuffled: the scatter


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gyro_reuse_matches_interpolating_each_window(seed):
    """GyroAtSamples over sliding windows (logs added and dropped, gaps, NaN headings, shared
    and interleaved sample times) equals interp_circular_deg of each whole window, bit for bit."""
    from adcpkit.core.interp import interp_circular_deg
    from adcpkit.stages.pings.gyro_reuse import GyroAtSamples

    rng = np.random.default_rng(seed)
    ns = 10**9
    n = 6000
    th = np.cumsum(rng.choice([ns, ns, ns, 7 * ns, ns // 3], n)).astype(np.int64)
    hh = (rng.normal(0, 40, n).cumsum() % 360.0)
    hh[rng.random(n) < 0.02] = np.nan
    ta = np.unique(np.r_[th[rng.random(n) < 0.5], th[0] + rng.integers(0, int(th[-1] - th[0]), n)])
    cache = GyroAtSamples(5.0)
    reused = 0
    for k in range(12):
        a, b = int(k * n / 16), int(min(n, (k + 5) * n / 16))
        wt, wh = th[a:b].copy(), hh[a:b].copy()
        if k % 4 == 3:  # a log overlapping the window: another sample among the others
            wh[len(wh) // 2] += 1.0
        q = ta[(ta >= wt[0] - 3 * ns) & (ta <= wt[-1] + 3 * ns)]
        reused += cache._reuse(q, wt, wh) is not None
        got = cache.gyro(q, wt, wh)
        want = interp_circular_deg(q, wt, wh, max_gap_s=5.0)
        assert got.tobytes() == want.tobytes(), k
    assert reused >= 6  # most windows after the first reuse values


@pytest.mark.parametrize("cs", ["beam", "earth"])
def test_edit_codes_give_the_first_failing_test(cs):
    """edit_codes (the masks applied last to first) equals marking each ping-bin with the
    first failing test, test by test in order."""
    from adcpkit.stages.pings.editing import beam_min, edit_codes

    rng = np.random.default_rng(7)
    n, nc = 300, 30
    vel = rng.normal(0, 0.5, (n, nc, 4)).astype(np.float32)
    vel[rng.random(vel.shape) < 0.05] = np.nan
    earth = rng.normal(0, 0.5, (n, nc, 4)).astype(np.float32)
    earth[rng.random(earth.shape) < 0.05] = np.nan
    corr = rng.integers(0, 256, (n, nc, 4)).astype(np.uint8)
    pg = rng.integers(0, 101, (n, nc, 4)).astype(np.uint8)
    rmin = rng.uniform(1, 60, n)
    rmin[rng.random(n) < 0.3] = np.nan
    attrs = {"coordinate_system": cs, "beam_angle": 30.0, "cell_size": 2.0}
    dist = 2 + 2.0 * np.arange(nc)
    edit = PingEditOptions(correlation_min=120, pg_min=30, error_velocity_max=0.8, top_bins=2,
                           weak_profile_percent=60).resolved(attrs)
    pgv = beam_min(pg) if cs == "beam" else pg[..., 0].astype(np.int16) + pg[..., 3]
    with np.errstate(invalid="ignore"):
        tests = [("bad_value", ~np.isfinite(vel.sum(axis=-1) + earth[..., 0] + earth[..., 1])),
                 ("correlation", beam_min(corr) < edit.correlation_min),
                 ("percent_good", pgv < edit.pg_min),
                 ("error_velocity", np.abs(earth[..., 3]) > edit.error_velocity_max),
                 ("sidelobe", (dist + 1.0)[None, :] > (rmin * np.cos(np.deg2rad(30.0)))[:, None]),
                 ("top_bins", np.broadcast_to(np.arange(nc) < 2, (n, nc)))]
    want = np.zeros((n, nc), np.int8)
    for name, mask in tests:
        want[(want == 0) & mask] = edit_code(name)
    weak = 100.0 * (want[:, 1:20] == 0).sum(axis=1) / 19 < 60
    want[(want == 0) & weak[:, None]] = edit_code("weak_profile")
    np.testing.assert_array_equal(edit_codes(vel, earth, corr, pg, rmin, attrs, dist, edit), want)
