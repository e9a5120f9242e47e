"""What a chain kernel runs as soon as it starts: the imports of the notebooks it will run.

A chain kernel starts while the runner checks the configuration and prepares the run folder
(:meth:`adcpkit.chain.engines.ChainKernel.start`), and imports then what its notebooks will
import, on a CPU of its own. The imports are read from the notebooks' code cells (the import
statements at the top level of each cell; IPython magics skipped), so a chain of other
notebooks (a configuration's ``notebook_dir``) imports what it uses, not the package's report
and widgets (4–5 CPU s for a notebook that imports only ``json``). A statement that fails is
skipped: its error is the notebook's to show. The objects of the imports are then frozen
(:func:`gc.freeze`: never collected, which they would not be anyway), so that the two full
collections of each namespace reset (``%reset -f``) and Python's own do not walk them again
(~1 s of CPU over a chain).

The second kernel of notebooks run side by side (:func:`adcpkit.chain.engines.execute_kernel`)
starts while the first runs notebook 01, off the run's critical path, so it also imports what
the stages import on first use (:data:`STAGE_IMPORTS`), which the first kernel does in 01.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

__all__ = ["STAGE_IMPORTS", "notebook_imports", "warm_up_code", "warm_up_for_config", "warm_up_for_run"]

#: What the chain's stages import on first use, not at the top of a notebook (1.5 CPU s in the
#: p10 notebook 01): xarray's check for dask arrays and its netCDF write lock import dask.array
#: and dask.distributed when dask is installed; netCDF4, scipy.optimize and scipy.ndimage; the
#: Agg canvas of the figures written; pandas' Styler (the notebooks' tables).
STAGE_IMPORTS = ("import dask.array", "import distributed", "import netCDF4", "import scipy.optimize",
                 "import scipy.ndimage", "import matplotlib.backends.backend_agg",
                 "import pandas.io.formats.style")

_FREEZE = "import gc as _gc\n_gc.collect()\n_gc.freeze()\ndel _gc\n"


def notebook_imports(paths) -> list[str]:
    """The import statements at the top level of the code cells of the notebooks `paths`, in
    order and each once (``from __future__`` and star imports left out); a notebook that cannot
    be read or a cell that does not parse gives none."""
    out: dict[str, None] = {}
    for path in paths:
        try:
            cells = json.loads(Path(path).read_text(encoding="utf-8")).get("cells", [])
        except (OSError, ValueError, AttributeError):
            continue
        for cell in cells:
            if not isinstance(cell, dict) or cell.get("cell_type") != "code":
                continue
            src = cell.get("source", "")
            src = "".join(src) if isinstance(src, list) else str(src)
            lines = [ln for ln in src.splitlines() if not ln.lstrip().startswith(("%", "!"))]
            try:
                tree = ast.parse("\n".join(lines))
            except SyntaxError:
                continue
            for node in tree.body:
                if isinstance(node, ast.ImportFrom) and (node.module == "__future__"
                                                         or any(a.name == "*" for a in node.names)):
                    continue
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    out[ast.unparse(node)] = None
    return list(out)


def warm_up_code(paths, *, extra=()) -> str:
    """The code a kernel runs first for a chain of the notebooks `paths`: each of their imports
    (:func:`notebook_imports`), then the statements `extra` (e.g. :data:`STAGE_IMPORTS`), each
    in a namespace of its own (the user namespace stays empty), a failing one skipped, then the
    collection and :func:`gc.freeze`."""
    stmts = list(dict.fromkeys([*notebook_imports(paths), *extra]))
    if not stmts:
        return _FREEZE
    return (f"for _stmt in {stmts!r}:\n"
            "    try:\n        exec(_stmt, {})\n"
            "    except Exception:  # the notebook shows it\n        pass\n"
            "del _stmt\n" + _FREEZE)


def warm_up_for_config(raw: dict | None, base: Path) -> str:
    """:func:`warm_up_code` for a configuration's notebooks, from its mapping as read (before it is
    checked): ``notebook_dir`` (relative to `base`; default the package's) and ``notebooks``
    (default the chain's, :data:`adcpkit.chain.config.NOTEBOOKS`); names that are not found are
    left to the check."""
    from adcpkit.chain.checks import notebook_dir, notebook_names, path_in
    from adcpkit.chain.config import NOTEBOOKS

    raw = raw if isinstance(raw, dict) else {}
    try:
        folder = path_in(Path(base), raw["notebook_dir"]) if raw.get("notebook_dir") else notebook_dir()
        names = raw.get("notebooks", list(NOTEBOOKS))
        found = notebook_names(names if isinstance(names, (list, tuple)) else list(NOTEBOOKS), folder)[0]
    except (TypeError, ValueError, OSError):
        folder, found = notebook_dir(), NOTEBOOKS
    return warm_up_code([folder / f"{n}.ipynb" for n in found])


def warm_up_for_run(cfg, *, stage_imports: bool = False) -> str:
    """:func:`warm_up_code` for the notebooks of a checked configuration
    (:class:`adcpkit.chain.runner.RunConfig`: ``notebook_dir``, ``notebooks``); with
    `stage_imports`, :data:`STAGE_IMPORTS` too when the notebooks import adcpkit (a second
    kernel's, off the critical path)."""
    paths = [cfg.notebook_dir / f"{n}.ipynb" for n in cfg.notebooks]
    stages = stage_imports and any("adcpkit" in stmt for stmt in notebook_imports(paths))
    return warm_up_code(paths, extra=STAGE_IMPORTS if stages else ())
