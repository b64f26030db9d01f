"""The shipped wide-channel reference campaign (data/reference-width) beside the thesis.

The report shows the ratios the reference campaign measured at the thesis's 133 d
channel (with the saturating law of workflows/ratio_law.py and its intervals), the
thesis's values side by side, the sensitivity to depth and wall friction (the 40 d
series), the cross-width profiles normalised by their bulk value, and how far a
report's own campaign is from the target width. Everything is read from the shipped
files; nothing is tuned to the thesis.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workflows import ratio_law
from workflows.calibration_figures import pyplot, save_and_close

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "reference-width"
SOFTNESS = ROOT / "data" / "softness"   # the DEM-fidelity issue's softness series (campaigns/softness.toml)
TARGET_WIDTH_OVER_D = 133.33
# Thesis (chapter 6): ratios in its 10 cm channel and the wall-influence lengths.
THESIS = {"r_h": 1.35, "r_U": 1.45, "r_C": 1.15, "L_v": 40.0, "L_c": 10.0}
REFERENCE_WALL_FRICTION = 0.3


def load(data_dir: Path = DATA):
    """The shipped results table (done jobs with coefficients), or None when nothing is shipped."""
    import pandas as pd

    table = Path(data_dir) / "results.csv"
    if not table.exists():
        return None
    df = pd.read_csv(table)
    df = df[(df["status"] == "done") & df["r_U"].notna()].reset_index(drop=True)
    return df if len(df) else None


def width_series(df):
    """The width series: reference wall friction, the 11 d fill, 10 d periodic length."""
    keep = np.isclose(df["scene.walls.friction"], REFERENCE_WALL_FRICTION) & np.isclose(
        df["scene.channel.fill_height"], 11.0) & np.isclose(df["scene.channel.length"], 10.0)
    return df[keep].sort_values("scene.channel.width").reset_index(drop=True)


def target_froude(ws, target: float = TARGET_WIDTH_OVER_D) -> float:
    """The Froude number the law is read at: the run at the target width's, else the widest run's."""
    w = ws["scene.channel.width"].to_numpy(float)
    at = np.isclose(w, target, rtol=0.02)
    return float(ws["Fr"].to_numpy(float)[at][0] if at.any() else ws["Fr"].to_numpy(float)[np.argmax(w)])


def _run_at_target(ws, target: float = TARGET_WIDTH_OVER_D):
    """The width series' run at the target width (within 2 %), or None."""
    w = ws["scene.channel.width"].to_numpy(float)
    at = np.flatnonzero(np.isclose(w, target, rtol=0.02))
    return ws.iloc[at[0]] if at.size else None


def fits(df, target: float = TARGET_WIDTH_OVER_D, froude: bool = True) -> dict:
    """The ratio law over the width series; with ``froude`` (and Fr varying along the series) a
    term linear in Fr too, read at ``target_froude``: each width runs at its own steady slope."""
    ws = width_series(df)
    fr = ws["Fr"].to_numpy(float) if froude and "Fr" in ws else None
    out = {}
    for r in ("r_h", "r_U", "r_C"):
        se = ws[f"{r}_stderr"].to_numpy(float) if f"{r}_stderr" in ws else None
        args = (ws[r].to_numpy(float), se, ws["scene.channel.width"].to_numpy(float))
        fit = ratio_law.fit_ratio(*args, target_width_over_d=target, froude=fr,
                                  target_froude=target_froude(ws, target) if fr is not None else None)
        if fr is not None and not fit["converged"]:
            # too few widths for the Fr term as well (it needs one run more): the law in d/W
            fit = ratio_law.fit_ratio(*args, target_width_over_d=target)
        out[r] = fit
    return out


