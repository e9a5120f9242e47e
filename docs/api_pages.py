"""Write the API reference: one page per subpackage of adcpkit, generated from the package tree.

Each page holds the subpackage's docstring (its table of contents) and, for every public module
in it (a name without a leading underscore), that module's docstring and public members from
their numpydoc docstrings. The pages are generated into the build's copy of the docs by
``build_docs.py`` (``python docs/api_pages.py OUT_DIR`` writes them anywhere), so that a module
moved or split inside a subpackage needs no edit here.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: sections of the index page: (title, packages in order)
SECTIONS = (
    ("The package and its exceptions", ("adcpkit",)),
    ("Data model and geometry", ("adcpkit.core",)),
    ("Readers and writers", ("adcpkit.io",)),
    ("The stages of the method", ("adcpkit.stages",)),
    ("The chain and the run folder", ("adcpkit.chain",)),
    ("Reports: tables, figures, text", ("adcpkit.report",)),
    ("User interface: command line and widgets", ("adcpkit.ui",)),
    ("Simulator", ("adcpkit.simulate",)),
)


def _public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split(".")[1:])


def subpackages(package: str = "adcpkit") -> list[str]:
    """Every public package below `package` (itself included), depth first, in name order.

    Parameters
    ----------
    package : str
        Dotted name of the root package.

    Returns
    -------
    list of str
        Dotted package names.
    """
    mod = importlib.import_module(package)
    out = [package]
    for info in sorted(pkgutil.iter_modules(mod.__path__), key=lambda i: i.name):
        full = f"{package}.{info.name}"
        if info.ispkg and _public(full):
            out.extend(subpackages(full))
    return out


def modules_of(package: str) -> list[str]:
    """The public plain modules directly inside `package`, in name order.

    Parameters
    ----------
    package : str
        Dotted name of a package.

    Returns
    -------
    list of str
        Dotted module names (``__main__`` left out).
    """
    mod = importlib.import_module(package)
    return [f"{package}.{i.name}" for i in sorted(pkgutil.iter_modules(mod.__path__), key=lambda i: i.name)
            if not i.ispkg and _public(f"{package}.{i.name}") and i.name != "__main__"]


def page_text(package: str) -> str:
    """The MyST page of one package: its docstring, then each of its public modules.

    Parameters
    ----------
    package : str
        Dotted package (or, for ``adcpkit.exceptions``, module) name.

    Returns
    -------
    str
        Markdown with eval-rst automodule directives.
    """
    mod = importlib.import_module(package)
    # a package whose __init__ only gathers its modules' names shows its docstring alone (the
    # names are documented once, in their modules); one that defines names itself shows them
    own = [n for n in getattr(mod, "__all__", ()) if getattr(mod.__dict__.get(n), "__module__", None) == package]
    members = ["   :members:"] if own or not hasattr(mod, "__path__") else []
    lines = [f"# `{package}`", "", "```{eval-rst}", f".. automodule:: {package}", *members, "```", ""]
    if hasattr(mod, "__path__"):
        for name in modules_of(package):
            lines += [f"## `{name}`", "", "```{eval-rst}", f".. automodule:: {name}", "   :members:", "```", ""]
    return "\n".join(lines)


def write_pages(out: Path) -> list[Path]:
    """Write ``index.md`` and one page per subpackage into `out`.

    Parameters
    ----------
    out : pathlib.Path
        Folder of the API pages (created; existing ``adcpkit*.md`` pages in it are replaced).

    Returns
    -------
    list of pathlib.Path
        The pages written, the index first.
    """
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("adcpkit*.md"):
        old.unlink()
    packages = subpackages()
    written = []
    index = ["# API reference", "",
             "One page per subpackage: its table of contents, then every public module in it with",
             "the public functions and classes (its `__all__`) from their numpydoc docstrings. The",
             "folders follow the method: imports run ui → chain → stages → core, io; `report` reads",
             "the results of the stages.", ""]
    placed = set()
    for title, roots in SECTIONS:
        members = [p for p in packages
                   if any(p == r or (r != "adcpkit" and p.startswith(r + ".")) for r in roots)]
        members = [m for m in members if m not in placed]
        placed.update(members)
        index += [f"## {title}", "", "```{toctree}", ":maxdepth: 1", "", *members, "```", ""]
        for name in members:
            path = out / f"{name}.md"
            path.write_text(page_text(name))
            written.append(path)
    (out / "index.md").write_text("\n".join(index))
    return [out / "index.md", *written]


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    for p in write_pages(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "_build" / "api"):
        print(p)
