"""Combination of bottom-track and water-track estimates (method notes §6.1, §6.2, §6.5).

Phases are combined by inverse-variance weighting with a systematic floor per estimate, with a
chi-square consistency test; the plain (equal-weight) mean that [P10] used is reported too.

Zero standard errors (issue 13 part 4). An estimate whose total SE is exactly zero (zero
scatter: noise-free data, or points that agree to the last bit) is a legitimate limit, not an
error: it is *exact*, so it takes all the weight. The combination is the mean of the exact
estimates with SE 0, stated as a lower limit in ``summary()`` and ``exact_labels``; the
chi-square measures the other estimates against it and is infinite (inconsistent) when exact
estimates disagree by more than 10⁻⁹ degrees. Only a negative or NaN SE is refused.
The amplitude comes from water tracking by default (bottom-track and water-track scale factors
differ by ~0.3-1 %, pitfall 14); :func:`combine_amplitudes` combines bottom-track amplitudes
the same way when it must.

Estimates without a standard error (issue 13 part 3). A stage withholds an SE it cannot give
honestly (NaN: e.g. a water-track mean of fewer than 5 points, see :mod:`adcpkit.stages.watertrack`).
Such an estimate cannot be weighted, so it is left out of the combination, and the result says
so: ``left_out`` names each estimate and why, ``summary()`` prints it, and a
:class:`~adcpkit.exceptions.CalibrationQualityWarning` is issued (``warn=False`` when the
caller reports the notes itself). When no estimate has a usable SE the combination raises
:class:`~adcpkit.exceptions.InsufficientDataError` naming them, rather than give an SE.

Entry points: :func:`combine_phases`, :func:`combine_amplitudes`, :func:`acquisition_settings`
and :func:`acquisition_with_offset` (the numbers for the acquisition system: only a significant
transducer offset enters them).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError

__all__ = ["PhaseEstimate", "PhaseCombination", "combine_phases", "AmplitudeCombination",
           "combine_amplitudes", "acquisition_settings", "acquisition_with_offset", "EXACT_TOLERANCE_DEG",
           "inconsistency_note"]

#: Largest disagreement between zero-SE (exact) estimates still called consistent, degrees
#: (float round-off of a phase, ~1e-12 deg, with margin).
EXACT_TOLERANCE_DEG = 1e-9


def _chi2_sf(x: float, dof: int) -> float:
    """The chi-square survival function (the p-value of `x` on `dof` degrees of freedom):
    ``scipy.stats.chi2.sf``, computed by the special function it calls (``scipy.special.chdtrc``,
    the same numbers) so that calibrating does not import ``scipy.stats`` (about 0.7 s)."""
    from scipy.special import chdtrc

    return float(chdtrc(dof, x))


@dataclass(frozen=True, slots=True)
class PhaseEstimate:
    """One phase estimate to combine.

    Attributes
    ----------
    label : str
        What it is, e.g. ``"WT no attitude gaps"`` or ``"BT segment 4 (attitude)"``.
    phase_deg : float
        Estimate, degrees counter-clockwise.
    se_deg : float
        Its statistical standard error, degrees.
    systematic_deg : float
        Systematic floor added in quadrature, degrees (e.g. unmodelled heading error of a BT
        segment: ~0.2-0.3 deg for model-based dh, ~0.05-0.1 deg with clean attitude,
        method notes §6.2 [ASSUMPTION]).
    """

    label: str
    phase_deg: float
    se_deg: float
    systematic_deg: float = 0.0

    @property
    def total_se_deg(self) -> float:
        """``sqrt(se² + systematic²)``, degrees."""
        return float(np.hypot(self.se_deg, self.systematic_deg))


@dataclass(frozen=True)
class PhaseCombination:
    """Inverse-variance combination of phase estimates with a consistency test.

    Attributes
    ----------
    phase_deg, phase_se_deg : float
        Weighted mean ``Σ w φ / Σ w`` with ``w = 1/(SE² + σ_sys²)`` and its SE ``(Σ w)^{-1/2}``,
        degrees.
    plain_mean_deg : float
        Unweighted mean of the inputs, degrees ([P10]'s choice).
    chi2 : float
        ``Σ w (φ − φ̂)²``.
    dof : int
        Degrees of freedom, n − 1.
    p_value : float
        Chi-square probability of a value at least as large; NaN for a single input.
    consistent : bool
        ``p_value >= alpha`` (True for a single input).
    alpha : float
        Threshold of the consistency test.
    weights : tuple of float
        Normalised weights, in input order.
    estimates : tuple of PhaseEstimate
        The inputs.
    exact_labels : tuple of str
        Labels of the inputs with a zero total SE (module docstring): when not empty they carry
        all the weight and ``phase_se_deg`` = 0 is a lower limit (zero scatter), not a
        measured uncertainty.
    left_out : tuple of str
        One line per input estimate not combined, naming it and why (no standard error, or a
        non-finite phase): module docstring.
    """

    phase_deg: float
    phase_se_deg: float
    plain_mean_deg: float
    chi2: float
    dof: int
    p_value: float
    consistent: bool
    alpha: float
    weights: tuple[float, ...]
    estimates: tuple[PhaseEstimate, ...] = field(repr=False)
    exact_labels: tuple[str, ...] = ()
    left_out: tuple[str, ...] = ()

    def summary(self) -> str:
        """Text summary: inputs, weights, combined value and the consistency test."""
        lines = ["phase combination (inverse-variance with systematic floor)"]
        for e, w in zip(self.estimates, self.weights):
            lines.append(f"  {e.label:<32s} {e.phase_deg:8.3f} +/- {e.se_deg:6.3f} (sys {e.systematic_deg:5.3f})"
                         f"  weight {w:5.3f}")
        lines.append(f"  combined {self.phase_deg:.3f} +/- {self.phase_se_deg:.3f} deg; plain mean "
                     f"{self.plain_mean_deg:.4f} deg")
        if self.exact_labels:
            lines.append(f"  zero standard error (zero scatter) in {', '.join(self.exact_labels)}: taken "
                         "as exact; the combined SE of 0 is a lower limit, not a measured uncertainty")
        if self.dof > 0:
            verdict = "consistent" if self.consistent else "INCONSISTENT"
            lines.append(f"  chi2 = {self.chi2:.3f} on {self.dof} dof, p = {self.p_value:.3f}: {verdict} "
                         f"at alpha = {self.alpha}")
        lines += [f"  left out: {n}" for n in self.left_out]
        return "\n".join(lines)

    def to_xarray(self) -> xr.Dataset:
        """Inputs on an ``estimate`` dimension, the combination in attrs."""
        ds = xr.Dataset(
            {
                "phase": ("estimate", [e.phase_deg for e in self.estimates], {"units": "degree", "long_name": "phase estimate, counter-clockwise"}),
                "phase_se": ("estimate", [e.se_deg for e in self.estimates], {"units": "degree", "long_name": "standard error"}),
                "phase_systematic": ("estimate", [e.systematic_deg for e in self.estimates], {"units": "degree", "long_name": "systematic floor"}),
                "weight": ("estimate", list(self.weights), {"units": "1", "long_name": "normalised weight"}),
            },
            coords={"estimate": [e.label for e in self.estimates]},
        )
        ds.attrs = {"phase_deg": self.phase_deg, "phase_se_deg": self.phase_se_deg,
                    "plain_mean_deg": self.plain_mean_deg, "chi2": self.chi2, "dof": self.dof,
                    "p_value": self.p_value, "consistent": int(self.consistent), "alpha": self.alpha,
                    "exact_estimates": "; ".join(self.exact_labels),
                    "left_out": "; ".join(self.left_out)}
        return ds


def _left_out_reason(value: float, se: float, what: str) -> str:
    if not np.isfinite(value):
        return f"no finite {what}"
    return ("no standard error (the stage withheld it, e.g. too few points for an honest one); "
            "an estimate without an SE cannot be weighted")


def _report_left_out(left_out: list[str], kind: str, warn: bool) -> None:
    if left_out and warn:
        warnings.warn(f"{kind} combination: left out " + "; ".join(left_out),
                      CalibrationQualityWarning, stacklevel=3)


def combine_phases(estimates, *, alpha: float = 0.01, warn: bool = True) -> PhaseCombination:
    """Combine phase estimates by inverse-variance weighting with systematic floors (6.1).

    Parameters
    ----------
    estimates : sequence of PhaseEstimate or (label, phase_deg, se_deg[, systematic_deg])
        The estimates, degrees counter-clockwise.
    alpha : float, keyword-only
        Significance of the chi-square consistency test (default 0.01).
    warn : bool, keyword-only
        Warn (:class:`~adcpkit.exceptions.CalibrationQualityWarning`) when an estimate is left
        out (default True; the result's ``left_out`` says it either way).

    Returns
    -------
    PhaseCombination

    Raises
    ------
    InsufficientDataError
        No estimate with a finite phase and SE (the message names those left out).
    ValueError
        A negative standard error or systematic floor.

    Examples
    --------
    The [P10] case: WT no-gap mean 2.504 ± 0.048°, BT segment 4 (Ashtech part) 2.463 ± 0.078°
    with a 0.1° systematic floor:

    >>> c = combine_phases([("WT", 2.504, 0.048), ("BT 4", 2.463, 0.078, 0.1)])
    >>> round(c.phase_deg, 3), round(c.phase_se_deg, 3), round(c.plain_mean_deg, 4)
    (2.499, 0.045, 2.4835)
    """
    given = tuple(e if isinstance(e, PhaseEstimate) else PhaseEstimate(*e) for e in estimates)
    good = [bool(np.isfinite(e.phase_deg) and np.isfinite(e.total_se_deg)) for e in given]
    est = tuple(e for e, g in zip(given, good) if g)
    left_out = [f"{e.label!r} ({e.phase_deg:.3f} deg): "
                + _left_out_reason(e.phase_deg, e.total_se_deg, "phase")
                for e, g in zip(given, good) if not g]
    if not est:
        raise InsufficientDataError("no phase estimate with a finite value and standard error to "
                                    "combine" + (": left out " + "; ".join(left_out) if left_out else ""))
    _report_left_out(left_out, "phase", warn)
    for e in est:
        if e.se_deg < 0 or e.systematic_deg < 0:
            raise ValueError(f"estimate {e.label!r} has a negative standard error or systematic "
                             f"floor ({e.se_deg}, {e.systematic_deg} deg); give SEs >= 0")
    phi = np.array([e.phase_deg for e in est])
    total = np.array([e.total_se_deg for e in est])
    exact = total == 0.0
    if exact.any():
        mean = float(np.mean(phi[exact]))
        se = 0.0
        w_norm = exact / exact.sum()
        spread = float(np.max(np.abs(phi[exact] - mean)))
        chi2 = float(np.sum((phi[~exact] - mean) ** 2 / total[~exact] ** 2))
        if spread > EXACT_TOLERANCE_DEG:
            chi2 = float("inf")
    else:
        w = 1.0 / total ** 2
        mean = float(np.sum(w * phi) / np.sum(w))
        se = float(np.sum(w) ** -0.5)
        chi2 = float(np.sum(w * (phi - mean) ** 2))
        w_norm = w / w.sum()
    dof = len(est) - 1
    p = _chi2_sf(chi2, dof) if dof > 0 else float("nan")
    return PhaseCombination(
        phase_deg=mean, phase_se_deg=se, plain_mean_deg=float(np.mean(phi)), chi2=chi2, dof=dof,
        p_value=p, consistent=bool(dof == 0 or p >= alpha), alpha=alpha,
        weights=tuple(float(x) for x in w_norm), estimates=est,
        exact_labels=tuple(e.label for e, x in zip(est, exact) if x), left_out=tuple(left_out))


@dataclass(frozen=True)
class AmplitudeCombination:
    """Inverse-variance combination of amplitude (scale factor) estimates.

    Attributes
    ----------
    amplitude, amplitude_se : float
        ``Σ w A / Σ w`` with ``w = 1/SE²`` and ``(Σ w)^{-1/2}`` (dimensionless); with zero-SE
        (exact) inputs their mean and SE 0, a lower limit.
    labels : tuple of str
        The estimates combined, in input order.
    weights : tuple of float
        Their normalised weights.
    exact_labels : tuple of str
        Inputs with SE 0 (they carry all the weight).
    left_out : tuple of str
        One line per input not combined, naming it and why.
    """

    amplitude: float
    amplitude_se: float
    labels: tuple[str, ...]
    weights: tuple[float, ...]
    exact_labels: tuple[str, ...] = ()
    left_out: tuple[str, ...] = ()

    def summary(self) -> str:
        """Text summary: inputs and weights, the combined value, what was left out."""
        lines = [f"amplitude combination (inverse-variance): {self.amplitude:.5f} +/- {self.amplitude_se:.5f}"]
        lines += [f"  {lab:<32s} weight {w:5.3f}" for lab, w in zip(self.labels, self.weights)]
        if self.exact_labels:
            lines.append(f"  zero standard error in {', '.join(self.exact_labels)}: taken as exact; "
                         "the SE of 0 is a lower limit")
        lines += [f"  left out: {n}" for n in self.left_out]
        return "\n".join(lines)

    def to_xarray(self) -> xr.Dataset:
        """Weights on an ``estimate`` dimension, the combination in attrs."""
        ds = xr.Dataset({"weight": ("estimate", list(self.weights),
                                    {"units": "1", "long_name": "normalised weight"})},
                        coords={"estimate": list(self.labels)})
        ds.attrs = {"amplitude": self.amplitude, "amplitude_se": self.amplitude_se,
                    "exact_estimates": "; ".join(self.exact_labels),
                    "left_out": "; ".join(self.left_out)}
        return ds


def combine_amplitudes(estimates, *, warn: bool = True) -> AmplitudeCombination:
    """Combine amplitude estimates by inverse variance, saying which were left out.

    Parameters
    ----------
    estimates : sequence of (label, amplitude, amplitude_se)
        Scale factors (dimensionless) and their standard errors.
    warn : bool, keyword-only
        Warn (:class:`~adcpkit.exceptions.CalibrationQualityWarning`) when an estimate is left
        out (default True).

    Returns
    -------
    AmplitudeCombination

    Raises
    ------
    InsufficientDataError
        No estimate with a finite amplitude and a finite SE >= 0 (the message names them).

    Examples
    --------
    >>> c = combine_amplitudes([("BT 1", 1.002, 0.001), ("BT 2", 1.004, 0.002), ("BT 3", 1.01, float("nan"))],
    ...                        warn=False)
    >>> round(c.amplitude, 4), c.left_out[0].split(":")[0]
    (1.0024, "'BT 3' (1.01000)")
    """
    rows = [(str(lab), float(a), float(se)) for lab, a, se in estimates]
    good = [bool(np.isfinite(a) and np.isfinite(se) and se >= 0) for _, a, se in rows]
    ok = [r for r, g in zip(rows, good) if g]
    left_out = [f"{lab!r} ({a:.5f}): " + (_left_out_reason(a, se, "amplitude") if not (se < 0)
                                         else "a negative standard error")
                for (lab, a, se), g in zip(rows, good) if not g]
    if not ok:
        raise InsufficientDataError("no amplitude estimate with a finite value and standard error to "
                                    "combine" + (": left out " + "; ".join(left_out) if left_out else ""))
    _report_left_out(left_out, "amplitude", warn)
    a = np.array([r[1] for r in ok])
    se = np.array([r[2] for r in ok])
    exact = se == 0
    if exact.any():
        amp, amp_se, w = float(np.mean(a[exact])), 0.0, exact / exact.sum()
    else:
        wt = 1.0 / se ** 2
        amp, amp_se, w = float(np.sum(wt * a) / np.sum(wt)), float(np.sum(wt) ** -0.5), wt / wt.sum()
    return AmplitudeCombination(amplitude=amp, amplitude_se=amp_se, labels=tuple(r[0] for r in ok),
                                weights=tuple(float(x) for x in w),
                                exact_labels=tuple(r[0] for r, x in zip(ok, exact) if x),
                                left_out=tuple(left_out))


def acquisition_settings(phase_deg: float, amplitude: float, *, transducer_angle_deg: float | None = None,
                         scale: float = 1.0) -> dict:
    """The numbers to put into the acquisition configuration after a calibration (§6.5).

    UHDAS/VmDas transducer alignment is **clockwise** from ship forward to beam 3, so the new
    angle is ``old − φ``; the velocity scale multiplies: ``new = old × A`` [INFERRED].

    Parameters
    ----------
    phase_deg : float
        Calibrated phase φ, degrees counter-clockwise.
    amplitude : float
        Calibrated scale factor A (multiplier).
    transducer_angle_deg : float, keyword-only
        Current transducer alignment (``hd_offset``/``EA``), degrees clockwise; None if unknown.
    scale : float, keyword-only
        Current velocity scale factor (default 1).

    Returns
    -------
    dict
        ``transducer_angle_deg`` (or the correction to subtract when the old angle is unknown),
        ``scale``, and a one-line ``text`` to paste.
    """
    new_scale = scale * amplitude
    if transducer_angle_deg is None:
        verb, size = ("subtract", phase_deg) if phase_deg >= 0 else ("add", -phase_deg)
        text = (f"transducer angle: {verb} {size:.2f} deg {'from' if verb == 'subtract' else 'to'} the "
                f"current alignment (clockwise convention); velocity scale: multiply by {amplitude:.4f}")
        return {"transducer_angle_change_deg": -phase_deg, "scale": new_scale, "text": text}
    new_angle = transducer_angle_deg - phase_deg
    sign = "-" if phase_deg >= 0 else "+"
    text = (f"transducer angle {transducer_angle_deg:.2f} {sign} {abs(phase_deg):.2f} = {new_angle:.2f} deg; "
            f"scale {scale:.4f} x {amplitude:.4f} = {new_scale:.4f}")
    return {"transducer_angle_deg": new_angle, "scale": new_scale, "text": text}


_OFFSET_PARTS = ("transducer offset", "residual transducer offset")


def _p_text(p) -> str:
    if not isinstance(p, (int, float)) or not np.isfinite(p):
        return "p = nan"
    return "p < 0.001" if p < 0.001 else f"p = {p:.2g}"


def _offset_numbers(o: dict, *, se: bool = True) -> str:
    def one(name, key):
        v, s = o.get(f"{key}_m"), o.get(f"{key}_se_m")
        text = f"{name} {float(v):.1f}"
        if se and isinstance(s, (int, float)) and np.isfinite(s):
            text += f" +/- {float(s):.1f}"
        return text + " m"
    return f"{one('starboard', 'starboard')}, {one('forward', 'forward')}"


def acquisition_with_offset(acquisition: dict, estimate: dict | None = None,
                            applied: dict | None = None) -> dict:
    """The acquisition numbers with the transducer offset (the ``xducer_dx``/``xducer_dy`` of
    UHDAS, m): only an offset that was applied to the fixes or is significant enters them.

    Parameters
    ----------
    acquisition : dict
        From :func:`acquisition_settings` (its ``text`` loses any earlier offset part).
    estimate : dict, optional
        :meth:`adcpkit.stages.offset.TransducerOffset.scalars` of the estimate (``strength``
        "significant", "not significant" or "weak", ``p_value``, the offsets and SEs in m);
        with `applied`, the residual offset after it.
    applied : dict, optional
        The offset applied to the fixes before the calibration (``source`` "given" or
        "estimated", ``starboard_m``, ``forward_m``, ``applied``); not applied when
        ``applied`` is False.

    Returns
    -------
    dict
        A new `acquisition`: ``xducer_dx``, ``xducer_dy`` (m) = the applied offset, else a
        significant estimate, else absent (keep the current setting); ``text`` says which,
        and why an estimate is left out (not significant, with its p-value, or too few turns).
    """
    acq = {k: v for k, v in acquisition.items() if k not in ("xducer_dx", "xducer_dy")}
    parts = [t for t in str(acquisition.get("text", "")).split("; ") if t and not t.startswith(_OFFSET_PARTS)]
    applied = applied if isinstance(applied, dict) and applied.get("applied", True) else None
    strength = estimate.get("strength") if isinstance(estimate, dict) else None
    if applied is not None:
        acq.update(xducer_dx=float(applied["starboard_m"]), xducer_dy=float(applied["forward_m"]))
        text = (f"transducer offset from the GPS antenna ({applied.get('source', 'given')}, applied): "
                f"{_offset_numbers(applied, se=False)}")
        if strength == "significant":
            text += (f"; residual transducer offset after the applied one: {_offset_numbers(estimate)} "
                     f"(significant, {_p_text(estimate.get('p_value'))}): check the applied offset")
        elif strength == "not significant":
            text += f" (the residual after it is not significant, {_p_text(estimate.get('p_value'))})"
        parts.append(text)
    elif strength == "significant":
        acq.update(xducer_dx=float(estimate["starboard_m"]), xducer_dy=float(estimate["forward_m"]))
        parts.append(f"transducer offset from the GPS antenna: {_offset_numbers(estimate)} "
                     f"(significant, {_p_text(estimate.get('p_value'))})")
    elif strength == "not significant":
        parts.append(f"transducer offset: keep the current setting (the estimate is not significant, "
                     f"{_p_text(estimate.get('p_value'))})")
    elif strength == "weak":
        parts.append(f"transducer offset: keep the current setting (too few turns to estimate it: "
                     f"{estimate.get('n_turns', 0)})")
    acq["text"] = "; ".join(parts)
    return acq


def inconsistency_note(combination: PhaseCombination) -> str:
    """What a failed consistency test compared, in words, for the calibration notes.

    Parameters
    ----------
    combination : PhaseCombination
        A combination whose ``consistent`` is False; its estimate labels start with ``"BT"``
        (bottom-track segments or fits) or ``"WT"`` (water track).

    Returns
    -------
    str
        "the bottom-track segments disagree (χ² ...)" when only bottom-track estimates were
        combined, "the water-track estimates disagree (χ² ...)" for water track alone, else
        "bottom-track and water-track phases are inconsistent (χ² ...)"; with the χ² on its
        degrees of freedom, the p-value, the labels compared and which tables to inspect.
    """
    labels = [e.label for e in combination.estimates]
    kinds = {lab.split(" ", 1)[0] for lab in labels}
    stat = (f"χ² {combination.chi2:.2f} on {combination.dof} dof, p = {combination.p_value:.3g}; "
            f"compared: {', '.join(labels)}")
    if kinds == {"BT"}:
        return f"the bottom-track segments disagree ({stat}); inspect Table 3"
    if kinds == {"WT"}:
        return f"the water-track estimates disagree ({stat}); inspect Table 4"
    return f"bottom-track and water-track phases are inconsistent ({stat}); inspect Table 3 and Table 4"
