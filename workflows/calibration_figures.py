"""Figures of a calibration, drawn from its ``closure.json`` alone (the fits, their data
and residuals). Used by ``granflow calibrate`` next to the closure and by the report."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granflow_io import save_figure
from workflows import ratio_law


def pyplot():
    """matplotlib.pyplot on the Agg backend (no screen needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_calibration(closure: dict, out: Path) -> list[Path]:
    """Fits over their points with 95 % confidence bands, their residuals, the E1-C* confidence
    ellipse, parity, and the ratio trends; all from closure.json's own data."""
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    q = closure["fit_quality"]
    data, fits = q["data"], q["fits"]
    C = np.array(data["C"])
    sC = np.array(data["C_stderr"]) if data.get("C_stderr") else None
    hd, X, F1 = np.array(data["h_over_d"]), np.array(data["X"]), np.array(data["F1"])
    hw = np.array(data.get("h_over_W") or [np.nan] * C.size)
    tn = np.tan(np.radians(data["slope_deg"]))
    steady = np.array([vv == "steady" for vv in data["verdict"]])
    written = []

    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    ax = axes[0, 0]
    _points(ax, hd, C, sC, steady)
    ch = fits["c_vs_h_over_d"]
    if ch["converged"]:
        xs = np.linspace(0, hd.max() * 1.1, 100)
        _band(ax, xs, np.column_stack([xs ** k for k in range(len(ch["names"]))]), ch,
              f"{ch['model']}, R^2 {fmt(ch['r2'])}" + ("" if ch.get("fitted", True) else " (refused)"))
    ax.set(xlabel="h/d", ylabel="C", title="C against h/d (cf. 6.3.6)")
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    _points(ax, C, F1, None, steady)
    fr = fits["flow_rate"]
    if fr["converged"]:
        cs = np.linspace(C.min() * 0.95, max(C.max() * 1.02, 0.0), 100)
        _band(ax, cs, np.column_stack([np.ones_like(cs), cs]), fr, f"line a + b C, R^2 {fmt(fr['r2'])}")
    ax.set(xlabel="C", ylabel="F1 = Q d / (B h^2 sqrt(g h))", title="flow-rate relation (cf. 6.3.7)")
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    _points(ax, X, C, sC, steady)
    cf = fits["concentration"]
    if cf["converged"]:
        xs = np.linspace(0, X.max() * 1.3, 200)
        e1, cs = (cf["parameters"][k]["value"] for k in ("e1", "c_star"))
        # delta method: the gradient of C* E1 / (E1 + x) in (E1, C*)
        grad = np.column_stack([cs * xs / (e1 + xs) ** 2, e1 / (e1 + xs)])
        _band(ax, xs, grad, cf, f"C* = {cs:.3f}, E1 = {e1:.3g}, R^2 {fmt(cf.get('r2'))}"
              + ("" if cf.get("fitted") else " (refused)"), centre=cs * e1 / (e1 + xs))
    ax.set(xlabel="X = alpha_cu Fr d/h", ylabel="C", title="concentration closure (6.3.12)")
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    _points(ax, hw, tn, None, steady)
    fric = fits["friction"]
    if fric["converged"] and np.all(np.isfinite(hw)):
        xs = np.linspace(0, hw.max() * 1.1, 50)
        phi = fric.get("phi_deg", {}).get("value")
        _band(ax, xs, np.column_stack([np.ones_like(xs), xs]), fric,
              f"mu_b + mu_w h/W, phi = {phi:.2f} deg" + ("" if fric.get("fitted") else " (refused)"))
    for s in fric.get("arrested_slopes", []):
        ax.axhline(math.tan(math.radians(s)), color="r", lw=0.6, ls=":")
    ax.set(xlabel="h / W", ylabel="tan(slope)", title="friction with the wall term (red: arrested runs)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(save_and_close(fig, out / "calibration_fits.png"))

    written.append(_residuals(plt, fits, data, out))
    written.append(_ellipse(plt, fits, out))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    par = fits["parity"]
    ax = axes[0]
    if par.get("q_dem"):
        qd, qc = np.array(par["q_dem"]), np.array(par["q_closure"])
        ax.loglog(qd, qc, "o")
        lim = [min(qd.min(), qc.min()) * 0.7, max(qd.max(), qc.max()) * 1.4]
        ax.plot(lim, lim, "k-", lw=0.8)
        ax.set(title=f"discharge parity (rms rel. error {par['rms_relative_error']:.1%})")
    else:
        ax.set(title=f"no discharge parity: {par.get('reason')}")
    ax.set(xlabel="Q DEM (m^3/s)", ylabel="Q closure (m^3/s)")
    ax = axes[1]
    Fr, alpha = np.array(data["Fr"]), np.array(data["alpha_cu"])
    _points(ax, Fr, alpha, None, steady)
    tr = fits["alpha_cu"]["trend_with_Fr"]
    ax.axhline(fits["alpha_cu"]["mean"], color="k", lw=0.8, label=f"mean {fits['alpha_cu']['mean']:.3f}")
    if tr["converged"]:
        xs = np.linspace(0, Fr.max() * 1.1, 50)
        _band(ax, xs, np.column_stack([np.ones_like(xs), xs]), tr, "linear trend")
    ax.set(xlabel="Fr", ylabel="alpha_cu", title="shape factor against Fr")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(save_and_close(fig, out / "calibration_parity.png"))

    rt = q["ratios"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 7))
    wd = np.array(data["width_over_d"])
    for j, r in enumerate(("r_h", "r_U", "r_C")):
        y = np.array(data[r])
        e = np.array(data[f"{r}_stderr"]) if data.get(f"{r}_stderr") else None
        ex, fit = rt[r]["extrapolation"], rt[r]["fit"]
        tx = rt["target"]["width_over_d"]
        ax = axes[0, j]
        _points(ax, wd, y, e, steady)
        if fit.get("converged"):
            xs = np.geomspace(min(wd.min(), tx) / 1.2, max(wd.max(), tx) * 1.5, 200)
            lo, hi = ratio_law.confidence_band(fit, xs)
            ax.plot(xs, ratio_law.predict(fit, xs), "--", color="C2", label="saturating law")
            ax.fill_between(xs, lo, hi, color="C2", alpha=0.2, label=f"{fit['level']:.0%} confidence")
            ri = fit["r_inf"]
            ax.axhline(ri["value"], color="C4", lw=0.8, ls=":",
                       label=f"r_inf = {ri['value']:.3g} [{ri['confidence_interval'][0]:.3g}, "
                             f"{ri['confidence_interval'][1]:.3g}]")
        if ex["value"] is not None:
            ax.errorbar([tx], [ex["value"]], yerr=[[ex["value"] - ex["prediction_interval"][0]],
                                                   [ex["prediction_interval"][1] - ex["value"]]],
                        fmt="s", color="C3", label="target (prediction interval)"
                        + (", extrapolated" if ex.get("outside") else ""))
        ax.set_xscale("log")
        ax.set(xlabel="width / d", ylabel=r)
        ax.legend(fontsize=6)
        ax = axes[1, j]
        _points(ax, hd, y, e, steady)
        ax.set(xlabel="h / d", ylabel=r)
    fig.suptitle("wall-to-bulk ratios and their extrapolation to the target channel")
    fig.tight_layout()
    written.append(save_and_close(fig, out / "calibration_ratios.png"))
    return written


def _band(ax, xs, design, fit, label, centre=None):
    """The fitted curve and its 95 % confidence band (t quantile of the fit's dof) from the covariance."""
    cov = np.asarray(fit["covariance"])
    coef = np.array([fit["parameters"][k]["value"] for k in fit["names"]])
    y = design @ coef if centre is None else centre
    half = fit["t95"] * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", design, cov, design), 0, None)) \
        if fit.get("t95") is not None else None
    line, = ax.plot(xs, y, "--", label=label)
    if half is not None:
        ax.fill_between(xs, y - half, y + half, color=line.get_color(), alpha=0.2, lw=0,
                        label=f"95 % band (dof {fit['dof']})")


def _residuals(plt, fits, data, out):
    """Residuals of each fit against its regressor: structure there means the model is wrong."""
    panels = [("concentration", "X", "C - fit"), ("flow_rate", "C", "F1 - line"), ("c_vs_h_over_d", "h_over_d",
              "C - fit"), ("friction", "h_over_W", "tan(slope) - fit")]
    fig, axes = plt.subplots(1, len(panels), figsize=(14, 3.4))
    for ax, (name, xkey, ylabel) in zip(axes, panels):
        fit = fits.get(name, {})
        if fit.get("converged") and data.get(xkey):
            x, r = np.array(data[xkey]), np.array(fit["residuals"])
            ax.plot(x, r, "o")
            if fit.get("residual_std"):
                ax.axhspan(-fit["residual_std"], fit["residual_std"], color="0.85", label="+- s (SSR/dof)")
            ax.legend(fontsize=7)
        ax.axhline(0, color="k", lw=0.8)
        ax.set(xlabel=xkey.replace("_over_", "/"), ylabel=ylabel, title=name)
    fig.tight_layout()
    return save_and_close(fig, out / "calibration_residuals.png")


def _ellipse(plt, fits, out):
    """The joint 95 % confidence region of (E1, C*) (2 F(2, dof) scaling), the flow-rate line's,
    and the thesis's point (E1 0.025, C* 0.61)."""
    from scipy.stats import f as fdist

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for fit, key_cov, label in ((fits["concentration"], "covariance", "concentration fit"),
                                (fits["flow_rate"], "derived_covariance", "flow-rate line")):
        if not fit.get("converged") or key_cov not in fit or fit.get("dof", 0) < 1:
            continue
        if key_cov == "covariance":
            centre = [fit["parameters"]["e1"]["value"], fit["parameters"]["c_star"]["value"]]
        else:
            centre = [fit["derived"]["e1"]["value"], fit["derived"]["c_star"]["value"]]
        cov = np.asarray(fit[key_cov])
        scale = math.sqrt(2.0 * fdist.ppf(0.95, 2, fit["dof"]))
        vals, vecs = np.linalg.eigh(cov)
        th = np.linspace(0, 2 * math.pi, 200)
        pts = vecs @ (np.sqrt(np.clip(vals, 0, None))[:, None] * np.vstack([np.cos(th), np.sin(th)])) * scale
        line, = ax.plot(centre[0] + pts[0], centre[1] + pts[1], label=f"{label} 95 % region (dof {fit['dof']})")
        ax.plot(*centre, "o", color=line.get_color())
    ax.plot([0.025], [0.61], "k*", ms=10, label="thesis (0.025, 0.61)")
    ax.set(xlabel="E1", ylabel="C*", title="E1 - C* joint confidence")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_and_close(fig, out / "calibration_ellipse.png")


def _points(ax, x, y, err, steady):
    x, y = np.asarray(x), np.asarray(y)
    ax.errorbar(x[steady], y[steady], yerr=None if err is None else np.asarray(err)[steady], fmt="o",
                label="steady runs")
    if (~steady).any():
        ax.errorbar(x[~steady], y[~steady], yerr=None if err is None else np.asarray(err)[~steady], fmt="o",
                    mfc="none", label="not steady")


def save_and_close(fig, path: Path) -> Path:
    """Write a report figure atomically at the report's resolution, then free it."""
    plt = pyplot()
    save_figure(fig, path, dpi=90)
    plt.close(fig)
    return path


def fmt(x):
    """Three decimals, or n/a for a value that was not computed."""
    return "n/a" if x is None else f"{x:.3f}"