def section(fig_dir: Path, out: Path, *, data_dir: Path = DATA, campaign_widths=None,
            softness_dir: Path = SOFTNESS) -> list[str]:
    """Markdown (and figures) of the reference comparison; a short note when nothing is shipped."""
    md = ["## Wall ratios at the thesis's channel: the shipped reference campaign", ""]
    df = load(data_dir)
    if df is None:
        return md + ["No job of the reference campaign (`campaigns/reference-width.toml`) is shipped yet in "
                     f"`{_rel(Path(data_dir), ROOT)}`; its state is in the issue notes.", ""]
    prov = Path(data_dir) / "PROVENANCE.md"
    md += [f"Shipped data, not recomputed here: {len(df)} finished jobs in `{_rel(Path(data_dir), ROOT)}` "
           f"(provenance: `{_rel(prov, ROOT)}`).", ""]
    f = fits(df)
    ws = width_series(df)
    run = _run_at_target(ws)
    md += ["| quantity | thesis (10 cm, 133 d) | measured at 133 d (the run) | law at 133 d | 95 % interval (law) | "
           "W -> infinity | difference |", "|---|---|---|---|---|---|---|"]
    for r in ("r_h", "r_U", "r_C"):
        fit = f[r]
        # the run at the target is the measurement; the law (fitted to every width) is its check
        measured = ("no run at 133 d" if run is None else f"{run[r]:.3g} +- {run[f'{r}_stderr']:.2g}")
        if not fit["converged"]:
            md.append(f"| {r} | {THESIS[r]} | {measured} | not fitted: {fit['reason']} | | | |")
            continue
        at, ri = fit["at_target"], fit["r_inf"]
        diff = (at["value"] if run is None else run[r]) - THESIS[r]
        ext = fit.get("extrapolation") or {}
        far = (ext.get("factor") or {}).get("width_over_d", 1.0)
        # until the campaign reaches 133 d the value there is the law's extrapolation: say how far
        where = f" (extrapolated {far:.1f} x beyond the widest run)" if ext.get("outside") else ""
        if fit.get("rejected"):
            # a form the runs do not follow: its value at the target is not a measurement, say so
            # (beside the widest run's own value when no run is at the target)
            widest = ws.iloc[-1]
            where += (f"; **law rejected by the runs** (reduced chi^2 {fit['reduced_chi2']:.3g}, "
                      f"p = {fit['p_value']:.1g})")
            if run is None:
                where += (f"; widest run {widest['scene.channel.width']:.0f} d: "
                          f"{widest[r]:.3g} +- {widest[f'{r}_stderr']:.2g}")
        md.append(f"| {r} | {THESIS[r]} | {measured} | {at['value']:.3g} +- {at['stderr']:.2g}{where} | "
                  f"[{at['confidence_interval'][0]:.3g}, {at['confidence_interval'][1]:.3g}] | "
                  f"{ri['value']:.3g} | {diff:+.2g} ({diff / THESIS[r]:+.0%}) |")
    wide = ws.iloc[-1]
    for key, label in (("L_v", "velocity"), ("L_c", "concentration")):
        if key in df:
            val = wide.get(key)
            d = wide["scene.particles.diameter"]
            shown = "no plateau" if val is None or not np.isfinite(val) else f"{val / d:.3g} d"
            md.append(f"| wall influence ({label}) | about {THESIS[key]:.0f} d | {shown} at "
                      f"{wide['scene.channel.width']:.0f} d | | | | |")
    md.append("")
    md += ["Measured: the run at 133 d, its block standard error. Law: the fit over every width of the series "
           "read at 133 d, its standard error and 95 % confidence interval (Student t, the fit's degrees of "
           "freedom). Difference: the measurement (or, without a run at 133 d, the law) minus the thesis.", ""]
    md += _law_note(ws, f, fits(df, froude=False))
    md += _width_table(ws)
    md += _slope_note(ws)
    md += _sensitivity(df)
    md += _depth_law(df)
    md += _length_check(df)
    md += softness_section(softness_dir)
    if campaign_widths is not None and len(campaign_widths):
        widest = float(np.max(campaign_widths))
        md += [f"This report's own campaign reaches {widest:.0f} d: {TARGET_WIDTH_OVER_D / widest:.1f} times narrower "
               "than the target channel; its ratios at 133 d are extrapolations, the reference campaign's are "
               "measurements.", ""]
    fig_dir.mkdir(parents=True, exist_ok=True)
    png = _plot(df, f, fig_dir / "reference_ratios.png")
    md += [f"![reference ratios]({_rel(png, out)})", ""]
    prof = _plot_profiles(Path(data_dir), ws, fig_dir / "reference_profiles.png")
    if prof is not None:
        md += ["Cross-width profiles of the depth-averaged velocity and concentration at each width, divided "
               "by the fitted bulk value, with the fitted wall layer (dashed):", "",
               f"![reference profiles]({_rel(prof, out)})", ""]
    return md


