"""PNG figures of one run's analysis (matplotlib, Agg backend; files only, no display)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dem.analysis.fields import FieldMap  # noqa: E402
from dem.analysis.measures import Coefficients  # noqa: E402
from dem.analysis.rheology import f0_model, mu_model  # noqa: E402
from dem.analysis.wall_layer import layer_model  # noqa: E402
from granflow_io import save_figure  # noqa: E402


def _save(fig, path: Path) -> Path:
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_figures(fm: FieldMap, co: Coefficients, out_dir) -> list[Path]:
    """Maps of c, v, T; wall and centre profiles; h(x); f0 and mu(I) fits. Returns the files written."""
    out = Path(out_dir)
    d = fm.geometry.diameter
    xe, ze = fm.x_edges / d, fm.z_edges / d
    written = []
    prof = co.profiles
    x = np.asarray(prof["x"], float) / d
    zs = np.asarray(prof["z_surface"], float) / d
    zb = np.asarray(prof["z_bed"], float) / d

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    for ax, (name, label, cmap) in zip(axes, (("c", "volume fraction c", "viridis"),
                                              ("v", "downstream velocity v (m/s)", "magma"),
                                              ("T", "granular temperature T (m$^2$/s$^2$)", "cividis"))):
        im = ax.pcolormesh(xe, ze, np.ma.masked_invalid(fm.fields[name]).T, cmap=cmap, shading="flat")
        ax.plot(x, zs, "w--", lw=1)
        ax.plot(x, zb, "w:", lw=1)
        fig.colorbar(im, ax=ax, label=label)
        ax.set_xlabel("x / d (across the width)")
    axes[0].set_ylabel("z / d (normal to the bed)")
    fig.suptitle("time-averaged cross-section (dashed: free surface, dotted: bed)")
    written.append(_save(fig, out / "maps.png"))

    nx = fm.fields["c"].shape[0]
    mid = [nx // 2] if nx % 2 else [nx // 2 - 1, nx // 2]
    zc = fm.z_centres / d
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
    for ax, name, label in ((axes[0], "v", "v (m/s)"), (axes[1], "c", "c")):
        f, se = fm.fields[name], fm.stderr[name]
        wall = 0.5 * (f[0] + f[-1])
        wse = 0.5 * np.hypot(se[0], se[-1])
        centre = np.mean(f[mid], axis=0)
        cse = np.sqrt(np.sum(se[mid] ** 2, axis=0)) / len(mid)
        ax.errorbar(wall, zc, xerr=wse, fmt="o-", ms=3, label="wall column")
        ax.errorbar(centre, zc, xerr=cse, fmt="s-", ms=3, label="centre")
        if name == "c" and "c3d_wall" in fm.fields:
            ax.plot(fm.fields["c3d_wall"], zc, "^:", ms=3, label="camera at wall (6.2.14)")
        ax.set_xlabel(label)
        ax.legend()
    axes[0].set_ylabel("z / d")
    written.append(_save(fig, out / "profiles.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.errorbar(x, np.asarray(prof["h"], float) / d, yerr=np.nan_to_num(np.asarray(prof["h_stderr"], float)) / d,
                fmt="o-", label="h")
    ax.plot(x, zs, "--", label="free surface")
    ax.plot(x, zb, ":", label="bed")
    ax.set_xlabel("x / d")
    ax.set_ylabel("elevation / d")
    ax.set_title(f"flow depth: r_h = {co['r_h']:.3g}" if "r_h" in co.values else "flow depth")
    ax.legend()
    written.append(_save(fig, out / "flow_depth.png"))

    layers = co.wall_layer or {}
    if layers:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for ax, (short, key, label) in zip(axes, (("v", "U_column", "depth-averaged v (m/s)"),
                                                   ("c", "C_column", "depth-averaged c"))):
            fit = layers.get(short, {})
            ax.plot(x, np.asarray(prof[key], float), "o", label="columns")
            if fit.get("l") is not None:
                xe_m = np.linspace(0, fm.geometry.width, 400)
                xf = 0.5 * (xe_m[1:] + xe_m[:-1]) / d
                ax.plot(xf, layer_model(xe_m, fit["f_bulk"], fit["a"], fit["l"], fm.geometry.width), "-",
                        label=f"l = {fit['l'] / d:.3g} +- {fit['l_stderr'] / d:.2g} d, chi2/dof {fit['chi2_reduced']:.2g}")
            ax.set_title(f"{short}: {fit.get('verdict', '')}" + (f", L = {fit['L'] / d:.3g} d" if fit.get("verdict") == "plateau"
                                                              else ""))
            ax.set_xlabel("x / d")
            ax.set_ylabel(label)
            ax.legend(fontsize=8)
        written.append(_save(fig, out / "wall_layer.png"))

    rh = co.rheology or {}
    if rh.get("available"):
        p = rh["profiles"]
        fig, ax = plt.subplots(figsize=(7, 4.5))
        cgrid = np.linspace(max(0.0, np.min(p["c"]) - 0.05), 0.7, 200)
        for key, mark in (("fo_tau", "o"), ("fo_p", "s")):
            ax.errorbar(p["c"], p[key], yerr=np.nan_to_num(np.asarray(p[key + "_stderr"], float)), fmt=mark,
                        label=key.replace("fo_", "f_o,"))
            fit = rh.get("fit_" + key, {})
            if fit.get("converged"):
                pm = fit["parameters"]
                ax.plot(cgrid, f0_model(cgrid, pm["m"]["value"], pm["gamma"]["value"], pm["c_star"]["value"]),
                        "-", label=f"fit m={pm['m']['value']:.3g}, gamma={pm['gamma']['value']:.3g}")
            elif fit:
                # the reason is in coefficients.json; here only whether the model's range was left
                why = ("data outside 0 < f_o < 1" if fit.get("points_out_of_range")
                       else "see coefficients.json")
                ax.plot([], [], " ", label=f"{key.replace('fo_', 'f_o,')}: not fitted ({why})")
        ax.axhspan(0.0, 1.0, color="0.92", zorder=0, label="the model's range")
        ax.set_title(f"f_o with stresses from the {'DEM stress tensor' if rh.get('stress_source') == 'dem' else 'weight'}")
        ax.set_xlabel("c")
        ax.set_ylabel("f_o")
        values = np.append(np.asarray(p["fo_tau"], float), np.asarray(p["fo_p"], float))
        values = values[np.isfinite(values)]       # a layer at rest has no f_o (no shear rate)
        top = float(values.max()) if values.size else 0.0
        ax.set_ylim(-0.1, max(1.3, 1.1 * top))   # every point visible, also those the model cannot reach
        ax.legend(fontsize=8)
        written.append(_save(fig, out / "f0.png"))
        if "mu" in p:
            fig, ax = plt.subplots(figsize=(6, 4))
            ax.semilogx(p["I"], p["mu"], "o", label="DEM")
            fit = rh.get("fit_mu_I", {})
            if fit.get("converged"):
                pm = fit["parameters"]
                Ig = np.logspace(np.log10(max(min(p["I"]), 1e-4)), np.log10(max(p["I"])), 100)
                ax.semilogx(Ig, mu_model(Ig, pm["mu_s"]["value"], pm["mu_2"]["value"], pm["I_0"]["value"]), "-",
                            label="mu(I) fit")
            ax.set_xlabel("I")
            ax.set_ylabel("mu = tau / p")
            ax.legend()
            written.append(_save(fig, out / "mu_I.png"))
    return written
