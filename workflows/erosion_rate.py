"""The erosion law's rate v_e and its threshold angle from DEM runs of tilted deep layers.

The continuum's erosion law (continuum/models/granular_erosion.py) moves the static bed of a
layer on a plane at theta down at

    dz_s/dt = -v_e (sin(theta) - sin(theta_s)),   sin(theta_s) = S(sin(phi_start)),

S(s) = s / sqrt(1 + s^2) (gravity along a surface of slope s), so theta_s = atan(sin(phi_start)) is
the model's surface angle at rest. A campaign of layers settled flat and tilted to several slopes
above that angle (campaigns/erosion-rate.toml) measures the front's descent rate at each slope
(dem/analysis/erosion_front.py), and the law is a straight line in sin(theta):

    rate = a + b sin(theta),   v_e = b,   sin(theta_s) = -a / b.

Fit: least squares weighted by each rate's error (its line's standard error and half its spread
over the interface thresholds, in quadrature), the covariance scaled by the reduced chi^2, and
intervals at the Student-t level with n - 2 degrees of freedom: for v_e the slope's; for
sin(theta_s), the line's zero, Fieller's interval (the set of x where the line's value is within
t standard errors of 0, exact for a straight line with normal errors; unbounded when the slope
itself is not significant, and then reported as such). phi_start = asin(tan(theta_s)) and
theta_s follow through the monotone maps. Coverage on synthetic scans: tests/workflows/
test_erosion_rate.py.

Where no front can be followed. A sudden tilt moves every layer over its whole depth for a few
milliseconds (an elastic transient), so a velocity threshold alone cannot tell a failing bed from a
stable one. A job whose near-base grains come back to rest is the campaign's control (below the
start angle); a job whose near-base grains part from the control's and keep accelerating has
failed down to its base, and the time from the start of the tilt to that parting bounds the
failure front's speed from below (``_failure_against_controls``); ``erosion_speed_bound`` turns that
into the bound on v_e for a given phi_start. (The DEM's answer on uniform slopes: such bounds only,
docs/granular-model.md "What the DEM says about v_e".)
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

LEVEL = 0.95


def _fieller(a, b, caa, cab, cbb, q):
    """The set of x with |a + b x| <= q sqrt(caa + 2 cab x + cbb x^2) (Fieller): [lo, hi], or
    None where it is not a bounded interval (the slope b is within q standard errors of 0)."""
    # (b^2 - q^2 cbb) x^2 + 2 (a b - q^2 cab) x + (a^2 - q^2 caa) <= 0
    qa = b * b - q * q * cbb
    qb = 2.0 * (a * b - q * q * cab)
    qc = a * a - q * q * caa
    disc = qb * qb - 4.0 * qa * qc
    if qa <= 0.0 or disc < 0.0:
        return None
    r = math.sqrt(disc)
    return sorted(((-qb - r) / (2.0 * qa), (-qb + r) / (2.0 * qa)))


def fit_erosion_law(slopes_deg: Sequence[float], rates: Sequence[float], errors: Sequence[float]) -> dict:
    """v_e (m/s) and the threshold angle theta_s of rate = v_e (sin(theta) - sin(theta_s)) from the
    front speeds (m/s) at each slope, with their errors (m/s). At least 3 slopes."""
    return fit_threshold_law(slopes_deg, rates, errors, sign=1.0,
                             names=("erosion_speed", "sin_theta_s", "theta_s_deg", "phi_start_deg"),
                             what="the erosion law needs front speeds")


def fit_threshold_law(slopes_deg: Sequence[float], rates: Sequence[float], errors: Sequence[float], *,
                      sign: float, names: tuple[str, str, str, str], what: str) -> dict:
    """The law rate = v sign (sin(theta) - sin(theta_c)) fitted to rates (m/s) at slopes: the
    erosion law with sign +1 (faster on steeper slopes), the deposition law with sign -1. ``names``
    label v, sin(theta_c), theta_c and the model's friction angle phi with S(sin(phi)) =
    sin(theta_c); ``what`` opens the error for fewer than 3 slopes."""
    theta = np.radians(np.asarray(slopes_deg, dtype=float))
    y = sign * np.asarray(rates, dtype=float)
    sig = np.asarray(errors, dtype=float)
    n = y.size
    if n < 3:
        raise ValueError(f"{what} at 3 or more slopes; got {n}")
    if not np.all(sig > 0):
        raise ValueError(f"each rate needs an error > 0 m/s; got {sig.tolist()}")
    x = np.sin(theta)
    w = 1.0 / sig ** 2
    design = np.column_stack([np.ones(n), x])
    normal = design.T @ (w[:, None] * design)
    cov = np.linalg.inv(normal)
    a, b = cov @ (design.T @ (w * y))
    resid = y - (a + b * x)
    dof = n - 2
    chi2 = float(np.sum(w * resid ** 2))
    red = chi2 / dof if dof > 0 else float("nan")
    cov = cov * red
    q = float(stats.t.ppf(0.5 + LEVEL / 2, dof))
    se_b = math.sqrt(cov[1, 1])
    sin_s = -a / b if b != 0 else float("nan")
    fieller = _fieller(a, b, cov[0, 0], cov[0, 1], cov[1, 1], q)

    def angles(s):
        """(theta_c, phi) in deg of sin(theta_c) = s; None outside (-1, 1) or where the model's
        phi would need sin(phi) = tan(theta_c) > 1."""
        if not -1.0 < s < 1.0:
            return None, None
        th = math.asin(s)
        mu = math.tan(th)
        return math.degrees(th), (math.degrees(math.asin(mu)) if -1.0 < mu < 1.0 else None)

    speed, sin_c, theta_c, phi = names
    th_s, phi_s = angles(sin_s)
    out = {
        "level": LEVEL, "dof": dof, "t_quantile": q, "chi2": chi2, "reduced_chi2": red,
        "slopes_deg": [float(v) for v in slopes_deg], "rates": (sign * y).tolist(), "errors": sig.tolist(),
        "residuals": (sign * resid).tolist(),
        "line": {"intercept": float(a), "slope": float(b), "covariance": cov.tolist(), "sign": sign},
        speed: {"value": float(b), "stderr": se_b, "interval": [float(b - q * se_b), float(b + q * se_b)],
                "unit": "m/s"},
        sin_c: {"value": float(sin_s), "interval": fieller},
        theta_c: {"value": th_s},
        phi: {"value": phi_s},
    }
    if fieller is None:
        reason = (f"the slope {speed} = {b:.3g} m/s is within {q:.2f} standard errors ({se_b:.3g}) of 0: "
                  "the rates do not determine where they vanish")
        for key in (sin_c, theta_c, phi):
            out[key]["reason"] = reason
            out[key].setdefault("interval", None)
    else:
        lo, hi = (angles(v) for v in fieller)
        out[theta_c]["interval"] = [lo[0], hi[0]]
        out[phi]["interval"] = [lo[1], hi[1]]
    return out


def front_speed_error(stderr: float, threshold_spread: float | None) -> float:
    """A run's front-speed error (m/s): the line's standard error and half the spread of the rate
    over the interface thresholds, in quadrature (dem/analysis/erosion_front.py says why both)."""
    return math.hypot(stderr, 0.5 * (threshold_spread or 0.0))


def erosion_rate_from_campaign(folder, threshold: float = 0.01, progress=print) -> dict:
    """The front speed of each finished job of a campaign folder (its particles.h5, at the
    interface threshold ``threshold`` x sqrt(g d) and the spread over the others), and the law's
    fit over the slopes. Jobs without frames, or whose front never crossed the layer inside the
    frames, are listed with the reason and left out."""
    from dem.analysis.erosion_front import THRESHOLDS, front_speeds, velocity_profiles
    from dem.particles.frames import ParticleFrames
    from workflows.results import finished_frames

    thresholds = tuple(sorted(set(THRESHOLDS) | {threshold}))
    key = f"{threshold:g}"
    jobs, left_out = [], {}
    for row, path, run in finished_frames(folder, "erosion-rate", left_out, progress):
        job = row["job"]
        # the tilt starts where the settling ends (the run's phases: settle, tilt, flow, sample)
        onset = ((run.get("phases") or {}).get("settle") or {}).get("time")
        fronts = front_speeds(velocity_profiles(ParticleFrames.open(path)), thresholds, onset=onset)
        r = fronts["by_threshold"][key]
        entry = {"job": job, "slope_deg": float(row["scene.channel.slope"]),
                 "diameter": float(row["scene.particles.diameter"]), "tilt_start": onset,
                 "depth_d": r["depth_d"], **fronts}
        if not r.get("usable"):
            left_out[job] = r["reason"]
        elif r["rate"] <= 0.0:
            # the layer comes to rest from the base up (below its start angle): an arrest front
            entry["arrest_rate"] = -r["rate"]
            left_out[job] = (f"the interface rises at {-r['rate']:.3g} m/s: the layer comes to rest from the "
                             "base up (an arrest, not erosion)")
        else:
            entry["rate"] = r["rate"]
            entry["error"] = front_speed_error(r["stderr"], fronts["threshold_spread"])
        jobs.append(entry)
    _failure_against_controls(jobs)
    usable = [j for j in jobs if "rate" in j]
    bounds = [j["base_failed"]["front_speed_lower_bound"] for j in jobs if "base_failed" in j]
    out = {"threshold_sqrt_gd": threshold, "jobs": jobs, "left_out": left_out,
           # layers that failed down to their base before a front could be seen: only "faster than"
           # is measured (the least of them: a bound that holds for every slope)
           "front_speed_lower_bound": min(bounds) if bounds else None}
    if len({j["slope_deg"] for j in usable}) < 3:
        out["fit"] = None
        out["reason"] = (f"{len(usable)} usable front speed(s) at {len({j['slope_deg'] for j in usable})} "
                         "slope(s); the law needs 3 or more slopes")
        return out
    out["fit"] = fit_erosion_law([j["slope_deg"] for j in usable], [j["rate"] for j in usable],
                                 [j["error"] for j in usable])
    return out


# the grains near the base of a control layer (below its start angle) are back at rest when their
# velocity falls below this share of its largest value; a failing layer's base keeps accelerating
AT_REST = 0.1
BAND_TOP_D = 3.0   # the near-base band's top, diameters above the base (erosion_front.near_base_speed)
# a layer's base band has failed once it moves this many times faster than the control's at the
# same moment (and faster than at the first frame): the tilt's elastic transient moves both alike
FAILED = 1.5


def _failure_against_controls(jobs: list) -> None:
    """Add to each job whose near-base grains keep accelerating the moment they part from a
    control's (a job of the campaign whose near-base grains come back to rest: below the start
    angle, the tilt's elastic transient only), and the lower bound on the failure front's speed
    that gives: the depth above the band over the time since the tilt began. A top-down front at a
    finite rate would leave the base band at rest, like the control's, until it arrived."""
    def band(job):
        b = job["near_base_speed_sqrt_gd"]
        return np.asarray(b["frame_times"]), np.asarray(b["series"])

    controls = []
    for job in jobs:
        _, u = band(job)
        if u.size and np.max(u) > 0 and u[-1] < AT_REST * np.max(u):
            job["base_comes_to_rest"] = True
            controls.append(job)
    if not controls:
        return
    ref = max(controls, key=lambda c: c["slope_deg"])     # the steepest layer that came to rest
    tc, uc = band(ref)
    for job in jobs:
        t, u = band(job)
        onset = job["tilt_start"]
        if job.get("base_comes_to_rest") or not u.size or not u[-1] > u[0] or onset is None:
            continue
        parted = np.flatnonzero((u > FAILED * np.interp(t, tc, uc)) & (u > u[0]) & (t > onset))
        if not parted.size:
            continue
        t_fail = float(t[parted[0]])
        above = job["depth_d"] - BAND_TOP_D
        job["base_failed"] = {"control": ref["job"], "control_slope_deg": ref["slope_deg"], "time": t_fail,
                              "after_tilt_start": t_fail - onset, "depth_above_band_d": above,
                              "front_speed_lower_bound": above * job["diameter"] / (t_fail - onset)}


def erosion_speed_bound(front_speed: float, slope_deg: float, phi_start_deg: float) -> float | None:
    """The erosion_speed v_e the law needs for a front at least ``front_speed`` fast on a slope,
    with the case's phi_start: front_speed / (sin(theta) - S(sin(phi_start))); None where the
    slope is not above the law's threshold (the law would not erode there at all)."""
    mu = math.sin(math.radians(phi_start_deg))
    excess = math.sin(math.radians(slope_deg)) - mu / math.sqrt(1.0 + mu * mu)
    return front_speed / excess if excess > 0 else None
