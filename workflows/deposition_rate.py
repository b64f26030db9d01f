"""The deposition law's rate v_d, and the friction of a decelerating layer, from DEM runs.

The continuum's deposition rate (continuum/models/granular_erosion.py) raises the static bed
under a moving layer on a plane at theta whose slope is below its dynamic friction at

    dz_s/dt = v_d (sin(theta_d) - sin(theta)),   sin(theta_d) = S(sin(phi)),

and the layer above keeps its velocity. A campaign of layers launched on a steep slope and
dropped at once to gentler ones (campaigns/deposition-rate.toml) measures, per slope
(dem/analysis/erosion_front.arrest):

- the rise of the interface below which the grains move at less than a share (10 %) of the
  surface velocity, while the layer flows: a front that buries the layer from below lifts it, a
  layer that slows in the shape of its profile does not (the interface at an absolute velocity
  threshold rises in both cases, and its exponent against the threshold is kept as a diagnostic);
- the layer's deceleration a, hence its friction mu_eff = tan(theta) + a / (g cos(theta)), the
  depth-averaged momentum balance of a uniform layer (no walls: the chute is periodic across).

The law is then fitted to the relative interface's rises as the erosion law is to its fronts
(``erosion_rate.fit_threshold_law``, sign -1: the rise grows as the slope falls): weighted least squares, Student t with n - 2 dof, Fieller's
interval for theta_d. The friction is the weighted mean of the slopes' mu_eff, with a Student-t
interval on n - 1 dof from their scatter (a friction that depends on the slope or on the layer's
speed shows as scatter beyond the errors: the reduced chi^2 says so);
phi = asin(mu_eff) is the model's friction angle that gives it (the model's surface at rest has
slope sin(phi)).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

from workflows.erosion_rate import LEVEL, fit_threshold_law, front_speed_error

GRAVITY = 9.81


def effective_friction(slope_deg: float, deceleration: float, stderr: float) -> dict:
    """mu_eff = tan(theta) + a / (g cos(theta)) of a uniform layer decelerating at a (m/s^2) on a
    plane at theta, and its standard error from a's."""
    th = math.radians(slope_deg)
    return {"value": math.tan(th) + deceleration / (GRAVITY * math.cos(th)),
            "stderr": stderr / (GRAVITY * math.cos(th))}


def mean_friction(values, errors) -> dict | None:
    """The weighted mean of the slopes' mu_eff, its error scaled by the reduced chi^2 (the errors'
    common scale is estimated from the scatter, as in the line fits), and a Student-t interval on
    n - 1 dof; phi = asin(mu) with its interval mapped through. None with fewer than 2 values."""
    y, s = np.asarray(values, dtype=float), np.asarray(errors, dtype=float)
    if y.size < 2:
        return None
    w = 1.0 / s ** 2
    mu = float(np.sum(w * y) / np.sum(w))
    dof = y.size - 1
    chi2 = float(np.sum(w * (y - mu) ** 2))
    red = chi2 / dof
    se = math.sqrt(red / np.sum(w))
    q = float(stats.t.ppf(0.5 + LEVEL / 2, dof))
    lo, hi = mu - q * se, mu + q * se

    def phi(m):
        return math.degrees(math.asin(m)) if -1.0 < m < 1.0 else None

    return {"value": mu, "stderr": se, "dof": dof, "interval": [lo, hi], "reduced_chi2": red,
            "phi_deg": {"value": phi(mu), "interval": [phi(lo), phi(hi)]},
            "surface_angle_deg": math.degrees(math.atan(mu))}


def drop_time(run: dict) -> float | None:
    """The moment a run's slope was lowered (s): the end of its settle, tilt and launch phases."""
    phases = run.get("phases") or {}
    if "launch" not in phases:
        return None
    return float(sum((phases.get(name) or {}).get("time", 0.0) for name in ("settle", "tilt", "launch")))


def deposition_rate_from_campaign(folder, fraction: float = 0.1, progress=print) -> dict:
    """Each finished job's arrest (its particles.h5, from the drop to its slope), the law's fit
    over the slopes where the rise of the relative interface (where u is ``fraction`` of the
    surface velocity) is resolved, and the friction of the decelerating layers. Jobs without
    frames are listed with the reason and left out."""
    from dem.analysis.erosion_front import arrest, velocity_profiles
    from dem.particles.frames import ParticleFrames
    from workflows.results import finished_frames

    jobs, left_out = [], {}
    for row, path, run in finished_frames(folder, "deposition-rate", left_out, progress):
        job = row["job"]
        slope = float(row["scene.channel.slope"])
        out = arrest(velocity_profiles(ParticleFrames.open(path)), drop_time(run), fraction=fraction)
        entry = {"job": job, "slope_deg": slope, "diameter": float(row["scene.particles.diameter"]), **out}
        dec = out["deceleration"]
        if dec.get("usable"):
            entry["friction"] = effective_friction(slope, dec["value"], dec["stderr"])
        rel = out["relative_interface"]
        if not rel.get("usable"):
            left_out[job] = rel["reason"]
        else:
            # the line's standard error and half the spread over the shares, in quadrature (as
            # the erosion front's over its thresholds)
            entry["rise"] = rel["rise"]
            entry["error"] = front_speed_error(rel["stderr"], rel["spread"])
        jobs.append(entry)
    rubbed = [j for j in jobs if "friction" in j]
    result = {"fraction": fraction, "jobs": jobs, "left_out": left_out,
              "friction": mean_friction([j["friction"]["value"] for j in rubbed],
                                        [j["friction"]["stderr"] for j in rubbed])}
    usable = [j for j in jobs if "rise" in j]
    if len({j["slope_deg"] for j in usable}) < 3:
        result["fit"] = None
        result["reason"] = (f"{len(usable)} resolved rise(s) at {len({j['slope_deg'] for j in usable})} "
                            "slope(s); the law needs 3 or more slopes")
        return result
    result["fit"] = fit_threshold_law([j["slope_deg"] for j in usable], [j["rise"] for j in usable],
                                      [j["error"] for j in usable], sign=-1.0,
                                      names=("deposition_speed", "sin_theta_d", "theta_d_deg", "phi_deg"),
                                      what="the deposition law needs rises")
    return result
