"""One schema for run configurations and notebook parameters.

Everything a user can set for a run is declared here once:

- :data:`RUN_KEYS`, the keys of a run configuration file (``adcpkit run CONFIG.yaml``), each with
  its expected type, default and a help line (docs/configuration.md lists the same keys);
- :data:`NOTEBOOK_PARAMETERS`, the parameters of each notebook of the chain, with their defaults
  and allowed values. The notebooks' parameters cells hold these defaults (a test compares
  them), each notebook checks its values with :func:`check_notebook_parameters`, and the runner
  checks every notebook's values with the same rules before the first notebook runs.

:func:`validate_config` checks a whole configuration and reports every problem at once, each
naming the key, the type expected and the value found. This module imports only the standard
library, so that the command line answers fast.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

__all__ = ["ConfigError", "Param", "ConfigKey", "Range", "NumberList", "AnyOf", "RUN_KEYS", "NOTEBOOK_PARAMETERS", "NOTEBOOKS",
           "check_value", "check_parameters", "check_notebook_parameters", "notebook_defaults",
           "validate_config", "describe_rule", "RAW_CONFIG_KEYS", "RAW_NOTEBOOK", "HISTORY_NOTEBOOK"]


class ConfigError(ValueError):
    """A run configuration or a notebook parameter is invalid; ``str(err)`` is one line."""

    def __init__(self, problems: list[str] | str, source: str | None = None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        where = f"{source}: " if source else ""
        super().__init__(where + "; ".join(self.problems))


# ---------------------------------------------------------------------------------------------
# Rules. A rule is one of
#   a type or tuple of types            isinstance check (bool is never a number)
#   Range(type, low, high)              a finite number of that type within [low, high]
#   a frozenset of allowed values       membership
#   NumberList(n)                       a list of n finite numbers
#   AnyOf((rule, rule, ...))            any one of the rules
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Range:
    """A finite number of type `kind` (int values are accepted for float) within [low, high]."""

    kind: type
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class NumberList:
    """A list of `length` finite numbers of type `kind` (int values are accepted for float);
    `what` names them in messages."""

    length: int
    kind: type = float
    what: str = ""


@dataclass(frozen=True)
class AnyOf:
    """Any one of `rules` (each a rule of this module)."""

    rules: tuple


def _type_name(t) -> str:
    if t is type(None):
        return "null"
    return {"str": "string", "float": "number", "int": "integer", "list": "list", "dict": "mapping",
            "tuple": "list", "bool": "boolean"}.get(t.__name__, t.__name__)


def _found(v) -> str:
    kind = _type_name(type(v))
    text = repr(v)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({kind})"


def describe_rule(rule) -> str:
    """A rule in words: ``a number in [0, 1]``, ``one of 'a', 'b'``, ``a string or null``."""
    if isinstance(rule, Range):
        article = "an integer" if rule.kind is int else "a number"
        if rule.low is None and rule.high is None:
            return article
        if rule.high is None:
            return f"{article} >= {rule.low:g}"
        if rule.low is None:
            return f"{article} <= {rule.high:g}"
        return f"{article} in [{rule.low:g}, {rule.high:g}]"
    if isinstance(rule, NumberList):
        return (f"a list of {rule.length} {'integers' if rule.kind is int else 'numbers'}"
                + (f" {rule.what}" if rule.what else ""))
    if isinstance(rule, AnyOf):
        parts = [describe_rule(r) for r in rule.rules]
        return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]
    if isinstance(rule, (set, frozenset, list)):
        if len(rule) == 1:
            return repr(next(iter(rule)))
        return "one of " + ", ".join(sorted(repr(v) for v in rule))
    if rule is type(None):
        return "null"
    if isinstance(rule, tuple):
        names = list(dict.fromkeys(_type_name(t) for t in rule))
        return " or ".join(("a " if n not in ("null", "integer") else ("an " if n == "integer" else "")) + n
                           for n in names)
    n = _type_name(rule)
    if n == "boolean":
        return "true or false"
    return ("an " if n[0] in "aeiou" else "a ") + n


def _is_number(v, kind) -> bool:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return False
    if kind is int:
        return isinstance(v, numbers.Integral)
    return math.isfinite(v)


def check_value(name: str, value, rule) -> str | None:
    """Check one value against a rule; return the problem in words, or None when it is valid.

    Parameters
    ----------
    name : str
        Name shown in the message (a configuration key or ``notebook: parameter``).
    value : object
        The value found.
    rule : type, tuple of types, Range, set, NumberList or AnyOf
        What is allowed (see the module source).
    """
    if isinstance(rule, AnyOf):
        ok = any(check_value(name, value, r) is None for r in rule.rules)
    elif isinstance(rule, NumberList):
        ok = (isinstance(value, (list, tuple)) and len(value) == rule.length
              and all(_is_number(v, rule.kind) for v in value))
    elif isinstance(rule, Range):
        ok = _is_number(value, rule.kind) and not (
            (rule.low is not None and value < rule.low) or (rule.high is not None and value > rule.high))
    elif isinstance(rule, (set, frozenset, list)):
        ok = not isinstance(value, (list, dict)) and value in rule and not (
            isinstance(value, bool) and not any(isinstance(r, bool) for r in rule))
    else:
        types = rule if isinstance(rule, tuple) else (rule,)
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
    if ok:
        return None
    return f"{name}: expected {describe_rule(rule)}, found {_found(value)}"


def check_parameters(values: dict, spec: dict) -> dict:
    """Check values against rules; raise :class:`ConfigError` listing every bad or missing one.

    Parameters
    ----------
    values : dict
        Name to value.
    spec : dict
        Name to rule (see :func:`check_value`) or :class:`Param`.

    Returns
    -------
    dict
        `values`, unchanged.
    """
    problems = []
    for name, rule in spec.items():
        rule = rule.rule if isinstance(rule, Param) else rule
        if name not in values:
            problems.append(f"parameter {name!r} is missing")
            continue
        msg = check_value(f"parameter {name!r}", values[name], rule)
        if msg:
            problems.append(msg)
    if problems:
        raise ConfigError(problems)
    return values


# ---------------------------------------------------------------------------------------------
# Notebook parameters
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Param:
    """One notebook parameter: its default (the parameters cell's value), rule and help line."""

    default: Any
    rule: Any
    help: str


_NUM = (int, float)
_COMMON = {
    "cruise": Param("sample:p10", str, "cruise netCDF path or sample:<name> (set by the runner)"),
    "run_dir": Param("", str, "run folder; empty: runs/<cruise_id>/ (set by the runner)"),
}

#: The notebook in front of the chain for raw pings (a configuration with ``raw_files``).
RAW_NOTEBOOK = "00_pings_to_ensembles"
#: The notebook beside the chain: the calibration history across cruises.
HISTORY_NOTEBOOK = "06_calibration_history"

#: Parameters of each notebook (the chain 01-05, notebook 00 in front of it and 06 beside it), in
#: parameters-cell order.
NOTEBOOK_PARAMETERS: dict[str, dict[str, Param]] = {
    RAW_NOTEBOOK: {
        "raw": Param("sample:raw", (str, list), "raw single pings with their logs: a folder, a glob, a list of "
                                                "ENR/N1R/N2R paths, a UHDAS cruise directory, sample:raw or "
                                                "sample:uhdas (set by the runner from raw_files)"),
        "instrument": Param("", str, "UHDAS: the ADCP's folder under raw/ (e.g. os75); VmDas: the sonar name; "
                                     "empty: from the files"),
        "devices": Param({}, dict, "UHDAS: the device of each role, e.g. {attitude: posmv, heading: gyro}; "
                                   "empty: found from what is present"),
        "ensemble_seconds": Param(300.0, Range(float, 10.0, 7200.0), "ensemble length, s"),
        "heading": Param("attitude", frozenset({"attitude", "gyro"}),
                         "per-ping accurate heading (attitude) or gyro only (ensemble-level correction)"),
        "out": Param("", str, "the averaged cruise netCDF; empty: runs/<cruise_id>/data/cruise_pings.nc "
                              "(set by the runner)"),
        "overwrite": Param(True, bool, "replace an existing output file"),
        "progress": Param(True, bool, "show a progress bar"),
        "workers": Param(1, Range(int, 1, 64), "dask workers over the files (1: serial)"),
        "quick_calibration": Param(True, bool, "also run adcpkit.calibrate on the averaged cruise "
                                               "(the runner sets false)"),
    },
    "01_load_and_heading": {
        **_COMMON,
        "source": Param("auto", frozenset({"auto", "stream", "ensemble"}),
                        "accurate-heading source: the attitude stream, the per-ensemble value, or auto"),
        "model": Param("auto", frozenset({"auto", "none", "constant", "harmonic", "harmonic+steaming",
                                          "full", "harmonic+steaming+schuler", "full+schuler"}),
                       "gyro-error model for long gaps (auto: blocked cross-validation)"),
        "interp_max_hours": Param(1.0, Range(float, 0.0, 48.0), "longest gap interpolated in time, hours"),
        "despike_tol_deg": Param(1.0, Range(float, 0.01, 20.0), "despiking tolerance, degrees"),
        "min_valid_fraction": Param(0.5, Range(float, 0.0, 1.0),
                                    "least fraction of valid attitude samples per ensemble"),
        "transducer_offset": Param(None, AnyOf((type(None), frozenset({"estimate"}),
                                                NumberList(2, float, "[starboard_m, forward_m]"))),
                                   "transducer offset from the GPS antenna applied to the fixes before "
                                   "stages 2-4: [starboard_m, forward_m], 'estimate', or null: not applied"),
    },
    "02_bottom_track": {
        **_COMMON,
        "se": Param("model", frozenset({"model", "white", "ar1", "bootstrap"}),
                    "standard-error model of the fits (model: GPS AR(1) + the integrated-BT random walk)"),
        "clock_offset": Param("watertrack", AnyOf((frozenset({"watertrack"}), Range(float, -600.0, 600.0),
                                                   type(None))),
                              "GPS clock offset for the BT fixes, s: 'watertrack' (its median dt when "
                              "significant), a number, or null: none"),
        "min_speed": Param(2.0, Range(float, 0.0, 10.0), "least ship speed of a segment, m/s"),
        "min_ensembles": Param(10, Range(int, 2, 10000), "least ensembles per segment"),
        "subperiods": Param("attitude", frozenset({"attitude", None}),
                            "fit the attitude-only part of mixed segments too (null: no)"),
        "segments": Param(None, (list, type(None)), "[[dday0, dday1], ...] or null: automatic segments"),
    },
    "03_water_track": {
        **_COMMON,
        "n_refs": Param(9, frozenset({5, 7, 9, 11, 13}), "window length, ensembles"),
        "clip_amp": Param(0.04, Range(float, 0.0, 1.0), "edit: |A - median A| limit"),
        "clip_ph": Param(3.0, Range(float, 0.0, 90.0), "edit: |phi - median phi| limit, degrees"),
        "clip_var": Param(0.05, Range(float, 0.0, 100.0), "edit: variance limit (P10 used 0.07)"),
        "clip_dt": Param(60.0, Range(float, 0.0, 3600.0), "edit: time-shift limit, seconds"),
        "var_scale": Param("median", frozenset({"median", "none"}), "scaling of the variance edit"),
        "time_range": Param(None, (list, type(None)), "[dday0, dday1] or null: the whole cruise"),
        "source_max": Param(None, (int, type(None)), "1: only points without attitude gaps; null: all"),
        "updn": Param(None, (list, type(None)),
                      "event types to keep: 1, -1 (speed changes), 2, -2 (turns); null: all"),
    },
    "04_final_rotation": {
        **_COMMON,
        "bt_rows": Param("attitude", frozenset({"attitude", "all"}), "bottom-track fits combined"),
        "amplitude_from": Param("watertrack", frozenset({"watertrack", "bottomtrack"}),
                                "estimate the amplitude A comes from"),
        "alpha": Param(0.01, Range(float, 0.0, 0.5), "significance of the consistency test"),
        "transducer_angle_deg": Param(None, (int, float, type(None)),
                                      "current acquisition transducer angle, degrees clockwise; null: unknown"),
        "scale": Param(1.0, Range(float, 0.5, 2.0), "current acquisition velocity scale factor"),
    },
    "05_offset_and_depth": {
        **_COMMON,
        "reference_bins": Param([5, 20], NumberList(2, int, "[first_bin, last_bin]"),
                                "reference layer, 1-based inclusive bins"),
        "offset_method": Param("joint", frozenset({"joint", "codas"}),
                               "transducer-offset fit: joint A, phi and lever arm (robust), or the CODAS regression"),
        "bins_per_layer": Param(4, Range(int, 1, 20), "bins averaged per depth layer of the by-depth calibration"),
    },
    HISTORY_NOTEBOOK: {
        "folders": Param([], list, "run folders (summary.json), summary.json files or CODAS "
                                   "adcpcal.out/btcaluv.out files; empty: every run under runs/"),
        "out_dir": Param("", str, "output folder; empty: runs/history/"),
        "yearbase": Param(None, (int, type(None)), "year base of the CODAS files' decimal days; "
                                                   "null: their times are unknown"),
        "alpha": Param(0.01, Range(float, 0.0, 0.5), "false-alarm rate of the jump test, per test"),
    },
}

#: The chain, in order (the notebooks 01-05; not 00 or 06).
NOTEBOOKS = tuple(n for n in NOTEBOOK_PARAMETERS if n not in (RAW_NOTEBOOK, HISTORY_NOTEBOOK))


def notebook_defaults(notebook: str) -> dict:
    """The default parameters of a notebook (its parameters cell).

    Parameters
    ----------
    notebook : str
        Notebook name, e.g. ``"03_water_track"``.
    """
    return {k: p.default for k, p in NOTEBOOK_PARAMETERS[notebook].items()}


def check_notebook_parameters(notebook: str, namespace: dict) -> dict:
    """Check a notebook's parameters, taken from its namespace; return them as a dict.

    A notebook calls ``workbench.check_notebook_parameters("03_water_track", globals())`` after
    its parameters cell; a bad value fails there with a message naming the notebook.

    Parameters
    ----------
    notebook : str
        Notebook name (a key of :data:`NOTEBOOK_PARAMETERS`).
    namespace : dict
        Where the parameters are defined (``globals()`` in a notebook).

    Returns
    -------
    dict
        Parameter name to value, for every parameter of the notebook.
    """
    spec = NOTEBOOK_PARAMETERS[notebook]
    values = {k: namespace[k] for k in spec if k in namespace}
    try:
        return check_parameters(values, spec)
    except ConfigError as err:
        raise ConfigError(err.problems, source=f"notebook {notebook}") from None


# ---------------------------------------------------------------------------------------------
# Run configuration
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ConfigKey:
    """One key of a run configuration: its rule, default (None: no default) and help line."""

    rule: Any
    default: Any
    help: str
    required: bool = False


#: Keys of a run configuration file. To add one: an entry here, its handling in
#: :func:`adcpkit.chain.runner.load_config`, and a line in docs/configuration.md.
RUN_KEYS: dict[str, ConfigKey] = {
    "cruise": ConfigKey(str, None, "a cruise netCDF path, relative to the configuration file, or "
                                   "sample:<name>", required=True),
    "cruise_id": ConfigKey(str, None, "name of the run folder runs/<cruise_id>/; default: the "
                                      "cruise's cruise_id attribute"),
    "runs_dir": ConfigKey(str, "runs", "parent of the run folder, relative to the configuration file"),
    "cell_timeout_s": ConfigKey(Range(float, 1.0, None), 900.0, "per-cell timeout, seconds"),
    "notebooks": ConfigKey(list, list(NOTEBOOKS), "the notebooks to run, in order, as names without .ipynb"),
    "parameters": ConfigKey(dict, {}, "parameters given to every notebook that has them"),
    "notebook_parameters": ConfigKey(dict, {}, "per-notebook parameters: {notebook: {name: value}}"),
    "notebook_dir": ConfigKey(str, None, "folder of the notebooks; default: the package's"),
    "overwrite": ConfigKey(bool, False, "reuse an existing run folder, moving its outputs to "
                                        "previous/<UTC time>/; CLI: --overwrite"),
    "figure_formats": ConfigKey(list, ["png"], "figure files written: png, pdf and/or svg"),
    "engine": ConfigKey(frozenset({"kernel", "papermill"}), "kernel",
                        "kernel: the chain in one kernel (fast); papermill: one kernel per notebook"),
}

_FIGURE_FORMATS = frozenset({"png", "pdf", "svg"})

#: Keys of a raw-file configuration, given instead of ``cruise`` (handled first by
#: :func:`adcpkit.chain.runner.prepare_raw_config`, which runs notebook 00 and sets ``cruise``).
RAW_CONFIG_KEYS: dict[str, ConfigKey] = {
    "raw_files": ConfigKey((str, list), None, "raw single pings with their logs instead of cruise: a "
                                              "folder, a glob, a list of ENR/N1R/N2R paths, a UHDAS cruise "
                                              "directory, sample:raw or sample:uhdas"),
    "raw_parameters": ConfigKey(dict, {}, f"parameters of notebooks/{RAW_NOTEBOOK}"),
}


def _validate_raw_config(raw: dict, source: str | None) -> dict:
    """:func:`validate_config` for a configuration with ``raw_files`` (instead of ``cruise``)."""
    problems = []
    spec = raw.get("raw_files")
    if "raw_files" not in raw:
        problems.append("raw_parameters: given without raw_files (the raw ENR + N1R/N2R files)")
    elif not (isinstance(spec, str) and spec or isinstance(spec, list) and spec
              and all(isinstance(x, str) and x for x in spec)):
        problems.append(f"raw_files: expected a folder, a glob, sample:raw or a list of paths "
                        f"({RAW_CONFIG_KEYS['raw_files'].help}), found {_found(spec)}")
    params = raw.get("raw_parameters")
    if params is not None and not isinstance(params, dict):
        problems.append(f"raw_parameters: expected a mapping of parameter names to values, found "
                        f"{_found(params)}")
    rest = {k: v for k, v in raw.items() if k not in RAW_CONFIG_KEYS}
    if "cruise" in rest:
        problems.append("cruise: give either cruise (a cruise netCDF) or raw_files (ENR + N1R/N2R), "
                        "not both")
    rest["cruise"] = "sample:p10"  # a stand-in: the raw stage sets the real one
    try:
        out = validate_config(rest)
    except ConfigError as err:
        problems += err.problems
        out = {}
    if problems:
        raise ConfigError(problems, source=source)
    out.pop("cruise")
    out["raw_files"] = spec
    out["raw_parameters"] = dict(params or {})
    return out


def validate_config(raw, *, source: str | None = None) -> dict:
    """Check a whole run configuration against :data:`RUN_KEYS`; return it with defaults filled.

    Every problem is reported at once (one line, problems separated by ``;``): unknown keys,
    missing required keys, each value of the wrong type (naming the key, the type expected and
    the value found), notebook names and the types of parameter mappings. Parameter values
    themselves are checked by :func:`check_chain_parameters`.

    Parameters
    ----------
    raw : dict
        The configuration as read from YAML.
    source : str, optional
        File name shown in front of the message.

    Raises
    ------
    ConfigError
        Listing every problem found.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"expected a mapping of settings (key: value lines), found {_found(raw)}",
                          source=source)
    if "raw_files" in raw or "raw_parameters" in raw:
        return _validate_raw_config(raw, source)
    problems = []
    unknown = [k for k in raw if k not in RUN_KEYS]
    if unknown:
        problems.append(f"unknown configuration key(s) {', '.join(map(repr, map(str, unknown)))}; allowed: "
                        f"{', '.join(RUN_KEYS)}")
    out = {}
    for key, spec in RUN_KEYS.items():
        if key not in raw or raw[key] is None and not spec.required:
            if spec.required:
                problems.append(f"{key}: missing; the configuration needs {key!r} ({spec.help})")
            elif spec.default is not None:
                out[key] = spec.default
            continue
        msg = check_value(key, raw[key], spec.rule)
        if msg:
            expected, found = msg.split(", found ", 1)
            problems.append(f"{expected} ({spec.help}), found {found}")
            continue
        out[key] = raw[key]
    for i, nb in enumerate(out.get("notebooks", []) if isinstance(raw.get("notebooks"), list) else []):
        if not isinstance(nb, str) or not nb:
            problems.append(f"notebooks[{i}]: expected a notebook name (a string), found {_found(nb)}")
    if isinstance(raw.get("figure_formats"), list):
        for i, f in enumerate(raw["figure_formats"]):
            if f not in _FIGURE_FORMATS:
                problems.append(f"figure_formats[{i}]: expected one of 'pdf', 'png', 'svg', found {_found(f)}")
    if isinstance(raw.get("parameters"), dict):
        for k in raw["parameters"]:
            if not isinstance(k, str):
                problems.append(f"parameters: expected parameter names (strings), found {_found(k)}")
    if isinstance(raw.get("notebook_parameters"), dict):
        for nb, params in raw["notebook_parameters"].items():
            if not isinstance(params, dict):
                problems.append(f"notebook_parameters.{nb}: expected a mapping of parameter names to "
                                f"values, found {_found(params)}")
    if problems:
        raise ConfigError(problems, source=source)
    return out


def check_chain_parameters(notebooks, parameters: dict, notebook_parameters: dict,
                           declared: dict) -> dict:
    """Resolve and check the parameters of every notebook before the first one runs.

    Parameters
    ----------
    notebooks : sequence of str
        The chain.
    parameters : dict
        Parameters for every notebook that declares them.
    notebook_parameters : dict
        Notebook name to its own parameters (override `parameters`).
    declared : dict
        Notebook name to its declared parameter names and defaults (for notebooks that are not
        in :data:`NOTEBOOK_PARAMETERS`: read from the notebook).

    Returns
    -------
    dict
        Notebook name to its full resolved parameters (defaults, then `parameters`, then its
        own), without ``cruise`` and ``run_dir`` (the runner sets those).

    Raises
    ------
    ConfigError
        Listing every unknown name and every bad value, naming the notebook.
    """
    problems = []
    for nb in notebook_parameters:
        if nb not in notebooks:
            problems.append(f"notebook_parameters.{nb}: not a notebook of the chain ({', '.join(notebooks)})")
    declared_any = set()
    resolved = {}
    for nb in notebooks:
        names = declared[nb]
        declared_any |= set(names)
        own = notebook_parameters.get(nb, {})
        extra = [k for k in own if k not in names]
        if extra:
            problems.append(f"notebook_parameters.{nb}: no parameter(s) {', '.join(map(repr, extra))}; "
                            f"it has {', '.join(k for k in names if k not in ('cruise', 'run_dir'))}")
        values = dict(names)
        values.update({k: v for k, v in parameters.items() if k in names})
        values.update({k: v for k, v in own.items() if k in names})
        for k in ("cruise", "run_dir"):
            values.pop(k, None)
        spec = NOTEBOOK_PARAMETERS.get(nb)
        if spec:
            for k, v in values.items():
                where = (f"notebook_parameters.{nb}.{k}" if k in own else
                         f"parameters.{k} (for {nb})" if k in parameters else f"{nb}.{k}")
                msg = check_value(where, v, spec[k].rule)
                if msg:
                    problems.append(msg)
        resolved[nb] = values
    extra = [k for k in parameters if k not in declared_any]
    if extra:
        problems.append(f"parameters: no notebook in the chain has parameter(s) {', '.join(map(repr, extra))}")
    if problems:
        raise ConfigError(problems)
    return resolved
