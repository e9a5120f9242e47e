"""The code a chain kernel runs first (adcpkit.chain.warm_up): the imports of its notebooks."""

from __future__ import annotations

import sys

import nbformat

from adcpkit.chain.checks import notebook_dir
from adcpkit.chain.config import NOTEBOOKS
from adcpkit.chain.warm_up import notebook_imports, warm_up_code, warm_up_for_config


def _notebook(path, *cells):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    nbformat.write(nb, str(path))
    return path


def test_the_package_chain_warms_up_its_own_imports():
    """The package's chain (notebooks 01-05) imports the workbench, the report's figures and
    tables and the widgets, each once, in the order of the notebooks."""
    stmts = notebook_imports([notebook_dir() / f"{n}.ipynb" for n in NOTEBOOKS])
    assert stmts[0] == "import adcpkit"
    for needed in ("from adcpkit.chain import workbench", "from adcpkit.report import figures, tables",
                   "from adcpkit.ui import widgets"):
        assert needed in stmts
    assert len(stmts) == len(set(stmts))
    assert warm_up_for_config({}, notebook_dir()) == warm_up_code([notebook_dir() / f"{n}.ipynb" for n in NOTEBOOKS])


def test_imports_found_and_left_out(tmp_path):
    """Top-level imports of code cells; magics, star and __future__ imports, nested imports,
    markdown and a cell that does not parse left out."""
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_code_cell("%config InlineBackend.figure_formats = ['retina']\nimport json, os\n"
                                  "from pathlib import Path as P"),
        nbformat.v4.new_markdown_cell("import not_code"),
        nbformat.v4.new_code_cell("from __future__ import annotations\nfrom math import *\n"
                                  "def f():\n    import csv\n"),
        nbformat.v4.new_code_cell("import glob\nif x ="),
        nbformat.v4.new_code_cell("!ls\nimport textwrap"),
    ])
    nbformat.write(nb, str(tmp_path / "a.ipynb"))
    assert notebook_imports([tmp_path / "a.ipynb", tmp_path / "missing.ipynb"]) == [
        "import json, os", "from pathlib import Path as P", "import textwrap"]


def test_warm_up_code_imports_without_binding_and_skips_failures(tmp_path):
    """The warm-up imports each module (sys.modules) but binds no name in the kernel's namespace,
    and an import that fails is skipped (its notebook shows the error)."""
    _notebook(tmp_path / "a.ipynb", "import adcpkit_no_such_module\nimport colorsys")
    sys.modules.pop("colorsys", None)
    namespace: dict = {}
    exec(warm_up_for_config({"notebook_dir": str(tmp_path), "notebooks": ["a"]}, tmp_path), namespace)
    assert "colorsys" in sys.modules
    assert not set(namespace) - {"__builtins__"}


def test_a_configuration_of_other_notebooks_warms_up_theirs(tmp_path):
    """A chain of other notebooks (``notebook_dir``, relative to the configuration's folder, and
    ``notebooks`` by prefix) imports what they import, not the package's report and widgets."""
    d = tmp_path / "nbs"
    d.mkdir()
    _notebook(d / "first.ipynb", "import json")
    _notebook(d / "second.ipynb", "import os\nimport json")
    code = warm_up_for_config({"notebook_dir": "nbs", "notebooks": ["first", "sec"]}, tmp_path)
    assert "['import json', 'import os']" in code and "adcpkit" not in code


def test_a_second_kernel_also_imports_what_the_stages_import_on_first_use(tmp_path):
    """The second kernel of notebooks run side by side (off the critical path) also imports the
    stages' first-use modules (dask.array and distributed for xarray, netCDF4, scipy.optimize,
    ...), after the notebooks' imports; not for notebooks that do not import adcpkit."""
    from types import SimpleNamespace

    from adcpkit.chain.warm_up import STAGE_IMPORTS, warm_up_for_run

    package = SimpleNamespace(notebook_dir=notebook_dir(), notebooks=NOTEBOOKS)
    plain, second = warm_up_for_run(package), warm_up_for_run(package, stage_imports=True)
    assert all(s not in plain and s in second for s in STAGE_IMPORTS)
    assert second.index("import adcpkit") < second.index(STAGE_IMPORTS[0])
    _notebook(tmp_path / "a.ipynb", "import json")
    other = SimpleNamespace(notebook_dir=tmp_path, notebooks=("a",))
    assert warm_up_for_run(other, stage_imports=True) == warm_up_for_run(other)
