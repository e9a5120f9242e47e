"""How invariant the calibration is when the simulated world is turned (issue 18 §1).

    python benchmarks/world_invariance.py [--seeds 4] [--raw-seeds 1] [--gaps]

For each seed, the ``modern`` ensemble cruise (2.5 days) and, with ``--raw-seeds``, the raw
cruise of tests/test_invariance.py (``RAW_CRUISE``: raw pings → :func:`adcpkit.average_pings`)
are made in the identity world and rotated by 67°, by 90°, with east and north swapped and
mirrored (:class:`adcpkit.simulate.world.WorldTransform`), then calibrated. Prints, per
transform, the largest change over the final, water-track and bottom-track estimates of A and of
sense·φ, in units of the identity world's SEs, and the worst case over everything. Without
``--gaps`` the cruises have no attitude gaps (as the tests); with it they keep the preset's short
gaps, whose gyro-model fill follows the north velocity and is not rotation-invariant by design.
About 3 s per ensemble cruise and 40 s per raw cruise.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def _estimates(res):
    out = [("final", res)]
    if res.watertrack is not None:
        out.append(("WT", res.watertrack))
    if res.bottomtrack is not None:
        out += [(f"BT{i}", f.fit) for i, f in enumerate(res.bottomtrack.fits)]
    return out


def _changes(res, ref, sense):
    worst_a = worst_p = 0.0
    for (_, a), (_, b) in zip(_estimates(res), _estimates(ref)):
        worst_a = max(worst_a, abs(a.amplitude - b.amplitude) / b.amplitude_se)
        worst_p = max(worst_p, abs(sense * a.phase_deg - b.phase_deg) / b.phase_se_deg)
    return worst_a, worst_p


def main(argv=None) -> None:
    import adcpkit
    from adcpkit.simulate import cruise
    from adcpkit.simulate.raw import write_raw_pings
    from adcpkit.simulate.world import WorldTransform

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--raw-seeds", type=int, default=0)
    p.add_argument("--gaps", action="store_true")
    args = p.parse_args(argv)
    worlds = {"rot 67": WorldTransform(67.0), "rot 90": WorldTransform(90.0),
              "swap E/N": WorldTransform.swap_east_north(), "mirror": WorldTransform(0.0, mirror=True)}
    extra = {} if args.gaps else {"short_gaps_per_day": 0.0}

    def cal(ds):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return adcpkit.calibrate(ds)

    def ensemble(seed, w):
        return cal(cruise("modern", seed, world=w, **extra)[0])

    def raw(seed, w):
        from test_invariance import RAW_CRUISE

        from adcpkit.stages.pings import average_pings
        kw = dict(RAW_CRUISE, **extra)
        with tempfile.TemporaryDirectory(prefix="world_") as d:
            files, _ = write_raw_pings(d, "modern", seed, pings_per_file=20000, world=w, **kw)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ds = average_pings(*files["enr"], *files["n1r"], *files["n2r"], progress=False)
        return cal(ds)

    t0 = time.perf_counter()
    rows = []
    for kind, make, seeds in (("ensemble", ensemble, range(args.seeds)), ("raw", raw, range(4, 4 + args.raw_seeds))):
        for seed in seeds:
            ref = make(seed, WorldTransform())
            for name, w in worlds.items():
                da, dp = _changes(make(seed, w), ref, w.sense)
                rows.append((kind, seed, name, da, dp))
                print(f"{kind:8s} seed {seed:2d} {name:9s} max |dA| {da:.4f} SE  max |d(sense*phi)| {dp:.4f} SE",
                      flush=True)
    print(f"{time.perf_counter() - t0:.0f} s; gaps {'on' if args.gaps else 'off'}")
    for kind in ("ensemble", "raw"):
        sel = [r for r in rows if r[0] == kind]
        if sel:
            print(f"worst {kind}: A {max(r[3] for r in sel):.4f} SE, phi {max(r[4] for r in sel):.4f} SE "
                  f"({len(sel)} transformed cruises)")


if __name__ == "__main__":
    main()
