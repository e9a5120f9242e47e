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

import difflib
import math
import numbers
from dataclasses import dataclass
from typing import Any

__all__ = ["ConfigError", "Param", "ConfigKey", "Range", "NumberList", "AnyOf", "RUN_KEYS", "NOTEBOOK_PARAMETERS", "NOTEBOOKS", "SIDE_BY_SIDE",
           "check_value", "check_parameters", "check_notebook_parameters", "notebook_defaults",
           "validate_config", "describe_rule", "RAW_CONFIG_KEYS", "RAW_NOTEBOOK", "HISTORY_NOTEBOOK",
           "config_problems", "check_chain_parameters", "chain_parameter_problems", "NOTEBOOK_NEEDS",
           "notebook_order_problems", "suggest", "RAW_RUNNER_SET", "PING_EDIT_PARAMETERS",
           "raw_parameter_problems", "join_problems", "ALL_KEYS"]


class ConfigError(ValueError):
    """A run configuration or a notebook parameter is invalid; ``str(err)`` is one line listing
    every problem (``problems``)."""

    def __init__(self, problems: list[str] | str, source: str | None = None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.source = source
        super().__init__(join_problems(self.problems, source))


def join_problems(problems: list[str], source: str | None = None) -> str:
    """Problems on one line: ``"<source>: <n> problems: a; b; c"`` (no count for one)."""
    where = f"{source}: " if source else ""
    count = f"{len(problems)} problems: " if len(problems) > 1 else ""
    return where + count + "; ".join(problems)


def suggest(name, choices) -> str:
    """``" (did you mean 'x'?)"`` for the closest of `choices` to a mistyped `name`, or ``""``."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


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
        return "one of " + ", ".join(repr(v) for v in sorted(rule, key=_value_order))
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


def _value_order(v):
    """Allowed values in order: numbers by value (5, 7, 9, 11, 13), then the others by text."""
    if isinstance(v, numbers.Real) and not isinstance(v, bool):
        return (0, float(v), "")
    return (1, 0.0, repr(v))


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

#: The ping-editing thresholds of :func:`adcpkit.stages.pings.average_pings` (its keyword names
#: and defaults, :data:`adcpkit.stages.pings.EDIT_DEFAULTS`; None: the instrument family's
#: default), parameters of notebook 00 and so ``raw_parameters`` of a run configuration.
PING_EDIT_PARAMETERS: dict[str, Param] = {
    "correlation_min": Param(None, AnyOf((type(None), Range(float, 0.0, 255.0))),
                             "lowest correlation of any beam, counts (null: 120 Ocean Surveyor, 70 "
                             "Workhorse/BroadBand, none narrowband; 0 disables)"),
    "pg_min": Param(30.0, Range(float, 0.0, 100.0), "lowest percent good of any beam, percent (0 disables)"),
    "error_velocity_max": Param(None, AnyOf((type(None), Range(float, 0.0, 20.0))),
                                "largest absolute error velocity, m/s (null: 0.8 Ocean Surveyor/BroadBand, "
                                "0.5 Workhorse/narrowband)"),
    "sidelobe": Param(True, bool, "reject the side-lobe layer above the bottom (from the BT range)"),
    "top_bins": Param(1, Range(int, 0, 100), "bins next to the transducer rejected, bins"),
    "weak_profile_percent": Param(None, AnyOf((type(None), Range(float, 0.0, 100.0))),
                                  "reject a ping with fewer good reference-layer bins than this, percent "
                                  "(null: 50 Workhorse, 30 the others)"),
    "spike_max": Param(1.0, Range(float, 0.0, 20.0),
                       "spike test: largest deviation from the ensemble median, m/s"),
    "bt_error_velocity_max": Param(0.5, Range(float, 0.0, 20.0), "largest absolute BT error velocity, m/s"),
}

#: Parameters of notebook 00 that the runner sets itself (not ``raw_parameters``).
RAW_RUNNER_SET = ("raw", "out", "overwrite", "progress")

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
        **PING_EDIT_PARAMETERS,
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
        "yearbase": Param(None, AnyOf((type(None), Range(int, 1950, 2100), list)), "year base of the CODAS files' decimal days "
                                                         "(the year of the cruise's first day; a list: one "
                                                         "per CODAS file); needed for CODAS files outside "
                                                         "run folders"),
        "alpha": Param(0.01, Range(float, 0.0, 0.5), "false-alarm rate of the jump test, per test"),
    },
}

#: The chain, in order (the notebooks 01-05; not 00 or 06).
NOTEBOOKS = tuple(n for n in NOTEBOOK_PARAMETERS if n not in (RAW_NOTEBOOK, HISTORY_NOTEBOOK))

#: What each notebook of the chain reads from the run folder: notebook name to the notebooks
#: whose outputs it needs, each with the file it reads (the runner refuses a list that leaves
#: one out or puts it later, before any notebook runs).
NOTEBOOK_NEEDS: dict[str, dict[str, str]] = {
    "01_load_and_heading": {},
    "02_bottom_track": {"01_load_and_heading": "heading.json, data/cruise_corrected.nc"},
    "03_water_track": {"01_load_and_heading": "heading.json, data/cruise_corrected.nc"},
    "04_final_rotation": {"01_load_and_heading": "heading.json", "02_bottom_track": "bottomtrack.json",
                          "03_water_track": "watertrack.json"},
    "05_offset_and_depth": {},  # runs stage 1 itself when data/cruise_corrected.nc is missing
}

#: Notebooks of the chain that may run side by side, each in a kernel of its own
#: (:func:`adcpkit.chain.engines.execute_kernel`): each reads only the outputs of the notebooks
#: before both (:data:`NOTEBOOK_NEEDS`) and writes files that the other neither reads nor writes
#: (02: bottomtrack.*, table3.*, btcal*; 03: watertrack*.*, table4.*, the CODAS .cal, adcpcal.out,
#: wtcal_edited.txt). 04 and 05 are not such a pair: 05 adds to 04's summary.json.
SIDE_BY_SIDE: tuple[tuple[str, str], ...] = (("02_bottom_track", "03_water_track"),)


def notebook_order_problems(notebooks) -> list[str]:
    """Problems of a chain's order: a notebook listed twice, or one whose inputs
    (:data:`NOTEBOOK_NEEDS`) come from a notebook left out of the list or put after it.

    Parameters
    ----------
    notebooks : sequence of str
        The chain, in order (notebooks outside :data:`NOTEBOOK_NEEDS` are not checked).

    Returns
    -------
    list of str
        One line per problem, naming the notebook, what it needs and the fix.
    """
    problems = []
    seen: list[str] = []
    for nb in notebooks:
        if nb in seen:
            problems.append(f"notebooks: {nb} is listed twice")
            continue
        for need, files in NOTEBOOK_NEEDS.get(nb, {}).items():
            if need in seen:
                continue
            where = "runs after it" if need in notebooks else "is not in the list"
            problems.append(f"notebooks: {nb} reads {files} of {need}, which {where}; put {need} "
                            f"before {nb} (the chain is {', '.join(NOTEBOOKS)})")
        seen.append(nb)
    return problems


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
    "raw_parameters": ConfigKey(dict, {}, f"parameters of notebooks/{RAW_NOTEBOOK}: ensemble_seconds, "
                                          "heading, workers, quick_calibration, instrument, devices and the "
                                          f"ping-editing thresholds {', '.join(PING_EDIT_PARAMETERS)}"),
}

#: Every key a configuration file may hold: :data:`RUN_KEYS`, then :data:`RAW_CONFIG_KEYS`.
ALL_KEYS = (*RUN_KEYS, *RAW_CONFIG_KEYS)


def raw_parameter_problems(params: dict) -> list[str]:
    """Problems of a configuration's ``raw_parameters``: names notebook 00 does not take (with
    a "did you mean"), names the runner sets itself, and bad values (the rules of
    :data:`NOTEBOOK_PARAMETERS` ``[RAW_NOTEBOOK]``)."""
    spec = NOTEBOOK_PARAMETERS[RAW_NOTEBOOK]
    allowed = [k for k in spec if k not in RAW_RUNNER_SET]
    problems = []
    for k, v in params.items():
        if k in RAW_RUNNER_SET:
            problems.append(f"raw_parameters.{k}: set by the runner (from raw_files and the run folder); "
                            "leave it out")
        elif k not in spec:
            problems.append(f"raw_parameters: no parameter {k!r}{suggest(k, allowed)}; it takes "
                            f"{', '.join(allowed)}")
        else:
            msg = check_value(f"raw_parameters.{k}", v, spec[k].rule)
            if msg:
                problems.append(msg)
    return problems


def _raw_config_problems(raw: dict) -> tuple[dict, list[str]]:
    """:func:`config_problems` for a configuration with ``raw_files`` (instead of ``cruise``)."""
    problems = []
    spec = raw.get("raw_files")
    if "raw_files" not in raw:
        problems.append("raw_parameters: given without raw_files (the raw ENR + N1R/N2R files)"
                        + ("; a cruise netCDF is averaged already: leave raw_parameters out" if "cruise" in raw
                           else ""))
    elif not (isinstance(spec, str) and spec or isinstance(spec, list) and spec
              and all(isinstance(x, str) and x for x in spec)):
        problems.append(f"raw_files: expected a folder, a glob, sample:raw or a list of paths "
                        f"({RAW_CONFIG_KEYS['raw_files'].help}), found {_found(spec)}")
    params = raw.get("raw_parameters")
    if params is not None and not isinstance(params, dict):
        problems.append(f"raw_parameters: expected a mapping of parameter names to values, found "
                        f"{_found(params)}")
    elif params:
        problems += raw_parameter_problems(params)
    rest = {k: v for k, v in raw.items() if k not in RAW_CONFIG_KEYS}
    if "cruise" in rest and "raw_files" in raw:
        problems.append("cruise: give either cruise (a cruise netCDF) or raw_files (ENR + N1R/N2R), "
                        "not both")
    rest["cruise"] = "sample:p10"  # a stand-in: the raw stage sets the real one
    out, more = config_problems(rest)
    out.pop("cruise", None)
    out["raw_files"] = spec
    out["raw_parameters"] = dict(params) if isinstance(params, dict) else {}
    return out, problems + more


def config_problems(raw) -> tuple[dict, list[str]]:
    """Check a whole run configuration against :data:`RUN_KEYS` (and :data:`RAW_CONFIG_KEYS`);
    return it with defaults filled, and every problem found (empty: valid).

    A key with a bad value is left out of the returned mapping (or takes its default), so that
    the caller can go on checking what depends on the good ones (the notebooks and their
    parameters) and report everything at once.

    Parameters
    ----------
    raw : dict
        The configuration as read from YAML.

    Returns
    -------
    conf : dict
        The valid keys, defaults filled.
    problems : list of str
        One line per problem: unknown keys (with a "did you mean" and the allowed list),
        missing required keys, each value of the wrong type (naming the key, the type
        expected and the value found), notebook names and the types of parameter mappings.
    """
    if not isinstance(raw, dict):
        return {}, [f"expected a mapping of settings (key: value lines), found {_found(raw)}"]
    if "raw_files" in raw or "raw_parameters" in raw:
        return _raw_config_problems(raw)
    problems = []
    unknown = [k for k in raw if k not in RUN_KEYS]
    if unknown:
        named = ", ".join(f"{str(k)!r}{suggest(k, ALL_KEYS)}" for k in unknown)
        problems.append(f"unknown configuration key(s) {named}; allowed: {', '.join(ALL_KEYS)}")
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
            if spec.default is not None:
                out[key] = spec.default
            continue
        out[key] = raw[key]
    if isinstance(raw.get("notebooks"), list):
        for i, nb in enumerate(raw["notebooks"]):
            if isinstance(nb, bool) or not isinstance(nb, (str, int)) or nb == "":
                problems.append(f"notebooks[{i}]: expected a notebook name (a string) or number, found "
                                f"{_found(nb)}")
                out.pop("notebooks", None)
    if isinstance(raw.get("figure_formats"), list):
        for i, f in enumerate(raw["figure_formats"]):
            if f not in _FIGURE_FORMATS:
                problems.append(f"figure_formats[{i}]: expected one of 'pdf', 'png', 'svg', found {_found(f)}"
                                f"{suggest(f, sorted(_FIGURE_FORMATS))}")
                out["figure_formats"] = RUN_KEYS["figure_formats"].default
    if isinstance(raw.get("parameters"), dict):
        for k in raw["parameters"]:
            if not isinstance(k, str):
                problems.append(f"parameters: expected parameter names (strings), found {_found(k)}")
        out["parameters"] = {k: v for k, v in raw["parameters"].items() if isinstance(k, str)}
    if isinstance(raw.get("notebook_parameters"), dict):
        good = {}
        for nb, params in raw["notebook_parameters"].items():
            if not isinstance(params, dict):
                problems.append(f"notebook_parameters.{nb}: expected a mapping of parameter names to "
                                f"values, found {_found(params)}")
            else:
                good[nb] = params
        out["notebook_parameters"] = good
    return out, problems


def validate_config(raw, *, source: str | None = None) -> dict:
    """Check a whole run configuration against :data:`RUN_KEYS`; return it with defaults filled.

    Every problem is reported at once (:func:`config_problems`; one line, problems separated
    by ``;``). Parameter values themselves are checked by :func:`check_chain_parameters`
    (:func:`adcpkit.chain.runner.load_config` checks both, and the cruise file, together).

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
    out, problems = config_problems(raw)
    if problems:
        raise ConfigError(problems, source=source)
    return out


