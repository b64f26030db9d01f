"""Least-squares fits with honest uncertainties: the building blocks of the calibration.

Every fit returns a dict with its parameters (value, stderr and a 95 % interval from
Student's t with the fit's degrees of freedom), the full covariance of the parameters
fitted together, R^2, residuals, the residual standard deviation s = sqrt(SSR / dof)
(the prediction error uses dof, not n) and n. A fit that cannot be made says why
(``"converged": False, "reason": ...``); the quality gate (workflows.quality_gate)
decides afterwards whether a value it gave may be used.
"""
from __future__ import annotations

import math

import numpy as np

CONFIDENCE = 0.95


def t_quantile(dof: int, confidence: float = CONFIDENCE) -> float:
    """The two-sided Student-t quantile for ``dof`` degrees of freedom (inf for dof < 1)."""
    from scipy.stats import t

    return float(t.ppf(0.5 + confidence / 2.0, dof)) if dof >= 1 else math.inf


def _quality(names, coef, cov, y, resid, w, n, dof) -> dict:
    ybar = np.sum(w * y) / np.sum(w)
    ss_tot = float(np.sum(w * (y - ybar) ** 2))
    ssr = float(np.sum(w * resid ** 2))
    r2 = 1.0 - ssr / ss_tot if ss_tot > 0 else None
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    tq = t_quantile(dof)
    params = {k: {"value": float(v), "stderr": float(s), "ci95": [float(v - tq * s), float(v + tq * s)]}
              for k, v, s in zip(names, coef, se)}
    return {"converged": True, "n": int(n), "dof": int(dof), "t95": tq, "parameters": params,
            "names": list(names), "covariance": np.asarray(cov).tolist(), "r2": r2,
            "residuals": [float(r) for r in resid], "rms_residual": float(np.sqrt(np.mean(resid ** 2))),
            "residual_std": float(math.sqrt(float(np.sum(resid ** 2)) / dof)) if dof > 0 else None}


def linear_fit(X, y, sigma=None, names=None) -> dict:
    """Weighted least squares y = X b; covariance scaled by the reduced chi^2 (errors from the scatter)."""
    X, y = np.asarray(X, float), np.asarray(y, float)
    n, p = X.shape
    names = names or [f"b{i}" for i in range(p)]
    if n <= p:
        return {"converged": False, "reason": f"{n} points for {p} parameters: needs at least {p + 1}", "n": n}
    w = np.ones(n) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    sw = np.sqrt(w)
    A, b = X * sw[:, None], y * sw
    if np.linalg.matrix_rank(A) < p:
        return {"converged": False, "reason": "singular design: the regressors do not vary independently", "n": n}
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    resid = y - X @ coef
    dof = n - p
    chi2 = float(np.sum(w * resid ** 2))
    cov = np.linalg.inv(A.T @ A) * (chi2 / dof)
    return _quality(names, coef, cov, y, resid, w, n, dof)


def prediction(fit: dict, x) -> tuple[float, float, float]:
    """Value, stderr of a new observation at regressors ``x`` (parameter covariance plus s^2), and
    the stderr of the fitted mean alone."""
    x = np.asarray(x, float)
    cov = np.asarray(fit["covariance"])
    coef = np.array([fit["parameters"][k]["value"] for k in fit["names"]])
    se_par2 = max(float(x @ cov @ x), 0.0)
    return float(x @ coef), math.sqrt(se_par2 + (fit["residual_std"] or 0.0) ** 2), math.sqrt(se_par2)


def mean_spread(values) -> dict:
    """Mean, spread and the mean's stderr and t interval (dof = n - 1)."""
    v = np.asarray(values, float)
    n = int(v.size)
    sd = float(np.std(v, ddof=1)) if n > 1 else None
    se = sd / math.sqrt(n) if sd is not None else None
    out = {"mean": float(np.mean(v)), "std": sd, "stderr": se, "min": float(np.min(v)), "max": float(np.max(v)),
           "n": n, "dof": n - 1}
    if se is not None:
        tq = t_quantile(n - 1)
        out["t95"] = tq
        out["ci95"] = [out["mean"] - tq * se, out["mean"] + tq * se]
    return out


def fit_concentration(X, C, sigma=None, c_star_max: float = 2.0) -> dict:
    """C = C* E1 / (E1 + X), E1 and C* together (weighted by ``sigma`` if given).

    C* is bounded only loosely (``c_star_max``) so that data pointing at an impossible C*
    show it; the quality gate then refuses the value."""
    from scipy.optimize import curve_fit

    X, C = np.asarray(X, float), np.asarray(C, float)
    n = X.size
    if n <= 2:
        return {"converged": False, "reason": f"{n} runs for 2 parameters: needs at least 3", "n": n}
    # Start from the linear form X C = E1 (C* - C): a line in C.
    e1_0 = max(float(np.median(X * C / np.maximum(np.max(C) * 1.05 - C, 1e-6))), 1e-6)

    def model(x, e1, cs):
        return cs * e1 / (e1 + x)

    try:
        popt, _ = curve_fit(model, X, C, p0=(e1_0, min(float(np.max(C)) * 1.05, c_star_max)), sigma=sigma,
                               bounds=([1e-12, 0.0], [np.inf, c_star_max]), maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        return {"converged": False, "reason": f"least squares failed: {exc}", "n": n}
    # The covariance from the analytic Jacobian, not curve_fit's pseudo-inverse: where the data do
    # not determine a parameter (E1 far above every X, so C is flat) the pseudo-inverse drops the
    # null direction and reports a tiny error; here that shows as a singular sensitivity matrix.
    e1, cs = popt
    w = np.ones(n) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    jac = np.column_stack([cs * X / (e1 + X) ** 2, e1 / (e1 + X)]) * np.sqrt(w)[:, None]
    sv = np.linalg.svd(jac * popt[None, :], compute_uv=False)      # sensitivities to relative changes
    if not (np.all(np.isfinite(sv)) and sv[-1] > 1e-8 * sv[0]):
        return {"converged": False, "n": n, "reason": "E1 and C* not determined by the data (C barely depends "
                "on one of them over these X: singular sensitivity)"}
    resid = C - model(X, *popt)
    cov = np.linalg.inv(jac.T @ jac) * (float(np.sum(w * resid ** 2)) / (n - 2) if n > 2 else np.inf)
    if not np.all(np.isfinite(cov)):
        return {"converged": False, "reason": "E1 and C* not determined by the data (infinite covariance)", "n": n}
    out = _quality(["e1", "c_star"], popt, cov, C, resid, w, n, n - 2)
    out["correlation"] = float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])) if cov[0, 0] > 0 and cov[1, 1] > 0 \
        else None
    out["at_bound"] = [k for k, v, lo, hi in zip(["e1", "c_star"], popt, [1e-12, 0.0], [np.inf, c_star_max])
                       if np.isclose(v, lo) or np.isclose(v, hi)]
    return out
