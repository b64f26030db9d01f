"""What a granular collapse over an erodible bed does, from its frames (scenes with a column:
``channel.column_length``, ``column_bed``; campaigns/collapse.toml).

The continuum's erodible dam break is judged by its largest erosion, its peak speed, its time to
rest and its deposit (continuum/verification/granular_sensitivity.py). The DEM collapse gives the
same numbers from the grains:

- the deposit h(y): per slice of ``bin_width`` diameters along the flow, the grains' volume over
  the slice's area and the settled packing (``SETTLED_PACKING``), i.e. the depth the slice's
  grains would fill at rest: robust against the few grains that bounce off the surface;
- the erosion: a grain of the bed (below the cut, outside the column, in the first frame) is
  mobilised once it has moved more than ``MOBILISED`` diameters from where it started (nearest
  periodic images along and, without side walls, across the flow); per slice the erosion depth
  is the cut's height minus the starting bottom of the deepest mobilised grain above which at
  least ``ERODED_SHARE`` of the slice's bed grains moved: the depth of the eroded layer, which a
  lone grain nudged further down does not set;
- the front: on each side, the outermost slice whose deposit has risen ``FRONT`` diameters over
  the first frame (averaged over three slices); the runout from the column's edge, and the
  front's mean speed while it spreads (a line through the runout until 80 % of its final value);
- the flowing layer's speed: per slice, the mean downslope speed |v_y| of the grains moving
  faster than 1 % of sqrt(g d), where they fill at least ``BODY`` diameters of depth (the
  continuum's "body", layers thicker than 10 grains there, thinner here: the DEM's column is 14 d);
- the time to rest: the kinetic energy below 1e-4 of its peak (the continuum's criterion);
- the peak of the along-flow kinetic energy, per unit width and per side (the twin's half):
  the one speed measure that needs no choice of which grains flow;
- the deposit's slope: a straight line through the final h(y) over each flank where it stands
  between 20 and 80 % of its largest height above the bed, both flanks averaged.

Positions along the flow are periodic: displacements take the nearest image, and the column
sits at the middle of the length (``Scene.column_span``), spreading both ways.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

from dem.analysis.sampling import frozen_types
from dem.particles.frames import ParticleFrames
from dem.simulation.scene import SETTLED_PACKING

GRAVITY = 9.81
MOBILISED = 0.5           # d of displacement that makes a bed grain part of the flow
ERODED_SHARE = 0.5        # the share of a slice's bed grains above a depth that must have moved
FRONT = 1.0               # d above the bed that marks the front
BODY = 2.0                # d of flowing depth for a slice's speed to count
KINETIC_REST = 1e-4       # share of the peak kinetic energy below which the collapse is at rest
ALONG = 1


def _span(scene: dict) -> tuple[float, float, float, float]:
    """(y0, y1, z_cut, length) in m of the frames' scene's column (``Scene.column_span``)."""
    from dem.simulation.scene import Scene

    sc = Scene.from_dict(scene)
    if sc.column_span is None:
        raise ValueError("the frames' scene has no column (channel.column_length = 0): not a collapse")
    return (*sc.column_span, sc.length_m)


def flank_slope(position, rise, sides) -> dict | None:
    """The deposit's slope: per flank (each of ``sides``, a mask over ``position``) a straight line
    through the final surface where its ``rise`` above the bed lies between 20 and 80 % of the
    largest, the flanks' slopes averaged: {"slope_deg", "stderr_deg", "flanks"}, None where no
    flank has 3 such points. The one definition for the DEM deposit and its continuum twin's."""
    top = float(np.max(rise))
    slopes = []
    for side in sides:
        flank = side & (rise > 0.2 * top) & (rise < 0.8 * top)
        if flank.sum() >= 3:
            fit = stats.linregress(position[flank], rise[flank])
            slopes.append((abs(float(fit.slope)), float(fit.stderr)))
    if not slopes:
        return None
    s = float(np.mean([a for a, _ in slopes]))
    e = math.sqrt(sum(b ** 2 for _, b in slopes)) / len(slopes)
    return {"slope_deg": math.degrees(math.atan(s)), "stderr_deg": math.degrees(e / (1 + s * s)),
            "flanks": len(slopes)}