def chain_parameter_problems(notebooks, parameters: dict, notebook_parameters: dict,
                             declared: dict) -> tuple[dict, list[str]]:
    """Resolve and check the parameters of every notebook; return them and every problem.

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
    resolved : dict
        Notebook name to its full resolved parameters (defaults, then `parameters`, then its
        own), without ``cruise`` and ``run_dir`` (the runner sets those).
    problems : list of str
        Every unknown name (with a "did you mean") and every bad value, naming the notebook.
    """
    problems = []
    for nb in notebook_parameters:
        if nb not in notebooks:
            problems.append(f"notebook_parameters.{nb}: not a notebook of the chain{suggest(nb, notebooks)} "
                            f"({', '.join(notebooks)})")
    declared_any = set()
    resolved = {}
    for nb in notebooks:
        names = declared[nb]
        declared_any |= set(names)
        own = notebook_parameters.get(nb, {})
        settable = [k for k in names if k not in ("cruise", "run_dir")]
        for k in own:
            if k not in names:
                problems.append(f"notebook_parameters.{nb}: no parameter {k!r}{suggest(k, settable)}; "
                                f"it has {', '.join(settable)}")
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
    for k in parameters:
        if k not in declared_any:
            problems.append(f"parameters: no notebook in the chain has parameter {k!r}"
                            f"{suggest(k, sorted(declared_any - {'cruise', 'run_dir'}))}")
    return resolved, problems


def check_chain_parameters(notebooks, parameters: dict, notebook_parameters: dict,
                           declared: dict) -> dict:
    """:func:`chain_parameter_problems` that raises :class:`ConfigError` listing every problem;
    returns the resolved parameters (notebook name to its full parameters)."""
    resolved, problems = chain_parameter_problems(notebooks, parameters, notebook_parameters, declared)
    if problems:
        raise ConfigError(problems)
    return resolved
