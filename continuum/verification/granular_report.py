"""The granular section of the verification report: the stress matrix's outcomes and the
self-convergence / error-against-run-time study, as CSV, PNG and markdown."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from continuum.verification.granular import SCALE, cheapest
from continuum.verification.tables import md_table
from granflow_io import save_figure, write_csv, write_text


def write_granular_section(out_dir, stress: pd.DataFrame | None = None, conv: pd.DataFrame | None = None,
                           independent: dict | None = None) -> Path:
    """Write granular_stress.csv, granular_convergence.csv, granular_error_vs_time.png, the
    independent checks (granular_<name>.csv) and granular.md (a section to append to report.md)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = ["## Granular mobile-bed model\n"]
    if stress is not None:
        write_csv(stress, out / "granular_stress.csv", index=False)
        counts = stress.groupby(["solver", "order", "outcome"]).size().unstack(fill_value=0).reset_index()
        parts.append("### Stress matrix (d/h 1e-4..0.1, Fr 0..10, bed slope 0..45 deg, phi 10..40 deg, "
                     "h = 1e-9 m, U = 0, C = C*)\n")
        parts.append(md_table(counts))
        parts.append("\nA failed case stopped with a message naming the time and the cell (or reached "
                     "`run.max_steps`, 100 times the steps planned: a collapsed time step); a refused one was "
                     "rejected before the run with a one-line error. `granular_stress.csv` has each case's "
                     "steps and mean time step.\n")
        stable = stress[stress.outcome == "stable"]
        if not stable.empty:
            parts.append(f"\nLargest solid-mass error over the stable runs: {stable.solid_mass_error.max():.2e}. "
                         "Full table: `granular_stress.csv`.\n")
    if conv is not None:
        write_csv(conv, out / "granular_convergence.csv", index=False)
        fig, axes = plt.subplots(1, conv.problem.nunique(), figsize=(11, 4.2))
        axes = np.atleast_1d(axes)
        for ax, (problem, grp) in zip(axes, conv.groupby("problem")):
            for (solver, order), g in grp.groupby(["solver", "order"]):
                g = g.sort_values("cells")
                ax.loglog(g.wall_time_s, g.L1_eta, "o-" if order == 2 else "s--", label=f"{solver} O{order}")
            ax.set_title(problem)
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel("L1 error of eta [m^2]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        save_figure(fig, out / "granular_error_vs_time.png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        parts.append("### Self-convergence and error against run time\n")
        parts.append("L1 error of eta [m^2] against a fine HLLEM second-order run (1600 cells in the quick report, 3200 in the full one) (plot: "
                     "`granular_error_vs_time.png`; wall times in `granular_convergence.csv`):\n")
        piv = conv.pivot_table(index=["problem", "solver", "order"], columns="cells", values="L1_eta").reset_index()
        piv.columns = [str(c) for c in piv.columns]
        parts.append(md_table(piv))
        parts.append("\nCheapest scheme per relative L1 target (error / (step height x domain) for the dam "
                     "break, / (h x length) for the uniform flow), i.e. which scheme to choose for 1 % and "
                     "0.1 % accuracy:\n")
        parts.append(md_table(cheapest(conv, SCALE)))
        parts.append("\nWall times are single measurements on a shared machine: read them as ratios.\n")
    if independent:
        parts.extend(_independent_parts(out, independent))
    text = "\n".join(parts) + "\n"
    return write_text(out / "granular.md", text)


_INDEPENDENT = {
    "ode": ("Friction in time: uniform flow decelerating on a 10 deg bed, phi = 20 deg, against the "
            "ODE dQ3/dt = g W(Q3) (sin 10 - sin 20) solved by scipy (DOP853, rtol 1e-12), and the same "
            "flow on a plane inclined at 10 deg over a flat bed, dQ3/dt = g W(Q3) (sin 10 - cos 10 sin 20); "
            "a fixed grid, the CFL number halved; error of U [m/s] at t = 0.1 s:",
            ["frame", "order", "cfl", "steps", "U_ode_m_s", "error_U_m_s", "observed_order"]),
    "smooth": ("Smooth periodic flow (flat bed, 5 cm deep at 0.5 m/s, 5 % sine), phi = 20 deg, t = 0.04 s: "
               "L1 of eta [m^2] between successive grids and the observed order:",
               ["order", "cells", "L1_eta_m2", "observed_order"]),
    "mangeney": ("Dam break of compact material on a rigid plane at 30 deg (mu = sin 20 deg) against "
                 "Mangeney, Heinrich & Roche (2000) at t = 0.5 s (cases/granular_inclined_dam_break.toml); "
                 "relative L1 of h and of hU:",
                 ["order", "cells", "relative_L1_h", "relative_L1_hU", "observed_order_h", "solid_mass_error"]),
    "sensitivity": ("Thesis dam break (HLLEM order 1): sensitivity to the regularisation. Erosion depth [m], "
                    "peak speed [m/s], time to rest [s] (snapshots every 0.025 s), deposit slope [deg], and "
                    "their relative changes against the baseline:",
                    ["variant", "largest_erosion_m", "largest_speed_m_s", "at_rest_from_s", "deposit_slope_deg",
                     "change_largest_erosion_m", "change_largest_speed_m_s", "change_at_rest_from_s",
                     "change_deposit_slope_deg"]),
    "alpha_law": ("Thesis dam break (HLLEM order 1) against the shape-factor law alpha(C) = alpha_flow + "
                  "(1 - alpha_flow) exp(-(1 - C/C*)/dilation_scale) (docs/granular-model.md, \"alpha(C)\"): peak "
                  "speed [m/s], time to rest [s], deposit slope [deg], the largest relative dilation 1 - C/C* of a "
                  "moving cell, and the relative changes against the default law:",
                  ["variant", "largest_speed_m_s", "at_rest_from_s", "deposit_slope_deg", "largest_moving_dilation",
                   "change_largest_speed_m_s", "change_at_rest_from_s", "change_deposit_slope_deg"]),
}
for _o in (1, 2):
    _INDEPENDENT[f"erosion_order{_o}"] = (
        f"Erodible dam break (cases/granular_dam_break_erodible.toml, HLLEM order {_o}; the erosion law, "
        "docs/granular-model.md \"Erosion and deposition\"): erosion depth [m], peak speed [m/s] (all cells; and of "
        "the flowing body, layers thicker than 10 grains), the time after "
        "which the kinetic energy stays below 1e-4 of its peak [s] (snapshots every 0.05 s; thin surface layers "
        "keep creeping at mm/s), deposit slope [deg], the largest speed at the end (2 s) and the relative changes "
        "against the baseline (requirement: < 10 % for factors of 10 in rest_dilation, rest_layer, "
        "max_flow_depth; the rigid base only where it is reached):",
        ["variant", "largest_erosion_m", "largest_speed_m_s", "largest_body_speed_m_s", "kinetic_rest_from_s",
         "deposit_slope_deg", "largest_final_speed_m_s", "change_largest_erosion_m", "change_largest_speed_m_s",
         "change_largest_body_speed_m_s", "change_kinetic_rest_from_s", "change_deposit_slope_deg"])
    _INDEPENDENT[f"deposition_order{_o}"] = (
        f"Dam break with start/stop hysteresis and a deposition rate (cases/granular_dam_break_hysteresis.toml, "
        f"HLLEM order {_o}, 15 s): the deposit's slope [deg] against the surface angles between which the issue asks it to lie "
        "(the friction is sin(angle): at rest up to tan(slope) = sin(phi_start), decelerating below "
        "tan(slope) = sin(phi)), against the deposition rate, the static angle and the regularisation; the time "
        "after which the kinetic energy stays below 1e-4 of its peak [s], the peak speed over all cells and of the "
        "flowing body (layers thicker than 10 grains) [m/s], the largest speed at the end [m/s]:",
        ["variant", "deposit_slope_deg", "stop_surface_angle_deg", "start_surface_angle_deg",
         "deposit_between_angles", "largest_erosion_m", "largest_speed_m_s", "largest_body_speed_m_s",
         "kinetic_rest_from_s", "largest_final_speed_m_s", "change_largest_erosion_m",
         "change_largest_body_speed_m_s", "change_deposit_slope_deg"])


def _independent_parts(out: Path, independent: dict) -> list[str]:
    parts = ["### Against answers from outside the code\n"]
    for name, table in independent.items():
        write_csv(table, out / f"granular_{name}.csv", index=False)
        text, columns = _INDEPENDENT.get(name, (name, list(table.columns)))
        parts.append(text + f" (`granular_{name}.csv`)\n")
        parts.append(md_table(table[[c for c in columns if c in table.columns]], "{:.3g}"))
        parts.append("")
    parts.append("Without the erosion law the regularisation's rest parameters (rest_dilation, rest_layer) move "
                 "the dam break by less than 10 %, but the rigid base and max_flow_depth decide its erosion depth, "
                 "peak speed and time to rest (the flowing layer reaches down to whichever bounds it). With the "
                 "law (the erodible dam break) the erosion rate sets the flowing depth: max_flow_depth and an "
                 "unreached rigid base change nothing, and since the static bed holds no face steeper than "
                 "Rankine's failure plane (no single-cell pits) a resting layer 10 times thicker or thinner than "
                 "the case's 0.3 grain, and rest_dilation, move the erosion, the peak speed, the time to rest and "
                 "the deposit by less than 10 % at both orders (the erosion tables; a 10-grain sheet, 7.5 mm, "
                 "is as deep as the front and slows it by 12 %: the rows outside the factor 10). With "
                 "start/stop hysteresis, a deposition rate and a depth-dependent "
                 "dynamic friction (the hysteresis dam break) the deposit lies in the band between the two "
                 "surface angles, set by the deposition rate (without it the layer overshoots to 12 deg), for "
                 "resting layers from 0.03 to 3 grains; a 10-grain one puts it below the band "
                 "(docs/granular-model.md). "
                 "The shape-factor law alpha(C) reproduces the former alpha_cu = 1 "
                 "pin: the collapse's moving cells stay within about 1e-9 of C*, where alpha(C) = 1; a "
                 "closure with a constant alpha_cu below 1 dilates the compact column and does not stop.\n")
    return parts
