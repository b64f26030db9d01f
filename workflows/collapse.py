"""A collapse campaign's measurements (campaigns/collapse.toml): each finished job's
``dem.analysis.collapse`` from its frames, with its scene's geometry."""
from __future__ import annotations



def collapse_from_campaign(folder, progress=print) -> dict:
    """Per finished job of a campaign folder: the collapse's erosion, runout, speeds, time to rest
    and deposit. Jobs without frames are listed with the reason."""
    from dem.analysis.collapse import collapse
    from dem.particles.frames import ParticleFrames
    from workflows.results import finished_frames

    jobs, left_out = [], {}
    for row, path, _ in finished_frames(folder, "collapse", left_out, progress):
        job = row["job"]
        entry = {"job": job, **{key: float(row[f"scene.channel.{key}"]) for key in
                                ("column_length", "column_bed", "fill_height", "slope", "length", "width")
                                if f"scene.channel.{key}" in row}}
        jobs.append({**entry, **collapse(ParticleFrames.open(path))})
    return {"jobs": jobs, "left_out": left_out}


# -- the continuum twin: the same collapse in the depth-averaged model --------------------------
#
# The DEM collapse is symmetric about its column's middle, so the twin is its half: a wall at the
# symmetry plane (x = -column_length / 2), the column up to x = 0, the bed beyond it to the end of
# the half-length, all at rest on the rigid base (the rough base's top, z = 0). The depths are
# the DEM's own (the slices' grain volume over the settled packing, dem.analysis.collapse) turned
# into the model's: a depth h at the settled packing holds the solids of h * packing / C*.
# Friction and grain size are the campaign's: mu_eff of the deposition campaign (phi = asin(mu))
# and the start angle the case gives; the erosion and deposition rates are what the twin scans.

def continuum_twin(job: dict, parameters: dict, closure: dict | None = None, cells: int = 240,
                   t_end: float = 0.5, solver: str = "hllem", order: int = 1):
    """The continuum Case of one collapse job's result (``collapse_from_campaign``'s entry):
    its half-domain, column and bed, with ``parameters`` (phi_start, erosion_speed,
    deposition_speed, rest_layer, ...) and ``closure`` (phi, c_star, ...) given by the caller."""
    from continuum.cases.case import Case
    from continuum.models.closures import DEFAULTS
    from dem.simulation.scene import SETTLED_PACKING

    d = job["diameter"]
    col = job["column"]
    half_column = 0.5 * (col["y1"] - col["y0"])
    half_length = 0.5 * col["length"]
    c_star = (closure or {}).get("c_star", DEFAULTS["c_star"])
    scale = SETTLED_PACKING / c_star * d
    bed = job["bed_depth_d"] * scale
    top = (job["bed_depth_d"] + col["height_above_bed_d"]) * scale
    return Case.from_dict({
        "model": "granular", "name": f"continuum twin of the DEM collapse {job['job']}",
        "grid": {"x_min": -half_column, "x_max": half_length - half_column, "cells": cells},
        "initial": {"kind": "dam_break", "x0": 0.0, "eta_left": top, "eta_right": bed},
        "numerics": {"solver": solver, "order": order, "cfl": 0.9},
        "boundary": {"left": "wall", "right": "wall"},
        "parameters": {"rigid_base": 0.0, **parameters},
        "closure": {"d": d, **(closure or {})},
        "run": {"t_end": t_end, "snapshots": max(40, round(200 * t_end))}})


def twin_measures(solution, d: float, phi_deg: float, rho_s: float, column_edge: float = 0.0) -> dict:
    """The twin's numbers as the DEM collapse's: the largest erosion into the bed beyond the
    column (the static bed's lowest level below its start, x > column_edge), the runout (the
    furthest cell beyond the edge whose surface rose a grain, ``d``), the largest speed, and
    that of the flowing layer where it is at least dem.analysis.collapse.BODY grains deep, the
    peak kinetic energy per unit width (``rho_s``: the grains' density),
    the time the kinetic energy falls below 1e-4 of its peak, and the deposit's slope measured as
    the DEM's (``dem.analysis.collapse.flank_slope``: the final surface where it stands 20 to 80 %
    of its largest rise above the initial bed). ``phi_deg`` is kept for the callers' records."""
    import numpy as np

    from dem.analysis.collapse import BODY, flank_slope

    f, x, t = solution.fields, solution.x, solution.t
    beyond = x > column_edge
    z_b = f["z_b"][:, beyond]
    eroded = float(np.max(z_b[0] - z_b.min(axis=0)))
    ke = (f["C"] * f["h"] * f["U"] ** 2).sum(axis=1)
    moving = np.flatnonzero(ke >= 1e-4 * ke.max())
    last = int(moving.max()) + 1 if moving.size else 0
    raised = beyond & (f["eta"][-1] - f["eta"][0] > d)
    # the twin is one flank (the half-collapse), its surface's rise over the bed's initial level
    dep = flank_slope(x, f["eta"][-1] - f["eta"][0][-1], (np.ones(x.size, dtype=bool),))
    body = f["h"] >= BODY * d
    dx = float(x[1] - x[0])
    # the solids' kinetic energy per unit width, 1/2 rho_s C h U^2 over the cells (the DEM's along
    # the flow, per side)
    energy = 0.5 * rho_s * (f["C"] * f["h"] * f["U"] ** 2).sum(axis=1) * dx
    return {"largest_erosion_m": eroded, "runout_m": float(x[raised].max() - column_edge) if raised.any() else 0.0,
            "largest_speed_m_s": float(np.abs(f["U"]).max()),
            "largest_body_speed_m_s": float(np.abs(f["U"][body]).max()) if body.any() else 0.0,
            "peak_kinetic_energy_J_per_m": float(energy.max()),
            "kinetic_rest_after_s": float(t[last]) if last < t.size else None,
            "deposit_slope_deg": dep["slope_deg"] if dep else None}