def _law_note(ws, f: dict, in_width: dict) -> list[str]:
    """Which law the table used, and how well the runs follow it and the law in d/W alone."""
    def quality(fit):
        if not fit.get("converged"):
            return f"not fitted ({fit['reason']})"
        p = fit.get("p_value")
        verdict = "rejected" if fit.get("rejected") else "not rejected"
        return (f"{verdict} (reduced chi^2 {fit['reduced_chi2']:.3g}, p = {p:.2g}, dof {fit['dof']}; largest "
                f"residual {max(abs(v) for v in fit['residuals']):.2g})" if p is not None else "no errors to test")
    any_fit = next(iter(f.values()))
    md = []
    if "b_Fr" in any_fit.get("terms", []):
        fr = ws["Fr"].to_numpy(float)
        whose = "the 133 d run's" if _run_at_target(ws) is not None else "the widest run's: no run at 133 d yet"
        md += [f"Law: {any_fit['law']}, read at Fr = {target_froude(ws):.2f} ({whose}): the series changes the Froude number with the width (Fr {fr.min():.2f} to "
               f"{fr.max():.2f}; each width runs at the slope where it is steady), so the fit takes both, as the "
               "issue asks. Against the runs' block standard errors (chi^2; rejected below p = 1e-3): "
               + "; ".join(f"{r} {quality(f[r])}" for r in f) + ". The law in d/W alone: "
               + "; ".join(f"{r} {quality(in_width[r])}" for r in in_width) + ".", ""]
    else:
        md += ["Against the runs' block standard errors (chi^2; rejected below p = 1e-3): "
               + "; ".join(f"{r} {quality(f[r])}" for r in f) + ".", ""]
    return md


def _width_table(ws) -> list[str]:
    """The measured ratios of each shipped width (what the law above is fitted to)."""
    if not len(ws):
        return []
    md = ["The shipped width series (block standard errors):", "",
          "| W/d | slope (deg) | verdict | Fr | r_h | r_U | r_C |", "|---|---|---|---|---|---|---|"]
    for _, row in ws.iterrows():
        slope = row.get("scene.channel.slope", float("nan"))
        md.append(f"| {row['scene.channel.width']:.4g} | {slope:.3g} | {row.get('verdict', '')} | {row['Fr']:.3g} | "
                  + " | ".join(f"{row[r]:.4g} +- {row[f'{r}_stderr']:.2g}" for r in ("r_h", "r_U", "r_C")) + " |")
    return md + [""]


def _slope_note(ws) -> list[str]:
    """The width series runs each width at its own slope (a steady flow needs a steeper slope in a
    narrower channel), so its Froude number changes with the width: say by how much."""
    if len(ws) < 2 or "Fr" not in ws or "scene.channel.slope" not in ws:
        return []
    slope, fr = ws["scene.channel.slope"].to_numpy(float), ws["Fr"].to_numpy(float)
    if np.ptp(slope) == 0:
        return []
    return [f"The width series runs each width at its own slope ({slope.min():.1f} to {slope.max():.1f} deg), "
            f"so that every width is steady; its Froude number goes from {fr[0]:.2f} at "
            f"{ws['scene.channel.width'].iloc[0]:.0f} d to {fr[-1]:.2f} at {ws['scene.channel.width'].iloc[-1]:.0f} d. "
            "The law in d/W is fitted along this path: its b terms carry the change of Fr with the width as well, "
            "and the value at 133 d is that of the 133 d run's Froude number. The depth series at 40 d "
            "measures the ratios against Fr at a fixed width.", ""]


