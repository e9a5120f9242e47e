"""Build the HTML documentation: run the notebook chain on a sample, then Sphinx.

Usage: python docs/build_docs.py [--out docs/_build/html] [--sample modern] [--run-dir RUN_DIR]

The notebooks are rendered from an executed run, so their figures and tables show: the chain
runs on the sample (``modern`` by default, the short cruise) into a temporary folder, unless
``--run-dir`` names a finished run folder whose ``notebooks/`` to use. Sphinx runs with ``-W``
(warnings are errors: a broken docstring or cross-reference fails the build). Needs the
``docs`` extra: ``pip install -e '.[docs]'``.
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


def executed_notebooks(sample: str, tmp: Path) -> Path:
    """Run the chain on a sample with figures inline in the notebooks; return its notebooks/."""
    sys.path.insert(0, str(ROOT))
    from adcpkit.chain.runner import run_chain

    saved = os.environ.pop("MPLBACKEND", None)  # the kernel's inline backend keeps the figures
    try:
        summary = run_chain({"cruise": f"sample:{sample}", "runs_dir": str(tmp / "runs"),
                             "cell_timeout_s": 600})
    finally:
        if saved is not None:
            os.environ["MPLBACKEND"] = saved
    return Path(summary["run_dir"]) / "notebooks"


def build(out: Path, *, sample: str = "modern", run_dir: Path | None = None, quiet: bool = False) -> Path:
    """Build the HTML docs into `out`; return `out`. Raises CalledProcessError on a warning."""
    with tempfile.TemporaryDirectory(prefix="adcpkit-docs-") as tmp:
        tmp = Path(tmp)
        src = tmp / "src"
        shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "__pycache__"))
        write_pages(src / "api")
        nbs = (Path(run_dir) / "notebooks") if run_dir else executed_notebooks(sample, tmp)
        (src / "notebooks").mkdir(exist_ok=True)
        for name in NOTEBOOKS:
            shutil.copy(nbs / f"{name}.ipynb", src / "notebooks" / f"{name}.ipynb")
        cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-d", str(tmp / "doctrees"),
               str(src), str(out)] + (["-q"] if quiet else [])
        subprocess.run(cmd, check=True, cwd=str(ROOT), env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(DOCS / "_build" / "html"), help="output folder")
    parser.add_argument("--sample", default="modern", choices=("modern", "p10"), help="sample cruise run")
    parser.add_argument("--run-dir", default=None, help="use this finished run folder's notebooks")
    args = parser.parse_args()
    out = build(Path(args.out), sample=args.sample, run_dir=Path(args.run_dir) if args.run_dir else None)
    print(f"docs built: {out / 'index.html'}")


if __name__ == "__main__":
    main()
