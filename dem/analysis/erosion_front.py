"""The static/flowing interface of a deep layer tilted above its start angle, frame by frame.

The continuum's erosion law (continuum/models/granular_erosion.py) moves the static bed down at
dz_s/dt = -v_e (sin(theta) - sin(theta_s)) under a layer on a plane at theta, theta_s being the
model's surface angle at rest (``along_surface(sin(phi_start))`` = sin(theta_s)). A DEM run
measures that rate directly: a layer settled flat and then tilted above its start angle starts
to move at its surface, and the moving layer grows into the resting grains below it. This module
follows the interface in the run's frames:

- per frame, the mean downslope velocity u(z) of the mobile grains in slices of ``bin_width``
  diameters above the top of the rough base (grain centres);
- the interface z_s(t): scanning down from the surface, the height where u first falls below
  ``threshold`` (linear between the two slices it lies between). Slices holding fewer than
  ``MIN_FILL`` of the layer's median slice count (the dilute surface) are not the layer;
- the front speed: a straight line through z_s(t) while the front is inside the layer, more
  than ``margin`` diameters below the surface and above the base, with a Student-t interval
  on its slope (dof n - 2). Frames are 0.01 s apart and the front's wander is correlated from
  frame to frame, so that interval understates the error; the spread over thresholds
  (``front_speeds``) is the other half of the uncertainty, and it is reported beside it.

The threshold is where "static" ends: creep below it counts as the bed. It is a multiple of
sqrt(g d) (``THRESHOLDS``: 0.5, 1 and 2 % of it); a front speed that moves with it by more than
its interval is reported as such, not averaged away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from dem.analysis.sampling import base_top, frozen_types
from dem.particles.frames import ParticleFrames

GRAVITY = 9.81
THRESHOLDS = (0.005, 0.01, 0.02)   # the interface's velocity, in sqrt(g d)
MIN_FILL = 0.5                     # a slice belongs to the layer if it holds this share of the median count
LEVEL = 0.95
ALONG = 1   # the downslope axis of dem.simulation's frame (x across the channel, y along it, z normal to the base)


@dataclass(frozen=True)
class Profiles:
    """u(z, t) of a run: slice centres z (m above the base top), frame times (s), the slices'
    mean downslope velocity u (frames x slices, m/s, NaN where a slice is empty) and grain
    counts."""

    z: np.ndarray
    times: np.ndarray
    u: np.ndarray
    count: np.ndarray
    d: float


def velocity_profiles(frames: ParticleFrames, bin_width: float = 0.5) -> Profiles:
    """The mean downslope velocity of the mobile grains in slices ``bin_width`` diameters thick,
    per frame, above the top of the frozen base (the bottom of the box without one)."""
    scene = frames.scene or {}
    radius = np.asarray(frames.radius, dtype=float)
    frozen = frozen_types(scene, np.asarray(frames.types))
    mobile = ~np.isin(frames.types, np.asarray(frozen)) if frozen else np.ones(frames.n_particles, bool)
    d = float(((scene.get("particles") or {}).get("diameter")) or 2.0 * np.mean(radius[mobile]))
    idx = np.arange(frames.n_frames)
    floor = base_top(frames, idx, frozen, radius)
    if floor is None:
        floor = float(frames.box[2, 0]) if frames.box is not None else 0.0
    width = bin_width * d
    rows_u, rows_n, top = [], [], 0
    for frame in frames.iter_frames():
        z = frame.position[mobile, 2] - floor
        k = np.floor(np.maximum(z, 0.0) / width).astype(np.int64)
        top = max(top, int(k.max()) + 1)
        rows_n.append(np.bincount(k, minlength=top))
        rows_u.append(np.bincount(k, weights=frame.velocity[mobile, ALONG], minlength=top))
    count = np.zeros((len(rows_n), top))
    mom = np.zeros((len(rows_n), top))
    for i, (n, m) in enumerate(zip(rows_n, rows_u)):
        count[i, :n.size] = n
        mom[i, :m.size] = m
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(count > 0, mom / np.maximum(count, 1), np.nan)
    return Profiles(z=(np.arange(top) + 0.5) * width, times=np.asarray(frames.times, dtype=float),
                    u=u, count=count, d=d)


def interface_heights(p: Profiles, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(z_s, surface) per frame, m above the base top: z_s where u first falls below
    ``threshold`` scanning down from the surface (the surface itself where the top slice is below
    it: nothing moves; 0 where no slice of the layer is: the whole layer moves), and the surface as
    the top of the highest slice that belongs to the layer."""
    n_frames = p.u.shape[0]
    z_s = np.empty(n_frames)
    surface = np.empty(n_frames)
    half = 0.5 * (p.z[1] - p.z[0]) if p.z.size > 1 else 0.5 * p.d
    for i in range(n_frames):
        # the layer runs from its lowest to its highest well-filled slice; inside it every slice
        # counts (a flat base layers the grains, so slices there alternate between full and thin)
        c = p.count[i]
        filled = np.flatnonzero(c >= MIN_FILL * np.median(c[c > 0]))
        bottom, top = int(filled.min()), int(filled.max())
        surface[i] = p.z[top] + half
        u = p.u[i]
        k = top
        while k >= bottom and u[k] >= threshold:
            k -= 1
        if k == top:
            z_s[i] = surface[i]
        elif k < bottom:
            z_s[i] = 0.0
        else:
            # u(z) crosses the threshold between slice k (below it) and k + 1 (at or above it)
            z_s[i] = p.z[k] + (threshold - u[k]) / (u[k + 1] - u[k]) * (p.z[k + 1] - p.z[k])
    return z_s, surface


