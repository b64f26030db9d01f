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


# -- the arrest of a decelerating layer (the deposition law's side) -------------------------------
#
# The continuum's deposition rate raises the static bed under a layer whose slope is below its
# dynamic friction, dz_s/dt = v_d (S(sin(phi)) - sin(theta)), and leaves the layer above at its
# velocity. A DEM layer dropped from a steep slope to a gentle one decelerates; whether it comes
# to rest from the base up at a rate, or slows over its whole depth and stops all at once, is what
# the frames say, while the layer flows (its mean velocity above AT_REST_SQRT_GD; after that
# only creep is left, which no front describes):
# - the interface at a share of the surface velocity (``relative_interface``, 5, 10 and 20 %) does
#   not move in a profile that keeps its shape as its scale falls, and rises with a front that
#   buries the layer from below: its rise is the deposition front's speed, the law's rate;
# - the interface at an absolute threshold (``interface_heights``) rises in both cases, but in a
#   profile that keeps its shape the rise is the threshold's: for a constant deceleration the
#   slices cross u_th at t(z) = t_a - u_th / (a f(z)), so the rise at a given height scales as
#   1 / u_th (exponent -1), while a front at its own speed gives the same rise at every threshold
#   (exponent 0); a layer that stops within a frame has no resolved rise at all;
# - the layer's deceleration a = -dU/dt gives its friction directly: on a plane at theta,
#   mu_eff = tan(theta) + a / (g cos(theta)) (the depth-averaged momentum balance), the number
#   the law's threshold angle stands for; a Coulomb layer stops at U0 / a.
ARREST_THRESHOLDS = (0.0025, 0.005, 0.01, 0.02, 0.04)   # in sqrt(g d): a factor 16, for the exponent
RELATIVE = 0.1                   # the relative interface: where u falls to this share of the surface velocity
RELATIVE_FRACTIONS = (0.05, 0.1, 0.2)   # its spread
DECELERATION_SPAN = (0.2, 0.8)   # the share of U's first value over which its decay is fitted
AT_REST_SQRT_GD = 0.01           # a band is at rest once it stays below this velocity, in sqrt(g d)


def layer_velocities(p: Profiles) -> tuple[np.ndarray, np.ndarray]:
    """(U, u_surface) per frame, m/s: the layer's grain-weighted mean downslope velocity, and the
    mean of its top two well-filled slices (the dilute slices above them are not the layer)."""
    n_frames = p.u.shape[0]
    mean = np.empty(n_frames)
    surf = np.empty(n_frames)
    for i in range(n_frames):
        c = p.count[i]
        filled = np.flatnonzero(c >= MIN_FILL * np.median(c[c > 0]))
        top = int(filled.max())
        u = np.nan_to_num(p.u[i])
        mean[i] = float(np.sum(u * c) / np.sum(c))
        top2 = slice(max(top - 1, 0), top + 1)
        surf[i] = float(np.sum(u[top2] * c[top2]) / max(np.sum(c[top2]), 1.0))
    return mean, surf


def relative_interface(p: Profiles, fraction: float = RELATIVE) -> np.ndarray:
    """Per frame, the height (m above the base top) where u falls to ``fraction`` of the surface
    velocity, scanning down from the surface: a height that a profile keeping its shape holds as
    its scale falls. NaN where the surface itself is not moving (below the smallest arrest
    threshold)."""
    _, surf = layer_velocities(p)
    still = ARREST_THRESHOLDS[0] * math.sqrt(GRAVITY * p.d)
    z = np.full(p.u.shape[0], np.nan)
    for i in range(p.u.shape[0]):
        if surf[i] <= still:
            continue
        one = Profiles(z=p.z, times=p.times[i:i + 1], u=p.u[i:i + 1], count=p.count[i:i + 1], d=p.d)
        z[i] = interface_heights(one, fraction * surf[i])[0][0]
    return z


def _line(t: np.ndarray, y: np.ndarray) -> dict:
    """A straight line through (t, y): slope, its standard error and Student-t interval (n - 2 dof)."""
    fit = stats.linregress(t, y)
    dof = t.size - 2
    q = float(stats.t.ppf(0.5 + LEVEL / 2, dof))
    return {"slope": float(fit.slope), "stderr": float(fit.stderr), "dof": dof,
            "interval95": [float(fit.slope - q * fit.stderr), float(fit.slope + q * fit.stderr)],
            "window": [float(t[0]), float(t[-1])]}


def threshold_exponent(thresholds, rises) -> dict | None:
    """k of rise = c u_th^k by least squares in logs, with a Student-t interval (n - 2 dof): about
    -1 for a layer that keeps its profile's shape as it slows, 0 for a front at its own speed.
    None with fewer than 3 positive rises."""
    pairs = [(th, r) for th, r in zip(thresholds, rises) if r is not None and r > 0]
    if len(pairs) < 3:
        return None
    x, y = np.log([a for a, _ in pairs]), np.log([b for _, b in pairs])
    line = _line(x, y)
    return {"value": line["slope"], "stderr": line["stderr"], "dof": line["dof"],
            "interval95": line["interval95"], "thresholds_sqrt_gd": [a for a, _ in pairs]}


def _last_moving(times, series, speed, t0):
    """The time after t0 from which ``series`` stays below ``speed`` (s after t0), or None."""
    moving = np.flatnonzero(series >= speed)
    last = int(moving.max()) + 1 if moving.size else 0
    return float(times[last] - t0) if last < times.size else None


