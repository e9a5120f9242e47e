"""Accuracy of the local metres on noise-free tracks integrated on WGS84 (not a test).

The tracks, the independent RK4 integrator and the cruise builder are those of
``tests/test_geodesy.py`` (A = 1, φ = 0, BT = exact ensemble-mean ground velocity, ocean at
rest). Prints A − 1 and φ of the bottom-track displacement fit and of the water track for
loops and survey grids at several latitudes, and the effect of fixes inside turning BT
ensembles (docs/validation.md, "Remaining accuracy limits").

Usage: python benchmarks/geodesy_accuracy.py
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_geodesy import _cruise, _grid, _square  # noqa: E402

from adcpkit.stages.bottomtrack import fit_displacement  # noqa: E402
from adcpkit.stages.watertrack import watertrack_calibration  # noqa: E402

LATS = (("equator", 150.0, 0.0), ("26S", 30.0, -26.0), ("26N", -40.0, 26.0),
        ("62S", 150.0, -62.0), ("62N", -20.0, 62.0), ("80N", 10.0, 80.0))


def _row(label, A, phi):
    print(f"  {label:<44s} A - 1 = {A - 1:+.2e}   phi = {phi:+.6f} deg")


def main() -> None:
    warnings.simplefilter("ignore")
    print("bottom track, 9-km square loop, 1-min ensembles, fixes at the ensemble ends")
    for name, lon0, lat0 in LATS:
        f = fit_displacement(_cruise(_square(), lon0, lat0), se="white")
        _row(name, f.amplitude, f.phase_deg)
    print("bottom track, lawn-mower grid (five 9-km legs), 10-s ensembles and fixes")
    for name, lon0, lat0 in LATS:
        f = fit_displacement(_cruise(_grid(), lon0, lat0, ens_s=10.0, fix_s=10), se="white")
        _row(name, f.amplitude, f.phase_deg)
    print("water track, two 15-km loops at 5 m/s, 5-min ensembles, 10-s fixes")
    for name, lon0, lat0 in LATS:
        ds = _cruise(_square(15000.0, speed=5.0, loops=2, start_course=45.0), lon0, lat0,
                     ens_s=300.0, fix_s=10, n_bins=20, speed=5.0)
        w = watertrack_calibration(ds)
        _row(f"{name} ({w.n_used} events)", w.amplitude, w.phase_deg)
    print("bottom track at 26 N: BT ensemble means against fixes inside turning ensembles")
    for ens, fix in ((60.0, None), (60.0, 10), (60.0, 1), (300.0, None), (300.0, 10)):
        for shape, legs in (("grid", _grid()), ("loop", _square())):
            f = fit_displacement(_cruise(legs, 10.0, 26.0, ens_s=ens, fix_s=fix), se="white")
            where = "ensemble ends" if fix is None else f"{fix}-s fixes"
            _row(f"{shape}, {ens:.0f}-s ensembles, {where} (rms {f.rms_2d_m:.1f} m)",
                 f.amplitude, f.phase_deg)


if __name__ == "__main__":
    main()