def _sensitivity(df) -> list[str]:
    """The 40 d series: ratios against settled depth and against wall friction."""
    at40 = df[np.isclose(df["scene.channel.width"], 40.0) & np.isclose(df["scene.channel.length"], 10.0)]
    if len(at40) < 2:
        return []
    md = ["Sensitivity at W = 40 d (the depth and wall-friction series):", "",
          "| settled depth (d) | wall friction | h/d | Fr | r_h | r_U | r_C |", "|---|---|---|---|---|---|---|"]
    for _, row in at40.sort_values(["scene.walls.friction", "scene.channel.fill_height"]).iterrows():
        d = row["scene.particles.diameter"]
        md.append(f"| {row['scene.channel.fill_height']:.0f} | {row['scene.walls.friction']:.2f} | "
                  f"{row['h_mean'] / d:.3g} | {row['Fr']:.3g} | " + " | ".join(
                      f"{row[r]:.3g} +- {row[f'{r}_stderr']:.2g}" for r in ("r_h", "r_U", "r_C")) + " |")
    return md + [""]


def _depth_law(df) -> list[str]:
    """The ratios against h/d over the 40 d depth series (reference wall friction, 10 d long):
    r = r_t + b_h (h/d - h_t/d), read at the 11 d fill's depth h_t (the width series' depth), with
    Student-t intervals on the fit's degrees of freedom and its chi^2 test. Fr changes with the
    depth along the series, so b_h carries the change of Fr as well."""
    at40 = df[np.isclose(df["scene.channel.width"], 40.0) & np.isclose(df["scene.channel.length"], 10.0)
              & np.isclose(df["scene.walls.friction"], REFERENCE_WALL_FRICTION)]
    if at40["scene.channel.fill_height"].nunique() < 3:
        return []
    at40 = at40.sort_values("scene.channel.fill_height")
    h = (at40["h_mean"] / at40["scene.particles.diameter"]).to_numpy(float)
    ref = at40[np.isclose(at40["scene.channel.fill_height"], 11.0)]
    if ref.empty:
        return []
    h_t = float(ref["h_mean"].iloc[0] / ref["scene.particles.diameter"].iloc[0])
    fr = at40["Fr"].to_numpy(float)
    slope = at40["scene.channel.slope"].to_numpy(float)
    md = [f"The ratios against the flow depth at W = 40 d ({len(h)} depths, h/d {h.min():.3g} to {h.max():.3g}; "
          f"slopes {slope.min():.3g} to {slope.max():.3g} deg, Fr {fr.min():.3g} to {fr.max():.3g}: the depth "
          "term carries the change of Fr too), "
          f"r = r_t + b_h (h/d - h_t/d) at h_t/d = {h_t:.3g} (the width series' depth):", "",
          "| ratio | r_t (95 % interval) | b_h per grain of depth (95 % interval) | dof | chi^2 p | "
          "change from h_t to 2 h_t |", "|---|---|---|---|---|---|"]
    for r in ("r_h", "r_U", "r_C"):
        fit = ratio_law.fit_ratio(at40[r].to_numpy(float), at40[f"{r}_stderr"].to_numpy(float),
                                  np.full(h.size, 40.0), h_over_d=h, target_width_over_d=40.0, target_h_over_d=h_t)
        if not fit["converged"]:
            md.append(f"| {r} | {fit['reason']} | | | | |")
            continue
        t, b = fit["at_target"], fit["parameters"]["b_h_over_d"]
        p = fit["p_value"]
        md.append(f"| {r} | {t['value']:.3g} ({t['confidence_interval'][0]:.3g} to {t['confidence_interval'][1]:.3g}) | "
                  f"{b['value']:+.3g} ({b['interval'][0]:+.3g} to {b['interval'][1]:+.3g}) | {fit['dof']} | "
                  + (f"{p:.2g}{' (rejected: not linear in h/d)' if fit['rejected'] else ''}" if p is not None else "")
                  + f" | {b['value'] * h_t:+.3g} |")
    return md + [""]


