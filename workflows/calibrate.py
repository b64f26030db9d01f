"""Calibrate the closure relations from a campaign's coefficients (thesis 6.3.2, derived from data).

``calibrate(DIR, "closure.json")`` reads every finished job of a campaign folder
(``jobs/<id>/analysis/coefficients.json``, ``job.json``, ``scene.toml``) and fits

- ``c_vs_h_over_d``: C = a0 + a1 (h/d) [+ a2 (h/d)^2 with 5 runs or more] (cf. 6.3.6);
- ``flow_rate``: F1 = Q d / (B h^2 sqrt(g h)) = alpha_cu C Fr d/h against C, a line
  F1 = a + b C; the closure predicts F1 = E1 (C* - C), so E1 = -b, C* = -a/b (cf. 6.3.7);
- ``concentration``: C = C* E1 / (E1 + X), X = alpha_cu Fr d/h (6.3.12), E1 and C* by
  weighted non-linear least squares (C* from the h/d -> 0 limit of the first fit, and
  E1 alone, when the data cannot fix both);
- ``alpha_cu``, ``beta_cu``: mean, spread, standard error, and alpha_cu's trend with Fr;
- ``friction``: tan(slope) = tan(phi) + k I, I ~ Fr d/h (a linearised mu(I): steady uniform
  flows balance tan(slope) = mu; the quasi-static limit I -> 0 is the bed friction angle);
- ``parity``: the closure's discharge Q_cl = E1 (C* - C) B h sqrt(g h) h/d against the DEM's
  Q = alpha_cu C U B h (cf. figure 6.21);
- ``ratios``: r_h, r_U, r_C = b0 + b1 ln(W/d) + b2 ln(h/d) over the campaign (terms only for
  what the campaign varied), extrapolated to a target channel with a prediction stderr.

Every fit reports its parameters with standard errors (covariance scaled by the
reduced chi^2), R^2, residuals and the number of points; the closure's values are
written to ``closure.json`` in the format of docs/contracts.md, with all of this in
``fit_quality``. Area averages come straight from the DEM (the thesis had wall values
times ratios; here both are measured).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.models.closures import C_STAR_MAX, FORMAT, UNITS
from continuum.models.closures import DILATANCY_FORMULA as RELATION
from dem.simulation.scene import GRAVITY
from granflow_io import write_text
from workflows import ratio_law

MIN_RUNS = 3                   # the two-parameter fits need one more point than parameters
THESIS_CHANNEL_WIDTH = 0.10    # m, the default target channel
VARIES = 0.05                  # a regressor "varies" when its log range exceeds this (5 %)


class CalibrationError(ValueError):
    """Data that cannot give a closure; the message says which fit and why."""


# --------------------------------------------------------------------------- data

def load_runs(campaign_dir: Path, include_unsteady: bool = False):
    """The usable runs as a DataFrame, and a note of what was left out and why."""
    from workflows.campaign import results_table

    campaign_dir = Path(campaign_dir)
    if not (campaign_dir / "jobs").is_dir():
        raise CalibrationError(f"{campaign_dir}: not a campaign folder (no jobs/; run `granflow campaign run`)")
    df = results_table(campaign_dir)
    left_out = {}
    keep = []
    for _, row in df.iterrows():
        if row["status"] != "done" or "C" not in row or row.get("C") is None or not np.isfinite(row.get("C")):
            left_out[row["job"]] = row.get("reason") or f"status {row['status']}"
        elif row["verdict"] != "steady" and not include_unsteady:
            left_out[row["job"]] = f"verdict {row['verdict']} (use --include-unsteady to use it)"
        elif not (row["U"] and row["U"] > 0 and row["h_mean"] and row["h_mean"] > 0):
            left_out[row["job"]] = "no downstream flow (U <= 0)"
        else:
            keep.append(row["job"])
    runs = df[df["job"].isin(keep)].reset_index(drop=True)
    return runs, left_out, df


def _col(runs, name):
    return runs[name].to_numpy(dtype=float)


def _err(runs, name):
    col = f"{name}_stderr"
    if col not in runs:
        return None
    e = runs[col].to_numpy(dtype=float)
    return e if np.all(np.isfinite(e)) and np.all(e > 0) else None


# --------------------------------------------------------------------------- fitting helpers

def linear_fit(X, y, sigma=None, names=None) -> dict:
    """Weighted least squares y = X b; stderr from the covariance scaled by the reduced chi^2."""
    X, y = np.asarray(X, float), np.asarray(y, float)
    n, p = X.shape
    names = names or [f"b{i}" for i in range(p)]
    if n <= p:
        return {"converged": False, "reason": f"{n} points for {p} parameters: needs at least {p + 1}", "n": n}
    w = np.ones(n) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    sw = np.sqrt(w)
    A, b = X * sw[:, None], y * sw
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    resid = y - X @ coef
    dof = n - p
    chi2 = float(np.sum(w * resid ** 2))
    try:
        cov = np.linalg.inv(A.T @ A) * (chi2 / dof)
    except np.linalg.LinAlgError:
        return {"converged": False, "reason": "singular design: the regressors do not vary", "n": n}
    return _quality(names, coef, cov, y, resid, w, n, dof)


def _quality(names, coef, cov, y, resid, w, n, dof) -> dict:
    ybar = np.sum(w * y) / np.sum(w)
    ss_tot = float(np.sum(w * (y - ybar) ** 2))
    r2 = 1.0 - float(np.sum(w * resid ** 2)) / ss_tot if ss_tot > 0 else None
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    return {"converged": True, "n": int(n), "dof": int(dof),
            "parameters": {k: {"value": float(v), "stderr": float(s)} for k, v, s in zip(names, coef, se)},
            "covariance": np.asarray(cov).tolist(), "r2": r2,
            "residuals": [float(r) for r in resid], "rms_residual": float(np.sqrt(np.mean(resid ** 2)))}


def _mean_spread(values) -> dict:
    v = np.asarray(values, float)
    sd = float(np.std(v, ddof=1)) if v.size > 1 else None
    return {"mean": float(np.mean(v)), "std": sd, "stderr": sd / math.sqrt(v.size) if sd is not None else None,
            "min": float(np.min(v)), "max": float(np.max(v)), "n": int(v.size)}


def fit_concentration(X, C, sigma=None, c_star_fixed=None) -> dict:
    """C = C* E1 / (E1 + X): E1 and C* (or E1 alone with ``c_star_fixed``)."""
    from scipy.optimize import curve_fit

    X, C = np.asarray(X, float), np.asarray(C, float)
    n = X.size
    p = 1 if c_star_fixed is not None else 2
    if n <= p:
        return {"converged": False, "reason": f"{n} runs for {p} parameters: needs at least {p + 1}", "n": n}
    # Start from the linear form X C = E1 (C* - C): a line in C.
    e1_0 = max(float(np.median(X * C / np.maximum(np.max(C) * 1.05 - C, 1e-6))), 1e-6)
    try:
        if c_star_fixed is None:
            f = lambda x, e1, cs: cs * e1 / (e1 + x)  # noqa: E731
            popt, pcov = curve_fit(f, X, C, p0=(e1_0, float(np.max(C)) * 1.05), sigma=sigma,
                                   bounds=([1e-12, 0.0], [np.inf, 1.0]), maxfev=20000)
            names = ["e1", "c_star"]
        else:
            f = lambda x, e1: c_star_fixed * e1 / (e1 + x)  # noqa: E731
            popt, pcov = curve_fit(f, X, C, p0=(e1_0,), sigma=sigma, bounds=([1e-12], [np.inf]), maxfev=20000)
            names = ["e1"]
    except (RuntimeError, ValueError) as exc:
        return {"converged": False, "reason": f"least squares failed: {exc}", "n": n}
    if not np.all(np.isfinite(pcov)):
        return {"converged": False, "reason": "parameters not determined by the data (infinite covariance)", "n": n}
    pred = f(X, *popt)
    w = np.ones(n) if sigma is None else 1.0 / np.asarray(sigma, float) ** 2
    out = _quality(names, popt, pcov, C, C - pred, w, n, n - p)
    se = [out["parameters"][k]["stderr"] / max(abs(out["parameters"][k]["value"]), 1e-300) for k in names]
    if max(se) > 1.0:
        return {"converged": False, "n": n, "reason": "parameter(s) " + ", ".join(k for k, s in zip(names, se) if s > 1)
                + " not determined by the data (standard error above 100 %)", "attempt": out}
    if c_star_fixed is not None:
        out["parameters"]["c_star"] = {"value": float(c_star_fixed), "stderr": None, "fixed": True}
    return out


# --------------------------------------------------------------------------- the calibration

def calibrate(campaign_dir, output=None, *, target_width: float | None = None, target_depth: float | None = None,
              include_unsteady: bool = False) -> dict:
    """Fit the closure to the campaign in ``campaign_dir`` and write ``output`` (closure.json)."""
    campaign_dir = Path(campaign_dir)
    runs, left_out, table = load_runs(campaign_dir, include_unsteady)
    n = len(runs)
    if n < MIN_RUNS:
        why = "; ".join(f"{k}: {v}" for k, v in list(left_out.items())[:3])
        raise CalibrationError(
            f"calibration needs at least {MIN_RUNS} runs with flow coefficients (the E1, C* fit has 2 parameters "
            f"and needs one more point); {campaign_dir} has {n} of {len(table)} jobs usable" + (f" ({why})" if why else ""))
    d_values = np.unique(np.round(_col(runs, "scene.particles.diameter"), 12))
    if d_values.size != 1:
        raise CalibrationError(f"the runs have different particle diameters {d_values.tolist()} m: a closure is for "
                               "one material; calibrate each diameter's runs separately")
    rho = np.unique(_col(runs, "scene.particles.density"))
    if rho.size != 1:
        raise CalibrationError(f"the runs have different particle densities {rho.tolist()} kg/m^3: calibrate "
                               "each material separately")
    d, rho_s, g = float(d_values[0]), float(rho[0]), GRAVITY

    h, C, U, Fr = (_col(runs, k) for k in ("h_mean", "C", "U", "Fr"))
    alpha, beta = _col(runs, "alpha_cu"), _col(runs, "beta_cu")
    width = _col(runs, "scene.channel.width") * d           # m
    slope = _col(runs, "scene.channel.slope")
    h_over_d = h / d
    X = alpha * Fr * d / h
    sC = _err(runs, "C")

    fits: dict = {}
    deg = 2 if n >= 5 else 1
    design = np.column_stack([h_over_d ** k for k in range(deg + 1)])
    fits["c_vs_h_over_d"] = linear_fit(design, C, sC, names=[f"a{k}" for k in range(deg + 1)])
    fits["c_vs_h_over_d"]["model"] = "C = " + " + ".join(["a0", "a1 (h/d)", "a2 (h/d)^2"][:deg + 1])

    F1 = X * C                                                 # = Q d / (B h^2 sqrt(g h))
    flow = linear_fit(np.column_stack([np.ones(n), C]), F1, None, names=["a", "b"])
    flow["model"] = "F1 = Q d / (B h^2 sqrt(g h)) = a + b C;  closure: a = E1 C*, b = -E1"
    if flow["converged"]:
        a, b = flow["parameters"]["a"]["value"], flow["parameters"]["b"]["value"]
        cov = np.asarray(flow["covariance"])
        e1, cs = -b, (-a / b if b != 0 else float("nan"))
        ja = np.array([-1.0 / b, a / b ** 2])                   # d(C*)/d(a, b)
        flow["derived"] = {"e1": {"value": e1, "stderr": math.sqrt(cov[1, 1])},
                           "c_star": {"value": cs, "stderr": float(math.sqrt(max(ja @ cov @ ja, 0.0)))}}
    fits["flow_rate"] = flow

    conc = fit_concentration(X, C, sC)
    conc["model"] = "C = C* E1 / (E1 + X), X = alpha_cu Fr d/h; E1 and C* fitted"
    if not conc["converged"] or not (0.0 < conc["parameters"]["c_star"]["value"] <= C_STAR_MAX):
        first = fits["c_vs_h_over_d"]
        if not first["converged"]:
            raise CalibrationError("the concentration closure cannot be fitted: "
                                   + conc.get("reason", f"C* outside (0, {C_STAR_MAX}]") + "; and C(h/d) gave no C*: "
                                   + first["reason"])
        c0 = first["parameters"]["a0"]["value"]
        conc2 = fit_concentration(X, C, sC, c_star_fixed=c0)
        conc2["model"] = "C = C* E1 / (E1 + X), X = alpha_cu Fr d/h; E1 fitted, C* = a0 of C(h/d)"
        conc2["joint_fit"] = {k: v for k, v in conc.items() if k in ("reason", "parameters")}
        conc = conc2
    if not conc["converged"]:
        raise CalibrationError(f"E1 of C = C* E1 / (E1 + alpha_cu Fr d/h) cannot be fitted to {n} runs: "
                               + conc["reason"])
    fits["concentration"] = conc
    e1 = conc["parameters"]["e1"]
    c_star = conc["parameters"]["c_star"]
    if not (e1["value"] > 0):
        raise CalibrationError(f"E1 = {e1['value']:.3g} is not > 0: C does not fall with alpha_cu Fr d/h in these runs")

    fits["alpha_cu"] = _mean_spread(alpha)
    trend = linear_fit(np.column_stack([np.ones(n), Fr]), alpha, _err(runs, "alpha_cu"), names=["a0", "slope_per_Fr"])
    trend["model"] = "alpha_cu = a0 + slope_per_Fr Fr"
    fits["alpha_cu"]["trend_with_Fr"] = trend
    fits["beta_cu"] = _mean_spread(beta)

    inertial = Fr * d / h
    fric = linear_fit(np.column_stack([np.ones(n), inertial]), np.tan(np.radians(slope)), None,
                      names=["mu_s", "k"])
    fric["model"] = "tan(slope) = mu_s + k I, I = Fr d/h; phi = atan(mu_s)"
    if not fric["converged"]:
        raise CalibrationError(f"the friction angle needs runs at different slopes: {fric['reason']} "
                               f"(slopes {sorted(set(slope.tolist()))})")
    mu_s = fric["parameters"]["mu_s"]
    phi = math.degrees(math.atan(mu_s["value"]))
    phi_se = math.degrees(mu_s["stderr"] / (1.0 + mu_s["value"] ** 2))
    arrested = table[table["verdict"] == "arrested"]
    fric["phi_deg"] = {"value": phi, "stderr": phi_se}
    fric["arrested_slopes"] = sorted(arrested["scene.channel.slope"].astype(float).tolist()) \
        if "scene.channel.slope" in arrested else []
    fits["friction"] = fric

    B = width
    q_dem = alpha * C * U * B * h
    q_cl = e1["value"] * (c_star["value"] - C) * B * h * np.sqrt(g * h) * h / d
    rel = (q_cl - q_dem) / q_dem
    fits["parity"] = {"q_dem": q_dem.tolist(), "q_closure": q_cl.tolist(), "relative_error": rel.tolist(),
                      "rms_relative_error": float(np.sqrt(np.mean(rel ** 2))), "units": "m^3/s"}

    target_w_d = (target_width if target_width else THESIS_CHANNEL_WIDTH) / d
    target_h_d = float(target_depth) if target_depth else float(np.median(h_over_d))
    ratios = ratio_trends(runs, d, target_w_d, target_h_d)

    values = {"c_star": c_star["value"], "e1": e1["value"], "alpha_cu": fits["alpha_cu"]["mean"],
              "beta_cu": fits["beta_cu"]["mean"], "phi": phi, "d": d, "rho_s": rho_s, "g": g}
    stderr = {"c_star": c_star.get("stderr"), "e1": e1["stderr"], "alpha_cu": fits["alpha_cu"]["stderr"],
              "beta_cu": fits["beta_cu"]["stderr"], "phi": phi_se, "d": 0.0, "rho_s": 0.0, "g": 0.0}
    data = {"job": runs["job"].tolist(), "verdict": runs["verdict"].tolist(), "slope_deg": slope.tolist(),
            "width_over_d": (width / d).tolist(), "h_over_d": h_over_d.tolist(), "C": C.tolist(),
            "C_stderr": None if sC is None else sC.tolist(), "U": U.tolist(), "Fr": Fr.tolist(),
            "alpha_cu": alpha.tolist(), "beta_cu": beta.tolist(), "X": X.tolist(), "F1": F1.tolist(),
            "I": inertial.tolist()}
    for r in ("r_h", "r_U", "r_C"):
        data[r] = _col(runs, r).tolist()
        e = _err(runs, r)
        data[f"{r}_stderr"] = None if e is None else e.tolist()
    closure = {
        "format": FORMAT, "relation": RELATION, "values": values, "units": dict(UNITS), "stderr": stderr,
        "fit_quality": {"n_runs": n, "include_unsteady": bool(include_unsteady),
                        "unsteady_runs": [j for j, v in zip(runs["job"], runs["verdict"]) if v != "steady"],
                        "left_out": left_out, "fits": fits, "ratios": ratios, "data": data,
                        "campaign": str(campaign_dir.resolve())},
        "runs": runs["job"].tolist(),
    }
    closure = _clean(closure)
    if output is not None:
        output = Path(output)
        output.parent.mkdir(parents=True, exist_ok=True)
        write_text(output, json.dumps(closure, indent=1, allow_nan=False) + "\n")
    return closure


def ratio_trends(runs, d: float, target_w_d: float, target_h_d: float) -> dict:
    """Each wall ratio against width with the saturating law of workflows/ratio_law.py
    (r_inf + b d/W [+ c (d/W)^2], plus h/d and wall-friction terms where the campaign
    varied them): its value as W -> infinity and at the target channel, Student-t intervals."""
    w_d = _col(runs, "scene.channel.width")
    h_d = _col(runs, "h_mean") / d
    mu_w = _col(runs, "scene.walls.friction") if "scene.walls.friction" in runs else None
    out = {"target": {"width_over_d": target_w_d, "h_over_d": target_h_d, "width_m": target_w_d * d},
           "sampled": {"width_over_d": [float(w_d.min()), float(w_d.max())],
                       "h_over_d": [float(h_d.min()), float(h_d.max())]},
           "law": "r(W) = r_inf + b1 d/W + b2 (d/W)^2 (b2 with >= 5 widths) [+ b_h (h/d - target) + b_mu (mu_w - mode)]"}
    for r in ("r_h", "r_U", "r_C"):
        fit = ratio_law.fit_ratio(_col(runs, r), _err(runs, r), w_d, h_d, mu_w,
                                  target_width_over_d=target_w_d, target_h_over_d=target_h_d)
        entry = {"fit": fit, "mean": _mean_spread(_col(runs, r))}
        ext = fit["extrapolation"]
        if fit["converged"]:
            at = fit["at_target"]
            entry["r_inf"] = fit["r_inf"]
            entry["extrapolation"] = {"value": at["value"], "stderr": at["stderr"],
                                      "confidence_interval": at["confidence_interval"],
                                      "prediction_interval": at["prediction_interval"],
                                      "constrained": True, "outside": ext["outside"],
                                      "note": _ratio_note(ext)}
        else:
            entry["extrapolation"] = {"value": None, "stderr": None, "constrained": False,
                                      "outside": ext["outside"], "note": fit["reason"]}
        out[r] = entry
    out["terms"] = out["r_U"]["fit"]["terms"]
    out["extrapolation_factor"] = out["r_U"]["fit"]["extrapolation"]["factor"]
    return out


def _ratio_note(ext: dict) -> str:
    far = {k: f for k, f in ext["factor"].items() if f > 1.0}
    if far:
        return ("extrapolated " + ", ".join(f"{f:.1f}x beyond the sampled {k}" for k, f in far.items())
                + ": the interval covers the fit, not the law's form that far out")
    return "within the campaign's range"


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def summary_lines(closure: dict) -> list[str]:
    """What the CLI prints: the closure's values with stderr, fit quality, ratios and their extrapolation."""
    v, s, q = closure["values"], closure["stderr"], closure["fit_quality"]
    fits = q["fits"]

    def pm(key, fmt=".4g"):
        se = s.get(key)
        return f"{v[key]:{fmt}}" + (f" +- {se:.2g}" if se else "")

    lines = [f"closure from {q['n_runs']} runs" + (f" ({len(q['unsteady_runs'])} not steady)" if q["unsteady_runs"]
                                                    else "") + f"; {len(q['left_out'])} left out",
             f"C* = {pm('c_star')}, E1 = {pm('e1')} (R^2 {_r2(fits['concentration'])}, "
             f"rms residual {fits['concentration']['rms_residual']:.2g})",
             f"alpha_cu = {pm('alpha_cu')} (std {fits['alpha_cu']['std'] or 0:.2g}; trend with Fr: "
             + _trend(fits["alpha_cu"]["trend_with_Fr"], "slope_per_Fr") + f"), beta_cu = {pm('beta_cu')}",
             f"phi = {pm('phi', '.3g')} deg (tan(slope) vs I: R^2 {_r2(fits['friction'])})"]
    fr = fits["flow_rate"]
    if fr.get("derived"):
        lines.append(f"flow-rate line: E1 = {fr['derived']['e1']['value']:.4g} +- {fr['derived']['e1']['stderr']:.2g}, "
                     f"C* = {fr['derived']['c_star']['value']:.4g} +- {fr['derived']['c_star']['stderr']:.2g} "
                     f"(R^2 {_r2(fr)})")
    ch = fits["c_vs_h_over_d"]
    if ch["converged"]:
        lines.append("C(h/d): " + ", ".join(f"{k} = {p['value']:.4g} +- {p['stderr']:.2g}"
                                            for k, p in ch["parameters"].items()) + f" (R^2 {_r2(ch)})")
    lines.append(f"parity: closure discharge vs DEM, rms relative error {fits['parity']['rms_relative_error']:.2%}")
    rt = q["ratios"]
    tgt = rt["target"]
    parts = []
    for r in ("r_h", "r_U", "r_C"):
        ex = rt[r]["extrapolation"]
        m = rt[r]["mean"]
        txt = f"{r}: campaign {m['mean']:.3g} ({m['min']:.3g}-{m['max']:.3g})"
        if ex["value"] is not None:
            txt += f", at target {ex['value']:.3g} +- {ex['stderr']:.2g}" + ("" if ex["constrained"] else " (!)")
        parts.append(txt)
    lines.append(f"ratios, target W/d = {tgt['width_over_d']:.0f}, h/d = {tgt['h_over_d']:.3g}: " + "; ".join(parts))
    notes = {rt[r]["extrapolation"]["note"] for r in ("r_h", "r_U", "r_C")} - {"within the campaign's range"}
    lines += [f"(!) {note}" for note in sorted(notes)]
    return lines


def _r2(fit):
    return "n/a" if not fit.get("converged") or fit.get("r2") is None else f"{fit['r2']:.3f}"


def _trend(fit, key):
    if not fit.get("converged"):
        return "not fitted"
    p = fit["parameters"][key]
    return f"{p['value']:.3g} +- {p['stderr']:.2g} per unit Fr"
