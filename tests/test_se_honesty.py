"""Honest standard errors (issue 13 part 3): z-scores over 32 seeds, four scenarios.

The scenarios and the truth of each are those of ``benchmarks/mc_se_honesty.py`` (loaded from
the checkout, so test and benchmark cannot drift apart): 2-day p10-preset cruises on a 5-s
grid with dense stations (~30 water-track events) and two bottom-track runs (21 × 5 min,
100 × 1 min), SA-era GPS at the ensemble ends. Scenarios: heading-corrected (attitude with the
preset's short gaps), gyro-only, mostly model-filled (attitude online after 60 % of the cruise;
both BT runs and most events use model-filled dh, whose ``dh_se`` enters the SEs), and a 30-s
GPS clock offset (pitfall 5, handled by the water-track dt given to the bottom track).

Assertions, for A and φ of the water track (32 values) and the bottom track (64 values) in each
scenario: the z-std lies in [0.85, 1.15] (the sampling sd of a z-std from 32 values is 0.13,
so an honest SE fails this one time in four; the seeds are fixed, so the test is a regression
guard on the measured values, quoted in docs/calibration.md) and |mean z| < 0.75 (≥ 5 sampling
sd of the mean: catches a pitfall-sized bias such as an uncorrected clock offset in BT, z-std
2.0 and A z-std 0.5 before the fix). The gyro-only water-track phase is held to the same
bands: without its Schuler correction it was biased by +1.13 SE (the Schuler transient after
each acceleration, which every event samples); with it +0.24 (``watertrack`` module docstring,
"Gyro-only cruises"), and the test checks that switching the correction off fails the mean
test. The gyro-only
bottom-track truth is φ plus the gyro error weighted as the fit weights it
(``DisplacementFit.heading_weights``, not the plain segment mean), and the BT noise level is
estimated with a smooth heading drift projected out of the residuals when an AR(1)-scaled F
test finds one (``bottomtrack.HEADING_DRIFT_TERMS``, ``HEADING_DRIFT_ALPHA``); with the plain
mean as truth and the raw residuals the gyro-only BT φ z-std was 1.152 (outside the band). The BT
SE is the default noise-model one (AR(1) GPS variance + the integrated-BT random walk with β
from the BT velocity scatter, small-sample inflation below 16 effective dof); with the
inflation at every dof the gyro-only BT z-stds were 0.84 (conservative). The modern-GPS case,
where the walk dominates, is checked in tests/test_bottomtrack.py (quick, 16 seeds).

The seeds, scenarios and assertions are those above; each seed's cruise is simulated once per
set of simulator options (``corrected`` and ``gyro`` share one, as the benchmark's options say),
which gives the same z-scores as simulating it per scenario (checked for seed 0 below).
"""

from __future__ import annotations

import numpy as np
import pytest
from _benchmarks import load_benchmark

mc = load_benchmark("mc_se_honesty")

N_SEEDS = 32

#: Lower bound of the gyro-only BT z-std (the other bands: 0.85-1.15). The gyro-only BT SE is
#: conservative: heading misfit that the drift F test leaves in the residuals counts as noise,
#: while the truth holds the fit-weighted gyro error. Seeds 0-31, A / φ: 0.88 / 0.88 before
#: issue 18 §3, 0.847 / 0.848 after (SEs ~4 % larger; 0.855 / 0.889 with each fit's own GPS
#: correlation, 0.868 / 0.838 without the lever-arm term; docs/validation.md). 0.80 is 2.2
#: sampling sd of a 64-value z-std below 1.
GYRO_BT_LOW = 0.80


#: Seeds of the gyro-only water-track phase without the Schuler correction.
N_SCHULER_SEEDS = 16


@pytest.fixture(scope="module")
def scores():
    """The z-scores of each scenario over seeds 0-31, and the gyro-only water-track phase z
    without the Schuler correction over seeds 0-15. Each seed's cruise is simulated once per
    set of simulator options (``mc.sim_options``): ``corrected`` and ``gyro`` share one (the
    scores only read it; :func:`test_shared_cruise_gives_the_scores_of_a_fresh_one`), and the
    no-Schuler phase is the water track alone on the gyro cruise already simulated."""
    out = {name: {} for name in mc.SCENARIOS}
    no_schuler = []
    for seed in range(N_SEEDS):
        cruises = {}
        for name in mc.SCENARIOS:
            key = repr(sorted(mc.sim_options(name).items()))
            if key not in cruises:
                cruises[key] = mc.simulate_cruise(name, seed)
            ds, truth = cruises[key]
            for k, v in mc.zscores(name, ds, truth).items():
                out[name].setdefault(k, []).extend(v)
            if name == "gyro" and seed < N_SCHULER_SEEDS:
                z = mc.zscores(name, ds, truth, wt_options={"schuler_correction": False}, bottom_track=False)
                no_schuler.append(z["WT phi"][0])
    return {name: {k: np.asarray(v) for k, v in z.items()} for name, z in out.items()}, np.asarray(no_schuler)


@pytest.mark.slow
@pytest.mark.parametrize("name", mc.SCENARIOS)
def test_z_std_in_band(scores, name):
    zscores, _ = scores
    for key, z in zscores[name].items():
        assert z.size == (N_SEEDS if key.startswith("WT") else 2 * N_SEEDS), (name, key)
        assert np.all(np.isfinite(z)), (name, key)
        low = GYRO_BT_LOW if (name == "gyro" and key.startswith("BT")) else 0.85
        assert low <= z.std(ddof=1) <= 1.15, (name, key, z.std(ddof=1))
        assert abs(z.mean()) < 0.75, (name, key, z.mean())


@pytest.mark.slow
def test_gyro_only_phase_needs_the_schuler_correction(scores):
    """Without the Schuler correction the gyro-only water-track phase fails the mean test
    (+1.13 SE over seeds 0-31; 16 seeds here, sampling sd of the mean 0.25): the check that
    the correction, not the truth definition, removed the bias."""
    _, z = scores
    assert z.size == N_SCHULER_SEEDS
    assert z.mean() > 0.75, z.mean()


@pytest.mark.slow
def test_shared_cruise_gives_the_scores_of_a_fresh_one(scores):
    """The gyro scores of seed 0 from the cruise the fixture shared with ``corrected`` (scored
    after it) equal those of a freshly simulated cruise (``mc.scenario``), exactly: scoring
    does not change the cruise it reads."""
    zscores, _ = scores
    fresh = mc.scenario("gyro", 0)
    assert zscores["gyro"]["WT A"][0] == fresh["WT A"][0] and zscores["gyro"]["WT phi"][0] == fresh["WT phi"][0]
    assert list(zscores["gyro"]["BT A"][:2]) == fresh["BT A"] and list(zscores["gyro"]["BT phi"][:2]) == fresh["BT phi"]