def _length_check(df) -> list[str]:
    """The periodic length: each run longer than 10 d against the 10 d run of the same width,
    fill and wall friction, ratio by ratio, with the difference in units of the combined block
    standard errors (the flow is uniform along the channel, so the length should not matter)."""
    base = df[np.isclose(df["scene.channel.length"], 10.0)]
    longer = df[df["scene.channel.length"] > 10.0 + 1e-9]
    md = []
    for _, row in longer.iterrows():
        same = base[np.isclose(base["scene.channel.width"], row["scene.channel.width"])
                    & np.isclose(base["scene.channel.fill_height"], row["scene.channel.fill_height"])
                    & np.isclose(base["scene.walls.friction"], row["scene.walls.friction"])]
        if same.empty:
            continue
        ref = same.iloc[0]
        if not md:
            md = ["The periodic length (the flow is uniform along it, so the ratios should not move):", "",
                  "| W (d) | length (d) | slope (deg) | Fr | r_h | r_U | r_C |", "|---|---|---|---|---|---|---|"]
        for r_ in (ref, row):
            md.append(f"| {r_['scene.channel.width']:.0f} | {r_['scene.channel.length']:.0f} | "
                      f"{r_['scene.channel.slope']:.3g} | {r_['Fr']:.3g} | " + " | ".join(
                          f"{r_[r]:.3g} +- {r_[f'{r}_stderr']:.2g}" for r in ("r_h", "r_U", "r_C")) + " |")
        change = []
        for r in ("r_h", "r_U", "r_C"):
            delta = row[r] - ref[r]
            se = float(np.hypot(row[f"{r}_stderr"], ref[f"{r}_stderr"]))
            change.append(f"{r} {delta:+.3f} +- {se:.3f} ({abs(delta) / se:.1f} standard errors)"
                          if se > 0 else f"{r} {delta:+.3f}")
        md.append("")
        md.append(f"{row['scene.channel.length']:.0f} d against 10 d at {row['scene.channel.width']:.0f} d: "
                  + ", ".join(change) + " (block standard errors, which understate the slow oscillations of "
                  "these flows).")
        md.append("")
    return md


def softness_section(data_dir: Path) -> list[str]:
    """The shipped softness series: the ratios at three Young's moduli of one small scene, and
    each ratio's change from the softest to the stiffest grains with its standard error."""
    df = load(data_dir)
    if df is None or df["scene.particles.youngs_modulus"].nunique() < 2:
        return []
    df = df.sort_values("scene.particles.youngs_modulus").reset_index(drop=True)
    first = df.iloc[0]
    md = [f"Sensitivity to the grains' softness (shipped in `{_rel(Path(data_dir), ROOT)}`: "
          f"{first['scene.channel.width']:.0f} d wide, {first['scene.channel.fill_height']:.0f} d settled, "
          f"{first['scene.channel.slope']:.0f} deg; the reference campaign uses 1 MPa):", "",
          "| Young's modulus (MPa) | verdict | Fr | r_h | r_U | r_C |", "|---|---|---|---|---|---|"]
    for _, row in df.iterrows():
        md.append(f"| {row['scene.particles.youngs_modulus'] / 1e6:.3g} | {row['verdict']} | {row['Fr']:.3g} | "
                  + " | ".join(f"{row[r]:.4g} +- {row[f'{r}_stderr']:.2g}" for r in ("r_h", "r_U", "r_C")) + " |")
    last = df.iloc[-1]
    change = []
    for r in ("r_h", "r_U", "r_C"):
        delta = last[r] - first[r]
        se = float(np.hypot(last[f"{r}_stderr"], first[f"{r}_stderr"]))
        change.append(f"{r} {delta:+.3f} +- {se:.3f}")
    md += ["", f"From {first['scene.particles.youngs_modulus'] / 1e6:.3g} to "
           f"{last['scene.particles.youngs_modulus'] / 1e6:.3g} MPa: " + ", ".join(change)
           + " (block standard errors, which understate the slow oscillations of these flows; a repeat "
           "of the 1 MPa scene moved r_h and r_U by up to 1.4 %).", ""]
    return md


