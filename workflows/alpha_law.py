"""Fit the shape-factor law alpha(C) to a campaign's runs (for ``workflows/calibrate.py``).

    alpha(C) = alpha_flow + (1 - alpha_flow) exp(-(1 - C/C*) / dilation_scale)

(the law the granular model uses, ``continuum.models.shape_factor``: 1 in compact material,
alpha_flow in dilute flow). Each run measures alpha_cu and C (with standard errors) in a steady
uniform flow; C* is the closure's (the concentration fit's), taken as known here.

Statistics. Weighted non-linear least squares in (alpha_flow, dilation_scale) with the runs'
alpha_cu standard errors as weights; where C carries a standard error too, the effective
variance sigma_alpha^2 + (alpha'(C) sigma_C)^2 replaces the weight (two passes). The covariance
is scaled by the reduced chi^2 and the intervals use Student t with the fit's degrees of
freedom (n - 2). Quality gate: at least ``MIN_DISTINCT_C`` distinct concentrations and
``MIN_DOF`` degrees of freedom, every C at or below C*, and each parameter determined to
better than 100 %; otherwise ``converged`` is False with the reason. The constant alpha_cu is
the law's limit dilation_scale -> 0, so the F-test of the law against the constant says whether
the campaign resolves the transition at all.

    fit = fit_alpha_law_runs(runs, c_star)      # runs: the DataFrame of calibrate.load_runs
    closure_json["alpha_law"] = fit["alpha_law"]   # when fit["converged"]
"""
from __future__ import annotations


import numpy as np
from scipy import stats
from scipy.optimize import curve_fit

from continuum.models.shape_factor import FORM, FORMULA, AlphaLaw

LEVEL = 0.95          # two-sided level of every interval
MIN_DISTINCT_C = 3    # concentrations that differ by more than DISTINCT_C (relative)
MIN_DOF = 2
DISTINCT_C = 1e-3
RESOLVE_SCALES = 3.0   # a run within this many dilation scales of C* must exist
NAMES = ("alpha_flow", "dilation_scale")


def law(c, alpha_flow, dilation_scale, c_star):
    return AlphaLaw(float(alpha_flow), float(dilation_scale)).alpha(c, c_star)


def _dlaw_dc(c, alpha_flow, dilation_scale, c_star):
    return AlphaLaw(float(alpha_flow), float(dilation_scale)).slope(c, c_star)


def _distinct(c) -> int:
    cs = np.sort(np.asarray(c, float))
    return int(1 + np.sum(np.diff(cs) > DISTINCT_C * np.maximum(np.abs(cs[1:]), 1e-300))) if cs.size else 0


