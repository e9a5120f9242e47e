"""core.interp: one gap rule for every stream, checked against a plain loop."""

from __future__ import annotations

import numpy as np
import pytest

from adcpkit.core.interp import interp_circular_deg, interp_linear, stream_window

NS = 1_000_000_000


def _reference(tq, t, v, max_gap_s, outside_s):
    """A loop written from the rule in the module docstring, independently of the vectorised code."""
    out = np.full(tq.size, np.nan)
    for k, q in enumerate(tq):
        if q in t:
            out[k] = v[list(t).index(q)]
            continue
        if q < t[0]:
            out[k] = v[0] if (t[0] - q) <= outside_s * NS else np.nan
            continue
        if q > t[-1]:
            out[k] = v[-1] if (q - t[-1]) <= outside_s * NS else np.nan
            continue
        j = np.searchsorted(t, q)
        if (t[j] - t[j - 1]) > max_gap_s * NS:
            continue
        w = (q - t[j - 1]) / (t[j] - t[j - 1])
        out[k] = v[j - 1] + w * (v[j] - v[j - 1])
    return out


@pytest.mark.parametrize("outside_s", [0.0, 5.0])
def test_linear_matches_a_plain_loop(outside_s):
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.choice([1, 1, 1, 2, 9], size=400)) * NS
    v = rng.normal(size=t.size)
    tq = np.sort(rng.integers(t[0] - 8 * NS, t[-1] + 8 * NS, size=900))
    tq[:20] = t[100:120]  # exact hits
    tq.sort()
    got, = interp_linear(tq, t, v, max_gap_s=5.0, outside_s=outside_s)
    want = _reference(tq, t, v, 5.0, outside_s)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=0, atol=1e-12)


def test_missing_samples_are_gaps_not_values():
    t = np.arange(10) * NS
    v = np.arange(10.0)
    v[4:7] = np.nan
    got, = interp_linear(np.array([5 * NS]), t, v, max_gap_s=2.0)
    assert np.isnan(got[0])
    got, = interp_linear(np.array([5 * NS]), t, v, max_gap_s=5.0)
    assert got[0] == pytest.approx(5.0)


def test_circular_through_north():
    t = np.array([0, NS])
    got = interp_circular_deg(np.array([NS // 2]), t, np.array([350.0, 10.0]), max_gap_s=2.0)
    assert got[0] == pytest.approx(0.0, abs=1e-9) or got[0] == pytest.approx(360.0, abs=1e-9)


def test_window_keeps_the_bracketing_samples():
    t = np.arange(0, 100) * NS
    w = stream_window(t, np.array([50 * NS, 60 * NS]), 2.0)
    assert t[w][0] <= 48 * NS and t[w][-1] >= 62 * NS


def test_circular_interpolation_turns_with_the_compass_and_mirrors():
    """No truth needed: adding a constant to every heading adds it to every interpolated heading,
    and mirroring the headings (h -> -h) mirrors the result, on random headings with gaps; and
    between samples less than 180 deg apart the result lies on the shorter arc between them."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.integers(1, 4, 400)) * NS
    h = rng.uniform(0, 360, t.size)
    tq = np.sort(rng.integers(t[0] - 2 * NS, t[-1] + 2 * NS, 1500))
    base = interp_circular_deg(tq, t, h, max_gap_s=2.5, outside_s=1.0)
    assert np.isfinite(base).sum() > 500
    for c in (37.5, 180.0, 301.0):
        turned = interp_circular_deg(tq, t, (h + c) % 360, max_gap_s=2.5, outside_s=1.0)
        d = (turned - base - c + 180.0) % 360.0 - 180.0
        np.testing.assert_array_equal(np.isnan(turned), np.isnan(base))
        assert np.nanmax(np.abs(d)) < 1e-9
    mirrored = interp_circular_deg(tq, t, (-h) % 360, max_gap_s=2.5, outside_s=1.0)
    d = (mirrored + base + 180.0) % 360.0 - 180.0
    assert np.nanmax(np.abs(d)) < 1e-9
    j = np.clip(np.searchsorted(t, tq), 1, t.size - 1)
    arc = (h[j] - h[j - 1] + 180.0) % 360.0 - 180.0  # the shorter arc from sample j-1 to j
    inside = np.isfinite(base) & (tq > t[j - 1]) & (tq < t[j]) & (np.abs(arc) < 179.0)
    off = (base[inside] - h[j - 1][inside] + 180.0) % 360.0 - 180.0
    frac = off / arc[inside]
    assert (frac > -1e-9).all() and (frac < 1 + 1e-9).all()