def _plot(df, f: dict, path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    ws = width_series(df)
    w = ws["scene.channel.width"].to_numpy(float)
    for ax, r in zip(axes, ("r_h", "r_U", "r_C")):
        ax.errorbar(w, ws[r], yerr=ws.get(f"{r}_stderr"), fmt="o", label="reference campaign")
        fit = f[r]
        if fit["converged"]:
            xs = np.geomspace(w.min() / 1.2, TARGET_WIDTH_OVER_D * 3, 200)
            lo, hi = ratio_law.confidence_band(fit, xs)
            at_fr = f" at Fr = {target_froude(ws):.2f}" if "b_Fr" in fit["terms"] else ""
            ax.plot(xs, ratio_law.predict(fit, xs), "--", color="C2", label="saturating law" + at_fr)
            ax.fill_between(xs, lo, hi, color="C2", alpha=0.2)
        ax.plot([TARGET_WIDTH_OVER_D], [THESIS[r]], "*", color="C3", ms=10, label="thesis, 10 cm")
        ax.set_xscale("log")
        ax.set(xlabel="width / d", ylabel=r)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_and_close(fig, path)


def _plot_profiles(data_dir: Path, ws, path: Path) -> Path | None:
    """U(x)/U_b and C(x)/C_b per width from each shipped job's coefficients.json (profiles and
    wall-layer fits), against the distance from the nearer wall in diameters."""
    import json

    from dem.analysis.wall_layer import layer_model

    jobs = [(row, data_dir / "jobs" / row["job"] / "coefficients.json") for _, row in ws.iterrows()]
    jobs = [(row, p) for row, p in jobs if p.exists()]
    if not jobs:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for k, (row, coef_path) in enumerate(jobs):
        data = json.loads(coef_path.read_text())
        d, width = row["scene.particles.diameter"], row["scene.channel.width"] * row["scene.particles.diameter"]
        x = np.asarray(data["profiles"]["x"], float)
        x = x - (x[0] - 0.5 * (x[1] - x[0]))                 # from the wall at x = 0
        edges = np.concatenate([[0.0], 0.5 * (x[1:] + x[:-1]), [width]])
        for ax, (short, key) in zip(axes, (("v", "U_column"), ("c", "C_column"))):
            fit = data.get("wall_layer", {}).get(short, {})
            f_b = fit.get("f_bulk")
            y = np.asarray(data["profiles"][key], float)
            if not f_b:
                continue
            near = np.minimum(x, width - x) / d
            half = x <= 0.5 * width
            ax.plot(near[half], y[half] / f_b, "o", ms=2.5, color=f"C{k}",
                    label=f"W = {row['scene.channel.width']:.0f} d")
            model = layer_model(edges, f_b, fit["a"], fit["l"], width) / f_b
            ax.plot(near[half], model[half], "--", color=f"C{k}", lw=0.8)
    for ax, name in zip(axes, ("U / U_bulk", "C / C_bulk")):
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set(xlabel="distance from the wall / d", ylabel=name)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save_and_close(fig, path)


def _rel(p: Path, base: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path(base).resolve()))
    except ValueError:
        return str(p)
