"""The checks of a run configuration that need more than its schema: the notebooks (found, and
in an order where each one's inputs come first), every notebook's parameters, and the cruise
file (opened in full and checked against the data model), each problem in words, so that
:func:`adcpkit.chain.runner.load_config` reports every problem of a configuration at once,
before any kernel starts.
"""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path

from adcpkit.chain.config import chain_parameter_problems, notebook_order_problems, suggest
from adcpkit.io.inputs import resolve_input
from adcpkit.io.sniff import is_netcdf, not_netcdf_reason

__all__ = ["notebook_dir", "declared_parameters", "notebook_names", "chain_problems", "path_in",
           "cruise_problems", "opened_cruise", "damaged_text", "truth_file_text", "DOCS"]

#: The page that documents run configurations.
DOCS = "docs/configuration.md"


def notebook_dir() -> Path:
    """Folder of the notebooks: ``$ADCPKIT_NOTEBOOK_DIR``, the checkout's ``notebooks/``, or the
    copy installed with the package."""
    env = os.environ.get("ADCPKIT_NOTEBOOK_DIR")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[2] / "notebooks"
    if checkout.is_dir():
        return checkout
    from adcpkit.io.sample import installed_data_dir

    return installed_data_dir("adcpkit._notebooks")


def declared_parameters(nb_path: Path) -> dict:
    """Parameter names and default values of a notebook's ``parameters`` cell (its literal
    assignments), read without a kernel."""
    nb = json.loads(Path(nb_path).read_text())
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "code" and "parameters" in cell.get("metadata", {}).get("tags", []):
            src = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
            out = {}
            for node in ast.parse(src).body:
                if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
                    try:
                        out[node.targets[0].id] = ast.literal_eval(node.value)
                    except ValueError:
                        out[node.targets[0].id] = None
            return out
    return {}


def notebook_names(given, nb_dir: Path) -> tuple[tuple[str, ...], list[str]]:
    """The chain's notebook names, each found in `nb_dir` (a number or a unique prefix such as
    ``3`` or ``"03"`` names the notebook that starts with it), and the problems."""
    have = sorted(p.stem for p in nb_dir.glob("*.ipynb"))
    names, problems = [], []
    for nb in given:
        text = f"{nb:02d}" if isinstance(nb, int) else str(nb)
        if text in have:
            names.append(text)
            continue
        matches = [h for h in have if h.startswith(text + "_") or (not isinstance(nb, int) and h.startswith(text))]
        if len(matches) == 1:
            names.append(matches[0])
            continue
        why = (f"matches {', '.join(matches)}" if matches else f"not found in {nb_dir}{suggest(text, have)}")
        problems.append(f"notebooks: {nb!r} {why} (it has {', '.join(have) or 'no notebooks'})")
    return tuple(names), problems


def chain_problems(conf: dict, raw: dict, base: Path):
    """(notebook folder, notebooks, resolved parameters, problems) of a configuration: the
    notebooks found and in order (:func:`adcpkit.chain.config.notebook_order_problems`), and
    every notebook's parameters checked (:func:`adcpkit.chain.config.chain_parameter_problems`)."""
    nb_dir = path_in(base, conf["notebook_dir"] if "notebook_dir" in conf else notebook_dir())
    if "notebook_dir" in conf and not nb_dir.is_dir():
        return nb_dir, (), {}, [f"notebook_dir: {nb_dir} is not a folder"]
    if "notebooks" not in conf:  # a bad list: its problems are already named
        return nb_dir, (), {}, []
    notebooks, problems = notebook_names(conf["notebooks"], nb_dir)
    if problems:
        return nb_dir, notebooks, {}, problems
    problems += notebook_order_problems(notebooks)
    declared = {n: declared_parameters(nb_dir / f"{n}.ipynb") for n in notebooks}
    params = conf.get("parameters", {}) if isinstance(raw.get("parameters", {}), dict) else {}
    resolved, more = chain_parameter_problems(notebooks, params, conf.get("notebook_parameters", {}), declared)
    return nb_dir, notebooks, resolved, problems + more


def path_in(base: Path, value) -> Path:
    """A folder of the configuration: ``~`` expanded, relative to `base` unless absolute, and
    normalised (no ``..``: ``cfg/../runs`` is ``runs``)."""
    path = Path(value).expanduser()
    return Path(os.path.normpath(path if path.is_absolute() else base / path))


def cruise_problems(cruise: str, base: Path) -> tuple[str | None, str | None, list[str]]:
    """The configuration's cruise as the run records it (:func:`adcpkit.io.inputs.resolve_input`:
    ``sample:<name>`` of a known sample, or the absolute path of an existing netCDF file), its
    ``cruise_id`` attribute, and the problems: the file opened in full and checked against the
    data model before any notebook starts."""
    try:
        found = resolve_input(cruise, base=base)
    except ValueError as err:  # an unknown sample
        return None, None, [f"cruise: {err}"]
    except OSError as err:  # a sample file missing from the installation
        return None, None, [f"cruise: cannot read {cruise} as a netCDF cruise file ({' '.join(str(err).split())})"]
    path = Path(os.path.normpath(found.path))
    if found.sample is None:
        if not path.exists():
            return None, None, [f"cruise: file {path} not found"]
        if path.is_dir():
            return None, None, [f"cruise: {path} is a folder, not a cruise netCDF file"]
        if not is_netcdf(path):
            return None, None, [f"cruise: {path} {not_netcdf_reason(path)} (see {DOCS})"]
    source = found.source if found.sample is not None else str(path)
    ds, problem = opened_cruise(path)
    if problem:
        return None, None, [f"cruise: {problem}"]
    return source, str(ds.attrs.get("cruise_id") or path.stem), []


def opened_cruise(path: Path):
    """(the cruise Dataset, None) or (None, the problem in words): `path` read in full (a
    truncated file fails here) and checked against the data model; the checker's warnings are
    left to notebook 01, which reports them."""
    import warnings

    from adcpkit.core.schema import check_cruise
    from adcpkit.exceptions import CruiseFormatError
    from adcpkit.io.netcdf import open_cruise

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ds = open_cruise(path, check=False)
        except (OSError, RuntimeError, ValueError) as err:
            return None, damaged_text(path, err)
        try:
            check_cruise(ds)
        except CruiseFormatError as err:
            truth = truth_file_text(ds, path)
            if truth:
                return None, truth
            return None, (f"{path} does not follow the cruise data model ({' '.join(str(err).split())}; "
                          f"see docs/data-model.md and adcpkit check {path})")
    return ds, None


def damaged_text(path: Path, err: Exception) -> str:
    """The problem of a file that starts like netCDF but cannot be read (`err`), in words."""
    text = " ".join(str(err).split()) or type(err).__name__
    return (f"cannot read {path} ({text}): the file starts like netCDF but is damaged or was not "
            "written in full (a copy cut short?); copy it again from its source")


def truth_file_text(ds, path: Path) -> str | None:
    """For the simulator's truth file (`ds`, read from `path`) given as a cruise: the problem in
    words, naming the cruise file beside it; None for any other file."""
    title = str(ds.attrs.get("title", ""))
    if not title.startswith("truth of"):
        return None
    twin = path.with_name(path.name.replace("_truth", "")) if "_truth" in path.name else None
    return (f"{path} is the simulator's truth file ({title}), not a cruise"
            + (f"; give {twin}" if twin is not None else ""))