def _start(c, alpha, c_star):
    """Starting values: alpha_flow from the most dilute runs, the scale from the log-linear form."""
    x = 1.0 - c / c_star
    order = np.argsort(x)
    a_f = float(np.clip(np.min(alpha[order[-max(2, len(x) // 4):]]) - 1e-3, 1e-3, 0.999))
    y = (alpha - a_f) / (1.0 - a_f)
    ok = (y > 1e-3) & (y < 0.999) & (x > 0)
    delta = float(np.median(-x[ok] / np.log(y[ok]))) if np.any(ok) else float(np.median(x[x > 0]) if np.any(x > 0)
                                                                                else 0.1)
    return a_f, float(np.clip(delta, 1e-4, 1.0))


def fit_alpha_law(alpha, c, c_star: float, alpha_stderr=None, c_stderr=None, froude=None, *,
                  level: float = LEVEL) -> dict:
    """Fit alpha_flow and dilation_scale to per-run (C, alpha_cu); a JSON-ready dict.

    Keys: ``converged`` (False with ``reason``), ``alpha_law`` (the closure.json table),
    ``parameters`` (value, stderr, interval), ``covariance`` and ``correlation`` (in NAMES
    order), ``dof``, ``t_quantile``, ``reduced_chi2``, ``residuals``, ``constant`` (the
    weighted mean and the F-test of the law against it), ``sampled`` (C and dilation ranges,
    whether the most dilute run lies beyond twice the fitted scale), ``data``.
    """
    alpha = np.asarray(alpha, float)
    c = np.asarray(c, float)
    n = int(alpha.size)
    sa = None if alpha_stderr is None else np.asarray(alpha_stderr, float)
    if sa is not None and not (np.all(np.isfinite(sa)) and np.all(sa > 0)):
        sa = None
    sc = None if c_stderr is None else np.asarray(c_stderr, float)
    if sc is not None and not (np.all(np.isfinite(sc)) and np.all(sc >= 0)):
        sc = None
    x = 1.0 - c / c_star
    out: dict = {"law": FORMULA, "form": FORM, "c_star": float(c_star), "n": n, "level": level,
                 "distinct_c": _distinct(c),
                 "data": {"C": c.tolist(), "alpha_cu": alpha.tolist(),
                          "alpha_cu_stderr": None if sa is None else sa.tolist(),
                          "C_stderr": None if sc is None else sc.tolist(),
                          "Fr": None if froude is None else np.asarray(froude, float).tolist()},
                 "sampled": {"C": [float(c.min()), float(c.max())] if n else None,
                             "dilation": [float(x.min()), float(x.max())] if n else None}}

    def refuse(reason):
        return {**out, "converged": False, "reason": reason}

    if not (np.all(np.isfinite(alpha)) and np.all(np.isfinite(c))):
        return refuse("alpha_cu and C must be finite for every run")
    if out["distinct_c"] < MIN_DISTINCT_C:
        return refuse(f"{out['distinct_c']} distinct concentrations: the law needs at least {MIN_DISTINCT_C} "
                      "(runs at different slopes or depths)")
    if n - 2 < MIN_DOF:
        return refuse(f"{n} runs for 2 parameters: needs at least {2 + MIN_DOF} (dof >= {MIN_DOF})")
    if np.any(c > c_star * (1 + 1e-9)):
        return refuse(f"C = {float(c.max()):.4g} exceeds C* = {c_star:.4g}: the law is defined for C <= C*")

    p0 = _start(c, alpha, c_star)
    sigma = sa
    try:
        for _ in range(2 if sc is not None else 1):
            f = lambda cc, a_f, delta: law(cc, a_f, delta, c_star)  # noqa: E731
            popt, pcov = curve_fit(f, c, alpha, p0=p0, sigma=sigma, absolute_sigma=False,
                                   bounds=([1e-6, 1e-6], [1.0, 1.0]), maxfev=20000,
                                   xtol=1e-14, ftol=1e-14, gtol=1e-14)
            if sc is not None:
                slope = _dlaw_dc(c, *popt, c_star)
                base = sa if sa is not None else np.full(n, float(np.std(alpha - f(c, *popt), ddof=2)) or 1e-12)
                sigma = np.sqrt(base ** 2 + (slope * sc) ** 2)
                p0 = tuple(popt)
    except (RuntimeError, ValueError) as exc:
        return refuse(f"least squares failed: {exc}")
    if not np.all(np.isfinite(pcov)):
        return refuse("parameters not determined by the data (infinite covariance)")
    resid = alpha - law(c, *popt, c_star)
    w = np.ones(n) if sigma is None else 1.0 / sigma ** 2
    dof = n - 2
    chi2 = float(np.sum(w * resid ** 2))
    t = float(stats.t.ppf(0.5 + level / 2.0, dof))
    se = np.sqrt(np.clip(np.diag(pcov), 0.0, None))
    params = {k: {"value": float(v), "stderr": float(s), "interval": [float(v - t * s), float(v + t * s)]}
              for k, v, s in zip(NAMES, popt, se)}
    scale = np.outer(se, se)
    corr = np.divide(pcov, scale, out=np.eye(2), where=scale > 0)
    mean = float(np.sum(w * alpha) / np.sum(w))
    chi2_const = float(np.sum(w * (alpha - mean) ** 2))
    f_stat = (chi2_const - chi2) / (chi2 / dof) if chi2 > 0 else None     # None: an exact fit
    out.update({"dof": int(dof), "t_quantile": t, "parameters": params, "covariance": pcov.tolist(),
                "correlation": corr.tolist(), "parameter_order": list(NAMES),
                "reduced_chi2": chi2 / dof if sa is not None else None,
                "residuals": resid.tolist(), "rms_residual": float(np.sqrt(np.mean(resid ** 2))),
                "constant": {"alpha_cu": mean, "chi2": chi2_const if sa is not None else None,
                             "f_statistic": f_stat,
                             "p_value": float(stats.f.sf(f_stat, 1, dof)) if f_stat is not None else 0.0,
                             "note": "the constant alpha_cu is the law's limit dilation_scale -> 0; a small "
                                     "p-value says the campaign resolves alpha's rise towards 1 at C*"}})
    out["sampled"]["beyond_two_scales"] = bool(x.max() >= 2.0 * popt[1])
    loose = [k for k in NAMES if params[k]["stderr"] > abs(params[k]["value"])]
    if loose:
        return {**out, "converged": False,
                "reason": ", ".join(loose) + " not determined by the data (standard error above 100 %)"}
    # A zero standard error is not precision: the least squares stopped against a bound or on a
    # flat direction (e.g. every run so dilute that the law is flat there), where the covariance
    # is degenerate. Refuse it like an undetermined parameter.
    flat = [k for k, v in zip(NAMES, popt)
            if (chi2 > 0 and not params[k]["stderr"] > 0) or v <= 1.0001e-6 or v >= 1.0]
    # The scale is seen only by runs within a few scales of C*: beyond them the law is flat, its
    # derivative in dilation_scale vanishes, and the pseudo-inverse covariance reports a tiny
    # (meaningless) error instead of an infinite one.
    if float(np.min(x)) > RESOLVE_SCALES * popt[1] and "dilation_scale" not in flat:
        flat.append("dilation_scale")
    if flat:
        return {**out, "converged": False,
                "reason": ", ".join(flat) + " not determined by the data (the runs do not resolve alpha's rise "
                                           f"towards 1 at C*: the most compact lies {float(np.min(x)):.3g} from C* "
                                           f"in 1 - C/C*, the fitted scale is {popt[1]:.3g})"}
    out["converged"] = True
    out["alpha_law"] = {"form": FORM, "alpha_flow": float(popt[0]), "dilation_scale": float(popt[1])}
    if not out["sampled"]["beyond_two_scales"]:
        out["note"] = (f"the most dilute run (1 - C/C* = {x.max():.3g}) lies within twice the fitted scale "
                       f"({popt[1]:.3g}): alpha_flow is the law's extrapolation beyond the campaign")
    return out


def fit_alpha_law_runs(runs, c_star: float, *, level: float = LEVEL) -> dict:
    """The law fitted to the DataFrame of ``workflows.calibrate.load_runs`` (columns alpha_cu, C,
    Fr and their ``_stderr`` where the results table has them)."""
    def col(name):
        return runs[name].to_numpy(dtype=float) if name in runs else None

    return fit_alpha_law(col("alpha_cu"), col("C"), c_star, alpha_stderr=col("alpha_cu_stderr"),
                         c_stderr=col("C_stderr"), froude=col("Fr"), level=level)
