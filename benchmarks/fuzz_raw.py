"""Fuzz of the raw-ping path (issue 20): damaged copies of the raw sample through average_pings.

Usage::

    python benchmarks/fuzz_raw.py [--n 300] [--seed 0] [--named] [--show 20]

The raw sample (data/sample/raw/modern_pings_*: 10,799 OS75 pings in three ENR files with their
N1R/N2R logs) is copied with its logs decompressed, and each mutated set is averaged with
:func:`adcpkit.average_pings` and compared with the clean set's result. The mutations are those
of tests/_damage.py: ``--named`` runs the named ones on the whole sample (issue 20's six cases
and the others found on the sample, each with its declared outcome), then ``--n`` random ones,
each on one of the sample's three recordings (an ENR file of 3,600 pings with its N1R and N2R,
averaged alone against that recording's clean average): 1-4 byte-level damage operations on the
ENR file or a log (flips, zeroed runs, insertions, deletions, duplications, a cut), or 1-40
whole log lines deleted, duplicated or cut short.

Each set ends in one outcome class (tests/_damage.py :func:`classify`): **identical** (the clean
numbers, no warning), **counted** (a counter of the Dataset rose: damaged pings, damaged log
lines, duplicated pings, clock outliers, damaged tags, undated lines, gaps), **warned** (a
CruiseQualityWarning, no counter), **refused** (one of adcpkit's one-line ValueError
subclasses), **silent** (numbers changed with neither) and **crash** (any other exception).
The target is zero silent and zero crash. The table is printed with the largest change of an
ensemble's ``u`` against the clean set per class, the counters that rose, and the silent and
crash cases listed one by one, then the random sets refused or warned with their message.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import _damage as D  # noqa: E402

from adcpkit.stages.pings import raw_files  # noqa: E402


def run(n: int, seed: int, named: bool, show: int) -> dict:
    """Run the named and `n` random mutations; print and return the table."""
    src = raw_files("sample:raw")
    rng = np.random.default_rng(seed)
    rows = []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="adcpkit-fuzz-") as tmp:
        tmp = Path(tmp)
        cleans = {}
        for key, names in [(None, src)] * named + [(r, D.recording_files(src, r)) for r in range(3)]:
            out = D.run_set(D.copy_raw_set(names, tmp / f"clean{key}"))
            if out.error is not None or out.warnings:
                raise SystemExit(f"the clean set is not clean: {out.error!r} {out.warnings}")
            cleans[key] = out
        muts = (D.named_mutations() if named else []) + [D.random_mutation(rng) for _ in range(n)]
        for k, mut in enumerate(muts):
            work = tmp / f"set{k}"
            clean = cleans[mut.recording]
            files = D.copy_raw_set(src if mut.recording is None else D.recording_files(src, mut.recording), work)
            mut.apply(files, np.random.default_rng([seed, k]))
            out = D.run_set(files)
            cls, detail = D.classify(out, clean.ds)
            declared = ""
            if mut.expect.kind != "any":
                try:
                    D.check_expectation(mut, out, clean.ds)
                    declared = "as declared"
                except AssertionError as err:
                    declared = f"NOT AS DECLARED: {err}"
            rows.append((mut.name, "named" if mut.expect.kind != "any" else "random", cls, detail, declared,
                         out.seconds, _max_du(out.ds, clean.ds)))
            for p in work.iterdir():
                p.unlink()
            work.rmdir()
    total = time.perf_counter() - t_start
    _print(rows, total, show)
    return {"rows": rows, "seconds": total}


def _max_du(ds, clean) -> float:
    """Largest |u - u_clean| (m/s) over the ensembles both have (NaN: none in common, or no
    Dataset)."""
    if ds is None:
        return float("nan")
    t, i, j = np.intersect1d(ds["time"].values, clean["time"].values, return_indices=True)
    if not t.size:
        return float("nan")
    with np.errstate(invalid="ignore"):
        d = np.abs(ds["u"].values[i] - clean["u"].values[j])
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else 0.0


def _print(rows, total: float, show: int) -> None:
    counts = collections.Counter((r[1], r[2]) for r in rows)
    print(f"{len(rows)} damaged sets in {total:.0f} s ({total / max(len(rows), 1):.1f} s per set)\n")
    print("| outcome | named | random | all |")
    print("|---|---:|---:|---:|")
    for cls in D.OUTCOMES:
        a, b = counts.get(("named", cls), 0), counts.get(("random", cls), 0)
        print(f"| {cls} | {a} | {b} | {a + b} |")
    print(f"| total | {sum(1 for r in rows if r[1] == 'named')} | {sum(1 for r in rows if r[1] == 'random')} "
          f"| {len(rows)} |\n")
    print("| outcome | sets | largest \\|Δu\\| against the clean set (m/s), median | max |")
    print("|---|---:|---:|---:|")
    for cls in D.OUTCOMES:
        du = np.array([r[6] for r in rows if r[2] == cls and np.isfinite(r[6])])
        if du.size:
            print(f"| {cls} | {du.size} | {np.median(du):.4f} | {du.max():.4f} |")
    print()
    rose = collections.Counter(k.split(" ")[0] for r in rows if r[2] == "counted" for k in r[3].split(", "))
    print("counters that rose (sets): " + ", ".join(f"{k} {v}" for k, v in rose.most_common()))
    bad = [r for r in rows if r[2] in ("silent", "crash") or r[4].startswith("NOT")]
    print(f"\nsilent, crash or not as declared: {len(bad)}")
    for r in bad:
        print(f"  {r[0]}: {r[2]} ({r[3]}) {r[4]}")
    refused = [r for r in rows if r[1] == "random" and r[2] in ("refused", "warned")]
    print(f"\nrandom sets refused or warned: {len(refused)}")
    for r in refused:
        print(f"  {r[0]:40s} {r[2]:9s} {r[3][:150]}")
    named = [r for r in rows if r[1] == "named"]
    if named:
        print("\nnamed mutations:")
        for r in named:
            print(f"  {r[0]:28s} {r[2]:9s} |du| {r[6]:.4f} {r[4] or ''} {r[3][:90]}")
    print(f"\nfirst {show} random sets:")
    for r in [r for r in rows if r[1] == "random"][:show]:
        print(f"  {r[0]:40s} {r[2]:9s} |du| {r[6]:.4f} {r[3][:90]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="random mutations (default 300)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--named", action="store_true", help="run the named mutations first")
    ap.add_argument("--show", type=int, default=20, help="random sets listed (default 20)")
    args = ap.parse_args(argv)
    out = run(args.n, args.seed, args.named, args.show)
    bad = [r for r in out["rows"] if r[2] in ("silent", "crash") or r[4].startswith("NOT")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