def front_speed(times: np.ndarray, z_s: np.ndarray, surface: np.ndarray, d: float, margin: float = 2.0,
                onset: float | None = None) -> dict:
    """The interface's descent rate (m/s, > 0 going down) from a straight line through z_s(t)
    over the frames where it lies more than ``margin`` diameters below the surface and above
    the base; a Student-t interval on the slope (n - 2 dof). ``usable`` False with a reason where
    fewer than 4 frames qualify. A front that has crossed the layer by the first frame (the
    whole depth already moving) gives only a lower bound: the depth over the time since
    ``onset`` (the start of the tilt, s), where that is known. (A sudden tilt's elastic transient
    moves a stable layer's whole depth too: workflows.erosion_rate tells failure from it against
    a control layer.)"""
    inside = (z_s > margin * d) & (z_s < surface - margin * d)
    n = int(inside.sum())
    out = {"frames": n, "margin_d": margin}
    if n < 4:
        if z_s[0] <= margin * d:
            out.update(usable=False, crossed_by=float(times[0]),
                       reason=(f"the whole layer moved already at the first frame ({times[0]:.4g} s): the "
                               "front crossed it before the frames began"))
            if onset is not None and times[0] > onset:
                out["lower_bound"] = float((surface[0] - margin * d) / (times[0] - onset))
            return out
        moving = bool(np.any(z_s < surface - 0.5 * d))
        return {**out, "usable": False,
                "reason": (f"the interface spent {n} frames inside the layer (4 needed): "
                           + ("it crossed the layer faster than the frames resolve"
                              if moving else "it never left the surface (the layer did not start)"))}
    t, z = times[inside], z_s[inside]
    fit = stats.linregress(t, z)
    dof = n - 2
    q = float(stats.t.ppf(0.5 + LEVEL / 2, dof))
    resid = z - (fit.intercept + fit.slope * t)
    return {**out, "usable": True, "rate": float(-fit.slope), "stderr": float(fit.stderr), "dof": dof,
            "interval95": [float(-fit.slope - q * fit.stderr), float(-fit.slope + q * fit.stderr)],
            "window": [float(t[0]), float(t[-1])], "from_height_d": float(z[0] / d),
            "to_height_d": float(z[-1] / d), "residual_std_d": float(np.std(resid, ddof=2) / d)}


def near_base_speed(p: Profiles, low: float = 1.0, high: float = 3.0) -> list[float]:
    """The mean downslope velocity of the grains ``low`` to ``high`` diameters above the base,
    per frame, in sqrt(g d): whether the bottom of the layer keeps accelerating (it fails) or
    comes back to rest (an elastic transient of the tilt, which every slope shows in its first
    milliseconds)."""
    band = (p.z >= low * p.d) & (p.z <= high * p.d)
    with np.errstate(invalid="ignore"):
        u = np.nansum(p.u[:, band] * p.count[:, band], axis=1) / np.maximum(p.count[:, band].sum(axis=1), 1)
    return (u / math.sqrt(GRAVITY * p.d)).tolist()


def front_speeds(p: Profiles, thresholds=THRESHOLDS, margin: float = 2.0, onset: float | None = None) -> dict:
    """``front_speed`` at each threshold (in sqrt(g d)), the threshold spread of the rates, and
    the near-base velocity at the first and last frames (``near_base_speed``)."""
    scale = math.sqrt(GRAVITY * p.d)
    runs = {}
    for th in thresholds:
        z_s, surface = interface_heights(p, th * scale)
        runs[f"{th:g}"] = {"threshold_m_per_s": th * scale,
                           **front_speed(p.times, z_s, surface, p.d, margin, onset),
                           "depth_d": float(np.median(surface) / p.d)}
    rates = [r["rate"] for r in runs.values() if r.get("usable")]
    spread = float(max(rates) - min(rates)) if len(rates) > 1 else None
    base = near_base_speed(p)
    return {"thresholds_sqrt_gd": list(thresholds), "by_threshold": runs, "threshold_spread": spread,
            "near_base_speed_sqrt_gd": {"first": base[0], "last": base[-1], "times": [float(p.times[0]),
                                                                                     float(p.times[-1])],
                                        "series": base, "frame_times": p.times.tolist()}}
