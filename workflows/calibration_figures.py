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
    """Fits over their points, parity, and the ratio trends; from closure.json's own data."""
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    q = closure["fit_quality"]
    data, fits, v = q["data"], q["fits"], closure["values"]
    C = np.array(data["C"])
    sC = np.array(data["C_stderr"]) if data.get("C_stderr") else None
    hd, X, F1 = np.array(data["h_over_d"]), np.array(data["X"]), np.array(data["F1"])
    steady = np.array([vv == "steady" for vv in data["verdict"]])
    written = []

    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    ax = axes[0, 0]
    _points(ax, hd, C, sC, steady)
    ch = fits["c_vs_h_over_d"]
    if ch["converged"]:
        xs = np.linspace(0, hd.max() * 1.1, 100)
        coef = [p["value"] for p in ch["parameters"].values()]
        ax.plot(xs, sum(c * xs ** k for k, c in enumerate(coef)), "--", label=f"{ch['model']}, R^2 {fmt(ch['r2'])}")
    ax.set(xlabel="h/d", ylabel="C", title="C against h/d (cf. 6.3.6)")
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    _points(ax, C, F1, None, steady)
    fr = fits["flow_rate"]
    if fr["converged"]:
        cs = np.linspace(min(C.min(), v["c_star"]) * 0.95, max(C.max(), v["c_star"]) * 1.02, 100)
        a, b = fr["parameters"]["a"]["value"], fr["parameters"]["b"]["value"]
        ax.plot(cs, a + b * cs, "--", label=f"line a + b C, R^2 {fmt(fr['r2'])}")
    ax.plot(np.sort(C), v["e1"] * (v["c_star"] - np.sort(C)), ":", label="closure E1 (C* - C)")
    ax.set(xlabel="C", ylabel="F1 = Q d / (B h^2 sqrt(g h))", title="flow-rate relation (cf. 6.3.7)")
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    _points(ax, X, C, sC, steady)
    xs = np.linspace(0, X.max() * 1.3, 200)
    cf = fits["concentration"]
    ax.plot(xs, v["c_star"] * v["e1"] / (v["e1"] + xs), "--",
            label=f"C* = {v['c_star']:.3f}, E1 = {v['e1']:.3g}, R^2 {fmt(cf.get('r2'))}")
    ax.set(xlabel="X = alpha_cu Fr d/h", ylabel="C", title="concentration closure (6.3.12)")
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    Fr, alpha = np.array(data["Fr"]), np.array(data["alpha_cu"])
    _points(ax, Fr, alpha, None, steady)
    tr = fits["alpha_cu"]["trend_with_Fr"]
    ax.axhline(fits["alpha_cu"]["mean"], color="k", lw=0.8, label=f"mean {fits['alpha_cu']['mean']:.3f}")
    if tr["converged"]:
        xs = np.linspace(0, Fr.max() * 1.1, 50)
        ax.plot(xs, tr["parameters"]["a0"]["value"] + tr["parameters"]["slope_per_Fr"]["value"] * xs, "--",
                label="linear trend")
    ax.set(xlabel="Fr", ylabel="alpha_cu", title="shape factor against Fr")
    ax.legend(fontsize=7)
    fig.tight_layout()
    written.append(save_and_close(fig, out / "calibration_fits.png"))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    par = fits["parity"]
    qd, qc = np.array(par["q_dem"]), np.array(par["q_closure"])
    ax = axes[0]
    ax.loglog(qd, qc, "o")
    lim = [min(qd.min(), qc.min()) * 0.7, max(qd.max(), qc.max()) * 1.4]
    ax.plot(lim, lim, "k-", lw=0.8)
    ax.set(xlabel="Q DEM (m^3/s)", ylabel="Q closure (m^3/s)",
           title=f"discharge parity (rms rel. error {par['rms_relative_error']:.1%})")
    ax = axes[1]
    I, tn = np.array(data["I"]), np.tan(np.radians(data["slope_deg"]))
    _points(ax, I, tn, None, steady)
    fric = fits["friction"]
    xs = np.linspace(0, I.max() * 1.1, 50)
    ax.plot(xs, fric["parameters"]["mu_s"]["value"] + fric["parameters"]["k"]["value"] * xs, "--",
            label=f"phi = {v['phi']:.2f} deg")
    for s in fric.get("arrested_slopes", []):
        ax.axhline(math.tan(math.radians(s)), color="r", lw=0.6, ls=":")
    ax.set(xlabel="I = Fr d/h", ylabel="tan(slope)", title="friction (red: arrested runs)")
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
