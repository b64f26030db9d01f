"""Calibrate the closure relations from a campaign's coefficients (thesis 6.3.2, derived from data).

``calibrate(DIR, "closure.json")`` reads every finished job of a campaign folder
(``jobs/<id>/analysis/coefficients.json``, ``job.json``, ``scene.toml``) and fits

- ``c_vs_h_over_d``: C = a0 + a1 (h/d) [+ a2 (h/d)^2 with 5 runs or more] (cf. 6.3.6); its
  intercept a0 (the h/d -> 0 concentration) must not exceed C*;
- ``flow_rate``: F1 = Q d / (B h^2 sqrt(g h)) = alpha_cu C Fr d/h against C, a line
  F1 = a + b C; the closure predicts F1 = E1 (C* - C), so E1 = -b, C* = -a/b (cf. 6.3.7);
- ``concentration``: C = C* E1 / (E1 + X), X = alpha_cu Fr d/h (6.3.12), E1 and C* together
  by weighted non-linear least squares: the closure's E1 and C*, with their covariance;
- ``consistency``: the flow-rate line's E1 and C* against the concentration fit's;
- ``alpha_cu``, ``beta_cu``: mean, spread, standard error, and alpha_cu's trend with Fr;
- ``friction``: tan(slope) = mu_b + mu_w h/W (steady uniform flow balances the slope against the
  base friction plus the side walls' share, which grows with h/W: Taberlet et al. 2003, Jop et
  al. 2005); phi = atan(mu_b), mu_w reported beside it;
- ``parity``: the closure's discharge Q_cl = E1 (C* - C) B h sqrt(g h) h/d against the DEM's
  Q = alpha_cu C U B h (cf. figure 6.21);
- ``ratios``: r_h, r_U, r_C over the campaign, extrapolated to a target channel (calibrate_ratios).

Every value passes the quality gate (workflows.quality_gate) or is written as not fitted
with the reason. Intervals are Student-t with each fit's degrees of freedom; closure.json
holds the covariance of the values fitted together and the validity range of the runs.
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
from continuum.models.shape_factor import AlphaLaw
from workflows.alpha_law import fit_alpha_law_runs
from workflows.calibrate_ratios import ratio_trends
from workflows.fits import fit_concentration, linear_fit, mean_spread, t_quantile
from workflows.quality_gate import check, distinct_count

MIN_RUNS = 3                   # the two-parameter fits need one more point than parameters
THESIS_CHANNEL_WIDTH = 0.10    # m, the default target channel
MU_MAX = math.tan(math.radians(60.0))   # the Closure's phi range is (0, 60) deg
FITTED = ("c_star", "e1", "alpha_cu", "beta_cu", "phi")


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


# --------------------------------------------------------------------------- the calibration

def calibrate(campaign_dir, output=None, *, target_width: float | None = None, target_depth: float | None = None,
              include_unsteady: bool = False) -> dict:
    """Fit the closure to the campaign in ``campaign_dir`` and write ``output`` (closure.json).

    The closure is written even when some values fail the quality gate (they are null, with
    their reasons under ``not_fitted``, and ``complete`` is false): the caller decides whether
    a partial closure is acceptable (``granflow calibrate`` exits non-zero unless --allow-partial)."""
    campaign_dir = Path(campaign_dir)
    runs, left_out, table = load_runs(campaign_dir, include_unsteady)
    closure = calibrate_runs(runs, left_out=left_out, table=table, target_width=target_width,
                             target_depth=target_depth, include_unsteady=include_unsteady,
                             source=str(campaign_dir.resolve()))
    if output is not None:
        output = Path(output)
        output.parent.mkdir(parents=True, exist_ok=True)
        write_text(output, json.dumps(closure, indent=1, allow_nan=False) + "\n")
    return closure


def calibrate_runs(runs, *, left_out=None, table=None, target_width=None, target_depth=None,
                   include_unsteady=False, source="") -> dict:
    """The closure dict from a table of runs (the columns of results.csv); no files touched."""
    left_out = dict(left_out or {})
    table = runs if table is None else table
    n = len(runs)
    if n < MIN_RUNS:
        why = "; ".join(f"{k}: {v}" for k, v in list(left_out.items())[:3])
        raise CalibrationError(
            f"calibration needs at least {MIN_RUNS} runs with flow coefficients (the E1, C* fit has 2 parameters "
            f"and needs one more point); {source or 'the campaign'} has {n} of {len(table)} jobs usable"
            + (f" ({why})" if why else ""))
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
    F1 = X * C                                                 # = Q d / (B h^2 sqrt(g h))
    sC = _err(runs, "C")

    fits: dict = {}
    reasons: dict = {}
    est: dict = {}                         # value -> (value, stderr, dof, ci95)

    conc = fit_concentration(X, C, sC)
    conc["model"] = "C = C* E1 / (E1 + X), X = alpha_cu Fr d/h; E1 and C* fitted together"
    nX = distinct_count(X)
    if conc["converged"]:
        p = conc["parameters"]
        r_cs = check("c_star", p["c_star"]["value"], p["c_star"]["stderr"], conc["dof"], distinct=nX, needed=3,
                     variable="X = alpha_cu Fr d/h", allowed=lambda v: 0.0 < v <= C_STAR_MAX,
                     allowed_text=f"(0, {C_STAR_MAX}]")
        r_e1 = check("e1", p["e1"]["value"], p["e1"]["stderr"], conc["dof"], distinct=nX, needed=3,
                     variable="X = alpha_cu Fr d/h", allowed=lambda v: v > 0.0, allowed_text="> 0")
    else:
        r_cs = r_e1 = f"the concentration fit failed: {conc['reason']}"
    # E1 and C* are one joint fit: when one fails, the other is not a measurement either.
    if r_cs and not r_e1:
        r_e1 = f"e1 was fitted together with c_star, which failed ({r_cs})"
    if r_e1 and not r_cs:
        r_cs = f"c_star was fitted together with e1, which failed ({r_e1})"
    conc["fitted"], conc["reason"] = not (r_cs or r_e1), r_e1 or r_cs
    reasons["c_star"], reasons["e1"] = r_cs, r_e1
    if conc["converged"]:
        for k in ("e1", "c_star"):
            pk = conc["parameters"][k]
            est[k] = (pk["value"], pk["stderr"], conc["dof"], pk["ci95"])
    fits["concentration"] = conc
    c_star_bound = est["c_star"][0] if not reasons["c_star"] else C_STAR_MAX

    deg = 2 if n >= 5 else 1
    design = np.column_stack([h_over_d ** k for k in range(deg + 1)])
    ch = linear_fit(design, C, sC, names=[f"a{k}" for k in range(deg + 1)])
    ch["model"] = "C = " + " + ".join(["a0", "a1 (h/d)", "a2 (h/d)^2"][:deg + 1])
    if ch["converged"]:
        a0 = ch["parameters"]["a0"]
        ch["reason"] = check("a0", a0["value"], a0["stderr"], ch["dof"], distinct=distinct_count(h_over_d),
                             needed=deg + 2, variable="h/d", allowed=lambda v: v <= c_star_bound,
                             allowed_text=f"<= C* = {c_star_bound:.3g} (no mixture is denser than its bed)",
                             rel_error_max=math.inf)
        ch["fitted"] = ch["reason"] is None
    fits["c_vs_h_over_d"] = ch

    fits["flow_rate"] = _flow_rate_line(C, F1, n)
    fits["consistency"] = _consistency(fits["flow_rate"], conc)

    for key, vals, rng, text in (("alpha_cu", alpha, (0.0, 1.5), "(0, 1.5]"), ("beta_cu", beta, (0.0, 2.0), "(0, 2]")):
        m = mean_spread(vals)
        reasons[key] = check(key, m["mean"], m["stderr"], m["dof"], allowed=lambda v, r=rng: r[0] < v <= r[1],
                             allowed_text=text)
        m["fitted"], m["reason"] = reasons[key] is None, reasons[key]
        est[key] = (m["mean"], m["stderr"], m["dof"], m.get("ci95"))
        fits[key] = m
    trend = linear_fit(np.column_stack([np.ones(n), Fr]), alpha, _err(runs, "alpha_cu"), names=["a0", "slope_per_Fr"])
    trend["model"] = "alpha_cu = a0 + slope_per_Fr Fr"
    fits["alpha_cu"]["trend_with_Fr"] = trend
    fits["alpha_law"] = _alpha_law(runs, alpha, est, reasons)

    fric = _friction(slope, h / width, table)
    reasons["phi"] = fric["reason"]
    if "phi_deg" in fric:
        ph = fric["phi_deg"]
        est["phi"] = (ph["value"], ph["stderr"], fric["dof"], ph["ci95"])
    fits["friction"] = fric

    if not (reasons["e1"] or reasons["c_star"]):
        q_dem = alpha * C * U * width * h
        q_cl = est["e1"][0] * (est["c_star"][0] - C) * width * h * np.sqrt(g * h) * h / d
        rel = (q_cl - q_dem) / q_dem
        fits["parity"] = {"q_dem": q_dem.tolist(), "q_closure": q_cl.tolist(), "relative_error": rel.tolist(),
                          "rms_relative_error": float(np.sqrt(np.mean(rel ** 2))), "units": "m^3/s"}
    else:
        fits["parity"] = {"reason": "E1 and C* not fitted", "rms_relative_error": None}

    target_w_d = (target_width if target_width else THESIS_CHANNEL_WIDTH) / d
    target_h_d = float(target_depth) if target_depth else float(np.median(h_over_d))
    ratios = ratio_trends(runs, d, target_w_d, target_h_d)

    not_fitted = {k: r for k, r in reasons.items() if r}
    values = {k: (None if k in not_fitted else est[k][0]) for k in FITTED}
    stderr = {k: (None if k in not_fitted else est[k][1]) for k in FITTED}
    values.update(d=d, rho_s=rho_s, g=g)
    stderr.update(d=0.0, rho_s=0.0, g=0.0)
    data = {"job": runs["job"].tolist(), "verdict": runs["verdict"].tolist(), "slope_deg": slope.tolist(),
            "width_over_d": (width / d).tolist(), "h_over_d": h_over_d.tolist(), "C": C.tolist(),
            "C_stderr": None if sC is None else sC.tolist(), "U": U.tolist(), "Fr": Fr.tolist(),
            "alpha_cu": alpha.tolist(), "beta_cu": beta.tolist(), "X": X.tolist(), "F1": F1.tolist(),
            "h_over_W": (h / width).tolist(), "tan_slope": np.tan(np.radians(slope)).tolist()}
    for r in ("r_h", "r_U", "r_C"):
        data[r] = _col(runs, r).tolist()
        e = _err(runs, r)
        data[f"{r}_stderr"] = None if e is None else e.tolist()
    closure = {
        "format": FORMAT, "relation": RELATION, "values": values, "units": dict(UNITS), "stderr": stderr,
        "complete": not not_fitted, "not_fitted": not_fitted,
        "interval95": {k: est[k][3] for k in FITTED if k not in not_fitted},
        "dof": {k: est[k][2] for k in FITTED if k not in not_fitted},
        "covariance": _covariance(est, conc, not_fitted),
        "validity": {"h_over_d": _range(h_over_d), "Fr": _range(Fr), "width_over_d": _range(width / d),
                     "slope_deg": _range(slope)},
        "fit_quality": {"n_runs": n, "include_unsteady": bool(include_unsteady),
                        "unsteady_runs": [j for j, v in zip(runs["job"], runs["verdict"]) if v != "steady"],
                        "left_out": left_out, "fits": fits, "ratios": ratios, "data": data, "campaign": source},
        "runs": runs["job"].tolist(),
    }
    if fits["alpha_law"].get("alpha_law"):
        closure["alpha_law"] = fits["alpha_law"]["alpha_law"]
    return _clean(closure)


def _alpha_law(runs, alpha, est: dict, reasons: dict) -> dict:
    """The shape factor as a law of C (workflows/alpha_law.py), tending to 1 at C*.

    When the law's two parameters cannot be fitted (too few distinct C, or C* not fitted),
    closure.json still carries a law rather than the constant alpha_cu, which would dilate a
    compact collapse without bound (docs/granular-model.md): alpha_flow = the campaign's mean
    alpha_cu (capped at 1) and the default dilation scale, marked as not fitted."""
    if reasons.get("c_star") is None and "c_star" in est:
        fit = fit_alpha_law_runs(runs, est["c_star"][0])
        if fit.get("converged"):
            fit["fitted"], fit["reason"] = True, None
            return fit
        why = fit.get("reason")
    else:
        fit, why = {}, "C* is not fitted"
    mean = float(np.mean(alpha))
    law = AlphaLaw(alpha_flow=min(max(mean, 1e-6), 1.0))
    return {**{k: v for k, v in fit.items() if k != "alpha_law"}, "converged": False, "fitted": False,
            "reason": f"the law was not fitted ({why}); closure.json carries alpha_flow = the campaign's mean "
                      f"alpha_cu {law.alpha_flow:.4g} with the default dilation scale {law.dilation_scale:g}",
            "alpha_law": law.to_json_dict()}


def _range(x) -> list[float]:
    return [float(np.min(x)), float(np.max(x))]


def _flow_rate_line(C, F1, n) -> dict:
    """The line F1 = a + b C and the E1 = -b, C* = -a/b it implies (with their covariance)."""
    flow = linear_fit(np.column_stack([np.ones(n), C]), F1, None, names=["a", "b"])
    flow["model"] = "F1 = Q d / (B h^2 sqrt(g h)) = a + b C;  closure: a = E1 C*, b = -E1"
    if not flow["converged"]:
        return flow
    a, b = flow["parameters"]["a"]["value"], flow["parameters"]["b"]["value"]
    cov = np.asarray(flow["covariance"])
    if b == 0:
        flow["fitted"], flow["reason"] = False, "the line is flat (b = 0): no E1, C*"
        return flow
    J = np.array([[0.0, -1.0], [-1.0 / b, a / b ** 2]])        # d(E1, C*)/d(a, b)
    dcov = J @ cov @ J.T
    tq = flow["t95"]
    derived = {}
    for i, (k, v) in enumerate((("e1", -b), ("c_star", -a / b))):
        se = float(math.sqrt(max(dcov[i, i], 0.0)))
        derived[k] = {"value": v, "stderr": se, "ci95": [v - tq * se, v + tq * se]}
    flow["derived"] = derived
    flow["derived_covariance"] = dcov.tolist()
    r = check("e1 (flow-rate line)", -b, derived["e1"]["stderr"], flow["dof"], allowed=lambda v: v > 0,
              allowed_text="> 0") or \
        check("c_star (flow-rate line)", -a / b, derived["c_star"]["stderr"], flow["dof"],
              allowed=lambda v: 0.0 < v <= C_STAR_MAX, allowed_text=f"(0, {C_STAR_MAX}]")
    flow["fitted"], flow["reason"] = r is None, r
    return flow


def _consistency(flow: dict, conc: dict) -> dict:
    """Do the flow-rate line and the concentration fit tell the same E1 and C*?

    Both come from the same runs (so their errors are correlated and the test is lenient):
    the difference is compared with the Student-t bound of the two errors combined."""
    if not flow.get("derived"):
        return {"checked": False, "consistent": None, "note": "the flow-rate line gave no E1, C*"}
    bad = []
    out = {"checked": True}
    for k in ("e1", "c_star") if conc.get("converged") else ():
        tq = t_quantile(min(flow["dof"], conc["dof"]))
        out["t95"] = tq
        a, b = flow["derived"][k], conc["parameters"][k]
        comb = math.hypot(a["stderr"], b["stderr"])
        z = abs(a["value"] - b["value"]) / comb if comb > 0 else (0.0 if a["value"] == b["value"] else math.inf)
        out[k] = {"flow_rate": a["value"], "concentration": b["value"], "difference": a["value"] - b["value"],
                  "combined_stderr": comb, "z": z}
        if z > tq:
            bad.append(f"{k} {a['value']:.3g} (flow-rate line) against {b['value']:.3g} (concentration fit)")
    if flow["derived"]["e1"]["value"] <= 0:
        bad.insert(0, f"the flow-rate line gives E1 = {flow['derived']['e1']['value']:.3g} <= 0")
    if not conc.get("converged"):
        bad.append(f"the concentration fit gave no E1, C* ({conc.get('reason')})")
    out["consistent"] = not bad
    out["note"] = "the two fits agree within their intervals" if not bad else \
        "the flow-rate line and the concentration fit disagree: " + "; ".join(bad)
    return out


def _friction(slope, h_over_w, table) -> dict:
    """tan(slope) = mu_b + mu_w h/W; phi = atan(mu_b) with its t interval, and the gate's verdict."""
    n = slope.size
    fric = linear_fit(np.column_stack([np.ones(n), h_over_w]), np.tan(np.radians(slope)), None,
                      names=["mu_b", "mu_w"])
    fric["model"] = "tan(slope) = mu_b + mu_w h/W; phi = atan(mu_b) (base), mu_w the side walls' share"
    arrested = table[table["verdict"] == "arrested"] if "verdict" in table else table.iloc[:0]
    fric["arrested_slopes"] = sorted(arrested["scene.channel.slope"].astype(float).tolist()) \
        if "scene.channel.slope" in arrested else []
    ns = distinct_count(slope)
    if not fric["converged"]:
        fric["reason"] = (f"phi: the runs have {ns} distinct slope(s); the friction fit needs at least 3"
                          if ns < 3 else f"phi: the friction fit failed: {fric['reason']}")
        fric["fitted"] = False
        return fric
    mu = fric["parameters"]["mu_b"]
    reason = check("mu_b", mu["value"], mu["stderr"], fric["dof"], distinct=ns, needed=3, variable="the slope",
                   allowed=lambda v: 0.0 < v < MU_MAX, allowed_text=f"(0, {MU_MAX:.3g}) (phi in (0, 60) deg)")
    lo, hi = mu["ci95"]
    fric["phi_deg"] = {"value": math.degrees(math.atan(mu["value"])),
                       "stderr": math.degrees(mu["stderr"] / (1.0 + mu["value"] ** 2)),
                       "ci95": [math.degrees(math.atan(lo)), math.degrees(math.atan(hi))]}
    fric["fitted"], fric["reason"] = reason is None, (None if reason is None else "phi: " + reason)
    return fric


def _covariance(est, conc, not_fitted) -> dict:
    """Covariance of the fitted values: E1 and C* jointly (their fit), the others independent."""
    names = [k for k in FITTED if k not in not_fitted]
    m = np.zeros((len(names), len(names)))
    for i, k in enumerate(names):
        m[i, i] = est[k][1] ** 2
    if "e1" in names and "c_star" in names:
        i, j = names.index("e1"), names.index("c_star")
        m[i, j] = m[j, i] = np.asarray(conc["covariance"])[0, 1]
    return {"names": names, "matrix": m.tolist(),
            "note": "e1 and c_star from one joint fit; the other values from separate fits (covariance 0); "
                    "phi in deg^2"}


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