def collapse(frames: ParticleFrames, bin_width: float = 1.0) -> dict:
    """The collapse's erosion, front, speeds, time to rest and deposit (see the module docstring)."""
    scene = frames.scene or {}
    radius = np.asarray(frames.radius, dtype=float)
    types = np.asarray(frames.types)
    frozen = frozen_types(scene, types)
    free = ~np.isin(types, np.asarray(frozen)) if frozen else np.ones(types.size, bool)
    d = float((scene.get("particles") or {}).get("diameter") or 2.0 * np.mean(radius[free]))
    y0, y1, z_cut, length = _span(scene)
    width = float((scene.get("channel") or {}).get("width", 1.0)) * d
    across_periodic = not bool((scene.get("walls") or {}).get("side_walls", True))
    density = float((scene.get("particles") or {}).get("density", 1.0))
    volume = (4.0 / 3.0) * math.pi * radius[free] ** 3
    mass = density * volume
    n_bins = int(round(length / (bin_width * d)))
    edges = np.linspace(0.0, length, n_bins + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    area = width * (edges[1] - edges[0])
    still = 0.01 * math.sqrt(GRAVITY * d)

    times, heights, ke, ke_along, body_speed = [], [], [], [], []
    start = None
    moved = np.zeros(int(free.sum()))
    for frame in frames.iter_frames():
        pos, vel = frame.position[free], frame.velocity[free]
        y = np.mod(pos[:, ALONG], length)
        if start is None:
            start = pos.copy()
        dy = pos[:, ALONG] - start[:, ALONG]
        dy -= length * np.round(dy / length)           # the nearest periodic image
        dx = pos[:, 0] - start[:, 0]
        if across_periodic:
            dx -= width * np.round(dx / width)
        disp = np.sqrt(dy ** 2 + dx ** 2 + (pos[:, 2] - start[:, 2]) ** 2)
        moved = np.maximum(moved, disp)
        k = np.clip(np.searchsorted(edges, y, side="right") - 1, 0, n_bins - 1)
        heights.append(np.bincount(k, weights=volume, minlength=n_bins) / (SETTLED_PACKING * area))
        speed = np.linalg.norm(vel, axis=1)
        ke.append(0.5 * float(np.sum(mass * speed ** 2)))
        ke_along.append(0.5 * float(np.sum(mass * vel[:, ALONG] ** 2)))
        flowing = speed > still
        depth = np.bincount(k[flowing], weights=volume[flowing], minlength=n_bins) / (SETTLED_PACKING * area)
        mom = np.bincount(k[flowing], weights=mass[flowing] * np.abs(vel[flowing, ALONG]), minlength=n_bins)
        m_flow = np.bincount(k[flowing], weights=mass[flowing], minlength=n_bins)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where((depth >= BODY * d) & (m_flow > 0), mom / np.maximum(m_flow, 1e-300), 0.0)
        body_speed.append(float(u.max()))
        times.append(float(frame.time))
    times = np.asarray(times)
    heights = np.asarray(heights)
    ke = np.asarray(ke)
    t0 = float(times[0])

    # the bed: grains below the cut and outside the column at the first frame
    y_start = np.mod(start[:, ALONG], length)
    z_start = start[:, 2]
    bed = (z_start <= z_cut) & ((y_start < y0) | (y_start > y1))
    mob = bed & (moved > MOBILISED * d)
    kb = np.clip(np.searchsorted(edges, y_start, side="right") - 1, 0, n_bins - 1)
    erosion = np.zeros(n_bins)
    for b in np.unique(kb[mob]):
        # from the bed's top down, the deepest mobilised grain above which at least half the
        # slice's bed grains moved: the eroded layer, not a lone grain nudged deep down
        here = np.flatnonzero(bed & (kb == b))
        order = here[np.argsort(-z_start[here])]
        share = np.cumsum(mob[order]) / np.arange(1, order.size + 1)
        ok = np.flatnonzero((share >= ERODED_SHARE) & mob[order])
        if ok.size:
            erosion[b] = max(0.0, z_cut - (z_start[order[ok.max()]] - 0.5 * d))
    outside = (centres < y0) | (centres > y1)
    erosion[~outside] = 0.0

    # the bed's own deposit depth, from the slices far from the column in the first frame
    h_bed = float(np.median(heights[0][outside]))
    fronts = []
    for h in heights:
        # the rise over the first frame, over three slices (a 1 d slice holds a few grains: the
        # settled bed's own slices differ by a diameter from one to the next)
        rise = np.convolve(np.r_[h[-1:] - heights[0][-1:], h - heights[0], h[:1] - heights[0][:1]],
                           np.ones(3) / 3.0, mode="valid")
        raised = np.flatnonzero(rise > FRONT * d)
        left = raised[centres[raised] < y0]
        right = raised[centres[raised] > y1]
        run_left = y0 - centres[left.min()] if left.size else 0.0
        run_right = centres[right.max()] - y1 if right.size else 0.0
        fronts.append((max(run_left, 0.0), max(run_right, 0.0)))
    fronts = np.asarray(fronts)
    runout = fronts.mean(axis=1)
    # the front's speed while it spreads: a line through the runout until it reaches 80 % of its end
    spreading = np.flatnonzero(runout < 0.8 * runout[-1])
    front_speed = None
    if spreading.size >= 3:
        upto = int(spreading.max()) + 1
        front_speed = float(stats.linregress(times[:upto], runout[:upto]).slope)

    peak = float(ke.max())
    moving = np.flatnonzero(ke >= KINETIC_REST * peak)
    last = int(moving.max()) + 1 if moving.size else 0
    rest = float(times[last] - t0) if last < times.size else None

    mid = 0.5 * (y0 + y1)
    deposit = flank_slope(centres, heights[-1] - h_bed, (centres < mid, centres > mid))
    return {
        "diameter": d, "column": {"y0": y0, "y1": y1, "z_cut": z_cut, "length": length,
                                  "height_above_bed_d": float((heights[0][~outside].mean() - h_bed) / d)},
        "bed_depth_d": h_bed / d, "cut_at": t0,
        "erosion": {"largest_m": float(erosion.max()), "largest_d": float(erosion.max() / d),
                    "mobilised_bed_grains": int(mob.sum()), "bed_grains": int(bed.sum()),
                    "profile_d": (erosion / d).tolist(), "mobilised_over_d": MOBILISED},
        "runout": {"final_m": float(runout[-1]), "final_d": float(runout[-1] / d),
                   "sides_d": (fronts[-1] / d).tolist(), "front_speed_m_s": front_speed},
        "largest_body_speed_m_s": float(max(body_speed)), "body_depth_d": BODY,
        # the along-flow kinetic energy per unit width of one side (the continuum twin's half)
        "peak_kinetic_energy_along_J_per_m": float(max(ke_along)) / (2.0 * width),
        "kinetic_rest_after_s": rest, "deposit": deposit,
        "y_d": (centres / d).tolist(),
        "series": {"times": (times - t0).tolist(), "kinetic_energy_J": ke.tolist(), "runout_d": (runout / d).tolist(),
                   "body_speed_m_s": body_speed},
        "final_height_d": (heights[-1] / d).tolist(), "initial_height_d": (heights[0] / d).tolist(),
    }