def arrest(p: Profiles, onset: float | None = None, thresholds=ARREST_THRESHOLDS, margin: float = 2.0,
           fraction: float = RELATIVE) -> dict:
    """How a decelerating layer comes to rest (see the comment above ARREST_THRESHOLDS), from its
    frames while it flows: the rise of the relative interface at each of RELATIVE_FRACTIONS (m/s,
    > 0 going up; the main one at ``fraction``, with the spread), the rise of the interface at each
    absolute threshold (``front_speed``, its rate negated) and its exponent against the threshold,
    the layer's deceleration, the Coulomb arrest time U0 / a against the measured one, and the
    times its base band and its surface come to rest. ``onset``: the moment the slope was lowered
    (s), by default the first frame."""
    scale = math.sqrt(GRAVITY * p.d)
    t0 = float(p.times[0]) if onset is None else float(onset)
    mean, surf = layer_velocities(p)
    flowing = (mean > AT_REST_SQRT_GD * scale) & (p.times >= t0)
    _, surface = interface_heights(p, thresholds[0] * scale)
    out = {"onset": t0, "depth_d": float(np.median(surface) / p.d), "thresholds_sqrt_gd": list(thresholds),
           "flowing_frames": int(flowing.sum()),
           "flowing_until": float(p.times[flowing][-1] - t0) if flowing.any() else None}
    by = {}
    for th in thresholds:
        z_s, top = interface_heights(p, th * scale)
        r = front_speed(p.times[flowing], z_s[flowing], top[flowing], p.d, margin) if flowing.sum() else \
            {"usable": False, "reason": "the layer never flows in the frames"}
        if r.get("usable"):
            r = {**r, "rise": -r["rate"], "rise_interval95": sorted(-v for v in r["interval95"])}
        elif flowing.any():
            # (front_speed's reasons speak of a front going down from the surface)
            r = {k: v for k, v in r.items() if k not in ("crossed_by", "lower_bound")}
            r["reason"] = (f"the interface spent {r.get('frames', 0)} frames of the flow inside the layer (4 "
                           "needed): at this threshold the layer stops over its whole depth within a few "
                           "frames")
        by[f"{th:g}"] = {"threshold_m_per_s": th * scale, **r}
    out["by_threshold"] = by
    out["threshold_exponent"] = threshold_exponent(thresholds, [by[f"{th:g}"].get("rise") for th in thresholds])
    # the relative interface, while the layer flows (at rest the profile is the grains' creep,
    # not the layer's shape)
    rel = {}
    for share in sorted(set(RELATIVE_FRACTIONS) | {fraction}):
        z_rel = relative_interface(p, share)
        if share == fraction:
            z_main = z_rel            # kept for the series below
        ok = np.isfinite(z_rel) & flowing
        r = {"fraction": share, "frames": int(ok.sum())}
        if ok.sum() >= 4:
            line = _line(p.times[ok], z_rel[ok])
            r.update(usable=True, rise=line["slope"], stderr=line["stderr"], dof=line["dof"],
                     rise_interval95=line["interval95"], window=line["window"],
                     from_height_d=float(z_rel[ok][0] / p.d), to_height_d=float(z_rel[ok][-1] / p.d),
                     mean_height_d=float(np.mean(z_rel[ok]) / p.d))
        else:
            r.update(usable=False, reason=f"the layer flowed in {int(ok.sum())} frames (4 needed)")
        rel[f"{share:g}"] = r
    rises = [r["rise"] for r in rel.values() if r.get("usable")]
    main = rel[f"{fraction:g}"]
    out["relative_interface"] = {**main, "spread": float(max(rises) - min(rises)) if len(rises) > 1 else None,
                                 "by_fraction": rel}
    # the deceleration: U's decay between the shares DECELERATION_SPAN of its first value
    lo, hi = DECELERATION_SPAN
    u0 = float(mean[p.times >= t0][0]) if np.any(p.times >= t0) else float(mean[0])
    span = (mean > lo * u0) & (mean < hi * u0) & (p.times >= t0)
    dec = {"u_first": u0, "span_of_first": [lo, hi], "frames": int(span.sum())}
    if span.sum() >= 4 and u0 > 0:
        line = _line(p.times[span], mean[span])
        a = -line["slope"]
        dec.update(usable=True, value=a, stderr=line["stderr"], dof=line["dof"],
                   interval95=sorted(-v for v in line["interval95"]), window=line["window"], unit="m/s^2")
        if a > 0:
            # a constant deceleration stops the layer where the line through the span reaches zero
            intercept = float(np.mean(mean[span]) + a * np.mean(p.times[span]))
            dec["coulomb_arrest_after"] = intercept / a - t0
    else:
        dec.update(usable=False, reason=f"{int(span.sum())} frames with U between {lo:g} and {hi:g} of its "
                                        "first value (4 needed)")
    out["deceleration"] = dec
    still = AT_REST_SQRT_GD * scale
    out["layer_at_rest_after"] = _last_moving(p.times, mean, still, t0)
    out["base_band_at_rest_after"] = _last_moving(p.times, np.asarray(near_base_speed(p)) * scale, still, t0)
    out["surface_at_rest_after"] = _last_moving(p.times, surf, still, t0)
    out["series"] = {"times": p.times.tolist(), "mean_velocity": mean.tolist(), "surface_velocity": surf.tolist(),
                     "relative_interface_d": (z_main / p.d).tolist()}
    return out
