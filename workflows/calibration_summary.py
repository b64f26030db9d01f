"""The calibration in words: the lines ``granflow calibrate`` prints and the report quotes."""
from __future__ import annotations

# The values the thesis reports (model-notes: its intermediate constants are inconsistent;
# these four are the ones it states as results), shown beside the calibrated ones.
THESIS_VALUES = {"e1": ("0.025", None), "c_star": ("0.61", None), "alpha_cu": ("0.663", None),
                 "phi": ("21", 5.0)}


def value_text(closure: dict, key: str, fmt: str = ".4g") -> str:
    """'0.61 +- 0.02 [0.57, 0.65]' (95 % t interval), or 'not fitted'."""
    v = closure["values"].get(key)
    if v is None:
        return "not fitted"
    se = closure["stderr"].get(key)
    ci = closure.get("interval95", {}).get(key)
    txt = f"{v:{fmt}}" + (f" +- {se:.2g}" if se else "")
    if ci:
        txt += f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]"
    return txt


def summary_lines(closure: dict) -> list[str]:
    """The closure's values with stderr and 95 % intervals, what was not fitted and why, the fits'
    quality, the consistency check, and the ratios with their extrapolation."""
    q = closure["fit_quality"]
    fits = q["fits"]
    lines = [f"closure from {q['n_runs']} runs" + (f" ({len(q['unsteady_runs'])} not steady)" if q["unsteady_runs"]
                                                    else "") + f"; {len(q['left_out'])} left out"
             + ("" if closure.get("complete", True) else "; PARTIAL: some values not fitted")]
    conc = fits["concentration"]
    corr = conc.get("correlation")
    lines.append(f"C* = {value_text(closure, 'c_star')}, E1 = {value_text(closure, 'e1')} (95 % t intervals, "
                 f"dof {conc.get('dof', 'n/a')}; R^2 {_r2(conc)}" + (f", corr(E1, C*) {corr:.2f}" if corr is not None
                                                                       else "") + ")")
    lines.append(f"alpha_cu = {value_text(closure, 'alpha_cu')} (trend with Fr: "
                 + _trend(fits["alpha_cu"]["trend_with_Fr"], "slope_per_Fr") + f"), "
                 f"beta_cu = {value_text(closure, 'beta_cu')}")
    law = fits.get("alpha_law") or {}
    if law.get("alpha_law"):
        a = law["alpha_law"]
        if law.get("fitted"):
            par = law["parameters"]
            lines.append(f"alpha(C) law: alpha_flow = {a['alpha_flow']:.4g} +- {par['alpha_flow']['stderr']:.2g}, "
                         f"dilation_scale = {a['dilation_scale']:.3g} +- {par['dilation_scale']['stderr']:.2g} "
                         f"(dof {law.get('dof')})")
        else:
            lines.append(f"alpha(C) law (!) {law['reason']}")
    fr = fits["friction"]
    wall = ""
    if fr.get("converged"):
        mw = fr["parameters"]["mu_w"]
        mb = fr["parameters"]["mu_b"]
        wall = f"; mu_b = {mb['value']:.3g} +- {mb['stderr']:.2g}, mu_w = {mw['value']:.3g} +- {mw['stderr']:.2g}"
    lines.append(f"phi = {value_text(closure, 'phi', '.3g')} deg (tan(slope) = mu_b + mu_w h/W, R^2 {_r2(fr)}{wall})")
    flow = fits["flow_rate"]
    if flow.get("derived"):
        dv = flow["derived"]
        lines.append(f"flow-rate line: E1 = {dv['e1']['value']:.4g} +- {dv['e1']['stderr']:.2g}, "
                     f"C* = {dv['c_star']['value']:.4g} +- {dv['c_star']['stderr']:.2g} (R^2 {_r2(flow)})")
    cons = fits.get("consistency", {})
    if cons.get("checked"):
        lines.append(("(!) " if not cons["consistent"] else "") + "consistency: " + cons["note"])
    ch = fits["c_vs_h_over_d"]
    if ch.get("converged"):
        lines.append("C(h/d): " + ", ".join(f"{k} = {p['value']:.4g} +- {p['stderr']:.2g}"
                                            for k, p in ch["parameters"].items()) + f" (R^2 {_r2(ch)})"
                     + (f" (!) {ch['reason']}" if ch.get("reason") else ""))
    par = fits["parity"].get("rms_relative_error")
    if par is not None:
        lines.append(f"parity: closure discharge vs DEM, rms relative error {par:.2%}")
    rt = q["ratios"]
    tgt = rt["target"]
    parts = []
    for r in ("r_h", "r_U", "r_C"):
        ex = rt[r]["extrapolation"]
        m = rt[r]["mean"]
        txt = f"{r}: campaign {m['mean']:.3g} ({m['min']:.3g}-{m['max']:.3g})"
        if ex["value"] is not None:
            txt += f", at target {ex['value']:.3g} +- {ex['stderr']:.2g}" + ("" if ex["constrained"] else " (!)")
            if not ex.get("fitted", True):
                txt += " not fitted"
        parts.append(txt)
    lines.append(f"ratios, target W/d = {tgt['width_over_d']:.0f}, h/d = {tgt['h_over_d']:.3g}: " + "; ".join(parts))
    notes = {rt[r]["extrapolation"]["note"] for r in ("r_h", "r_U", "r_C")} - {"within the campaign's range"}
    lines += [f"(!) {note}" for note in sorted(notes)]
    for key, reason in closure.get("not_fitted", {}).items():
        lines.append(f"NOT FITTED {key}: {reason}")
    return lines


def _r2(fit):
    return "n/a" if not fit.get("converged") or fit.get("r2") is None else f"{fit['r2']:.3f}"


def _trend(fit, key):
    if not fit.get("converged"):
        return "not fitted"
    p = fit["parameters"][key]
    return f"{p['value']:.3g} +- {p['stderr']:.2g} per unit Fr"
