"""Build the HTML documentation: run the notebook chain on a sample, then Sphinx.

Usage: python docs/build_docs.py [--out docs/_build/html] [--sample modern] [--run-dir RUN_DIR]
[--versions 0.1.0 0.2.0 ...] [--verbose]

The notebooks are rendered from an executed run, so their figures and tables show (and the
figure gallery, ``gallery.md``, is written from its ``figures/``): the chain
runs on the sample (``modern`` by default, the short cruise) into a temporary folder, unless
``--run-dir`` names a finished run folder whose ``notebooks/`` to use. Sphinx runs with ``-W``
(warnings are errors: a broken docstring or cross-reference fails the build) and prints only
the warnings and the path of the site (``--verbose``: Sphinx's progress). Needs the
``docs`` extra: ``pip install -e '.[docs]'``. ``--versions`` lists the versions whose sites are
published side by side, each in a sibling folder named after it, for the navbar's version
switcher (a static list: it works offline; default: this version only).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
from adcpkit.chain.config import NOTEBOOKS  # noqa: E402  (the default chain, 01-05: one list)

sys.path.insert(0, str(DOCS))
from api_pages import write_pages  # noqa: E402  (one API page per subpackage, from the package tree)


def executed_run(sample: str, tmp: Path) -> Path:
    """Run the chain on a sample with figures inline in the notebooks; return its run folder."""
    sys.path.insert(0, str(ROOT))
    from adcpkit.chain.runner import run_chain

    saved = os.environ.pop("MPLBACKEND", None)  # the kernel's inline backend keeps the figures
    try:
        summary = run_chain({"cruise": f"sample:{sample}", "runs_dir": str(tmp / "runs"),
                             "cell_timeout_s": 600})
    finally:
        if saved is not None:
            os.environ["MPLBACKEND"] = saved
    return Path(summary["run_dir"])


def write_gallery(run_dir: Path, src: Path) -> None:
    """``gallery.md``: the run's figures with the captions of the cruise-report section
    (:data:`adcpkit.report.section_text.FIGURES`), the PNGs copied into ``gallery/``."""
    from adcpkit.report.section_text import FIGURES

    (src / "gallery").mkdir(exist_ok=True)
    lines = ["# Figure gallery", "",
             f"The figures of one run of the chain (cruise `{run_dir.name}`), as `adcpkit run` writes them into "
             "`figures/` and the cruise-report section (`report/calibration.html`) shows them; the notebook "
             "pages show them in context.", ""]
    for entry in FIGURES:
        png = run_dir / "figures" / f"{entry.stem}.png"
        if not png.exists():
            continue
        shutil.copy(png, src / "gallery" / png.name)
        lines += [f"## {entry.title}", "", f"```{{figure}} gallery/{png.name}", f":alt: {entry.title}",
                  ":width: 100%", "", entry.caption, "```", ""]
    (src / "gallery.md").write_text("\n".join(lines), encoding="utf-8")


def copy_notebook(src: Path, dst: Path) -> None:
    """Copy an executed notebook for the site, its injected parameters cell (the run's values,
    with the build machine's temporary paths) tagged ``remove-cell`` so that it is not shown;
    the notebook's own ``parameters`` cell (the defaults) stays."""
    import json

    nb = json.loads(src.read_text(encoding="utf-8"))
    for cell in nb.get("cells", []):
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        if "injected-parameters" in tags and "remove-cell" not in tags:
            tags.append("remove-cell")
    dst.write_text(json.dumps(nb, indent=1), encoding="utf-8")


def build(out: Path, *, sample: str = "modern", run_dir: Path | None = None, quiet: bool = False,
          versions: list[str] | None = None) -> Path:
    """Build the HTML docs into `out`; return `out`. Raises CalledProcessError on a warning.
    `versions`: the versions of the switcher (sibling folders), None for this one only."""
    with tempfile.TemporaryDirectory(prefix="adcpkit-docs-") as tmp:
        tmp = Path(tmp)
        src = tmp / "src"
        shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "__pycache__"))
        write_pages(src / "api")
        run = Path(run_dir) if run_dir else executed_run(sample, tmp)
        nbs = run / "notebooks"
        write_gallery(run, src)
        (src / "notebooks").mkdir(exist_ok=True)
        for name in NOTEBOOKS:
            copy_notebook(nbs / f"{name}.ipynb", src / "notebooks" / f"{name}.ipynb")
        cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-d", str(tmp / "doctrees"),
               str(src), str(out)] + (["-q"] if quiet else [])
        if versions:
            cmd += ["-A", "adcpkit_versions=" + ",".join(versions)]
        subprocess.run(cmd, check=True, cwd=str(ROOT), env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(DOCS / "_build" / "html"), help="output folder")
    parser.add_argument("--sample", default="modern", choices=("modern", "p10"), help="sample cruise run")
    parser.add_argument("--run-dir", default=None, help="use this finished run folder's notebooks")
    parser.add_argument("--versions", nargs="+", default=None,
                        help="versions of the version switcher, each published in a sibling folder named after it")
    parser.add_argument("--verbose", action="store_true", help="show Sphinx's progress (default: warnings only)")
    args = parser.parse_args()
    out = build(Path(args.out), sample=args.sample, run_dir=Path(args.run_dir) if args.run_dir else None,
                quiet=not args.verbose, versions=args.versions)
    print(f"docs built: {out / 'index.html'}")


if __name__ == "__main__":
    main()
