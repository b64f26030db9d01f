"""Rheology from DEM fields: kinetic-theory functions, the modulating function f0, mu(I).

Thesis 5.2 with the corrections of model-notes ("Rheology and f0"):

- g0(c) = (1 - c/C*)^(-2.5 C*) (1.1.16), the radial distribution at contact;
- with eta = (1 + e)/2 (e the particle restitution coefficient):
  f1 = c (1 + 4 c eta g0)       (the thesis prints eta_s: read eta_p)
  f2 = 5 sqrt(pi) / (96 eta (2 - eta)) (1 + 8/5 g0 c eta) (1/g0 + 8/5 c eta (3 eta - 2))
       + 8 / (5 sqrt(pi)) eta c^2 g0
  f4 = 25 sqrt(pi) / (16 eta (41 - 33 eta)) (1 + 12/5 g0 c eta) (1/g0 + 12/5 c eta^2 (4 eta - 3))
       + 4 / sqrt(pi) eta c^2 g0
  f5 = 12 / sqrt(pi) c^2 g0 (1 - e^2)
- collisional stresses tau_coll = rho_s f2 T^(1/2) d dv/dz, p_coll = rho_s f1 T;
- the totals tau and p are the DEM stress tensor (kinetic + contact, binned
  like c: p = sigma_zz, tau = -sigma_yz) when the run recorded per-particle
  stress; otherwise, as in uniform flow without walls, the weight above:
  tau(z) = rho_s g sin(theta) int_z^top c, p(z) = rho_s g cos(theta) int_z^top c
  (``stress_source`` says which; the profiles also hold the dimensionless
  inputs tau / (rho_s d^2 gamma_dot^2), p / (rho_s d^2 gamma_dot^2), T / (d gamma_dot)^2);
- f_o,tau = tau_coll / tau and f_o,p = p_coll / p (rho_s cancels), fitted with
  f_o(c) = (C* - c)^m / (gamma + (C* - c)^m) (5.2.16);
- with DEM stress (kinetic + contact): mu = tau / p against
  I = (dv/dz) d / sqrt(p / rho_s), fitted with
  mu(I) = mu_s + (mu_2 - mu_s) / (I_0 / I + 1).

Profiles are taken over the central columns of the section (``centre_fraction``
of the width), where the side walls matter least, and inside the flowing layer
away from the base and the free surface.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from dem.analysis.fields import FieldMap
from dem.analysis.measures import Coefficients


class RheologyError(ValueError):
    """Bad parameters for a rheology analysis."""


# --------------------------------------------------------------------------- kinetic theory


def g0(c, c_star=0.64):
    """Radial distribution function at contact, (1 - c/C*)^(-2.5 C*); inf for c >= C*."""
    c = np.asarray(c, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(c < c_star, (1.0 - c / c_star) ** (-2.5 * c_star), np.inf)
    return out


def _eta(e):
    if not (0.0 < e <= 1.0):
        raise RheologyError(f"restitution = {e!r}: allowed range (0, 1]")
    return 0.5 * (1.0 + e)


def f1(c, e, c_star=0.64):
    eta, g = _eta(e), g0(c, c_star)
    return c * (1.0 + 4.0 * c * eta * g)


def f2(c, e, c_star=0.64):
    eta, g = _eta(e), g0(c, c_star)
    sp = math.sqrt(math.pi)
    return (5.0 * sp / (96.0 * eta * (2.0 - eta)) * (1.0 + 1.6 * g * c * eta) * (1.0 / g + 1.6 * c * eta * (3.0 * eta - 2.0))
            + 8.0 / (5.0 * sp) * eta * c * c * g)


def f4(c, e, c_star=0.64):
    eta, g = _eta(e), g0(c, c_star)
    sp = math.sqrt(math.pi)
    return (25.0 * sp / (16.0 * eta * (41.0 - 33.0 * eta)) * (1.0 + 2.4 * g * c * eta)
            * (1.0 / g + 2.4 * c * eta * eta * (4.0 * eta - 3.0)) + 4.0 / sp * eta * c * c * g)


def f5(c, e, c_star=0.64):
    return 12.0 / math.sqrt(math.pi) * np.asarray(c, dtype=float) ** 2 * g0(c, c_star) * (1.0 - e * e)


def f0_model(c, m, gamma, c_star):
    """f_o(c) = (C* - c)^m / (gamma + (C* - c)^m), 0 for c >= C*."""
    x = np.clip(c_star - np.asarray(c, dtype=float), 0.0, None) ** m
    return x / (gamma + x)


def mu_model(I, mu_s, mu_2, I_0):
    return mu_s + (mu_2 - mu_s) / (I_0 / np.asarray(I, dtype=float) + 1.0)


# --------------------------------------------------------------------------- profiles


@dataclass(frozen=True)
class RheologySpec:
    c_star: float = 0.64  # random close packing of monodisperse spheres; the thesis reports C* near 0.61
    fit_c_star: bool = False
    centre_fraction: float = 1.0 / 3.0  # central part of the width used for the profiles
    exclude_base: float = 1.0  # diameters above the bed left out (base boundary layer)
    exclude_surface: float = 1.0  # diameters below the free surface left out
    min_c: float = 0.05
    gravity: float = 9.81

    def __post_init__(self):
        if not (0.3 < self.c_star < 0.75):
            raise RheologyError(f"c_star = {self.c_star!r}: allowed range (0.3, 0.75)")
        if not (0.0 < self.centre_fraction <= 1.0):
            raise RheologyError(f"centre_fraction = {self.centre_fraction!r}: allowed range (0, 1]")
        for name in ("exclude_base", "exclude_surface"):
            if getattr(self, name) < 0:
                raise RheologyError(f"{name} = {getattr(self, name)!r} diameters: must be >= 0")


def _centre_columns(nx, fraction):
    k = max(1, int(round(fraction * nx)))
    if (nx - k) % 2:
        k += 1
    k = min(k, nx)
    lo = (nx - k) // 2
    return slice(lo, lo + k)


def dem_stress(maps, cols):
    """(tau, p) profiles in Pa over the centre columns from the DEM stress maps (kinetic + contact,
    compression positive): p = sigma_zz, tau = -sigma_yz (the downslope shear on planes z = const);
    None when the maps hold no stress."""
    if "P_con_zz" not in maps:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = np.nanmean((maps["P_kin_zz"] + maps["P_con_zz"])[cols], axis=0)
        tau = -np.nanmean((maps["P_kin_yz"] + maps["P_con_yz"])[cols], axis=0)
    return tau, p


def _profile(c, v, T, z_edges, d, slope_rad, e, spec, z_lo, z_hi, cols, stress=None, rho=math.nan):
    """f_o,tau and f_o,p against c over the centre columns for one set of maps. With ``stress``
    (tau, p in Pa, from ``dem_stress``) and the grain density, the totals are the DEM's; else the
    weight of the column above."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # empty bins above the surface
        cc = np.nanmean(c[cols], axis=0)
        vc = np.nanmean(v[cols], axis=0)
        Tc = np.nanmean(T[cols], axis=0)
    zc = 0.5 * (z_edges[1:] + z_edges[:-1])
    dz = z_edges[1] - z_edges[0]
    dvdz = np.gradient(np.nan_to_num(vc), dz)
    cn = np.nan_to_num(cc)
    above = np.cumsum(cn[::-1])[::-1] * dz - 0.5 * cn * dz  # int_z^top c dz' at bin centres
    g = spec.gravity
    tau_w = g * math.sin(slope_rad) * above  # tau / rho_s
    p_w = g * math.cos(slope_rad) * above
    use_dem = stress is not None and math.isfinite(rho)
    tau_t, p_t = (stress[0] / rho, stress[1] / rho) if use_dem else (tau_w, p_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        fo_tau = f2(cc, e, spec.c_star) * np.sqrt(Tc) * d * dvdz / tau_t
        fo_p = f1(cc, e, spec.c_star) * Tc / p_t
        # the dimensionless inputs: stresses over rho_s d^2 gamma_dot^2 and T over d^2 gamma_dot^2
        scale = (d * dvdz) ** 2
        tau_star, p_star, T_star = tau_t / scale, p_t / scale, Tc / scale
    ok = (zc >= z_lo) & (zc <= z_hi) & np.isfinite(cc) & (cc > spec.min_c) & (cc < spec.c_star) & (above > 0)
    ok &= np.isfinite(tau_t) & np.isfinite(p_t) & (p_t > 0)
    return dict(z=zc, c=cc, v=vc, T=Tc, dvdz=dvdz, tau_weight=tau_w, p_weight=p_w, tau_total=tau_t, p_total=p_t,
                tau_star=tau_star, p_star=p_star, T_star=T_star, fo_tau=fo_tau, fo_p=fo_p, mask=ok,
                stress_source="dem" if use_dem else "weight")


def _fit(x, y, sy, model, p0, bounds, names):
    """Least squares with parameter errors; a dict saying converged or why not."""
    good = np.isfinite(x) & np.isfinite(y)
    x, y = x[good], y[good]
    sy = sy[good] if sy is not None else None
    n_par = len(p0)
    if x.size < n_par + 2:
        return {"converged": False, "reason": f"too few points ({x.size}) for {n_par} parameters", "n_points": int(x.size)}
    weighted = sy is not None and np.all(np.isfinite(sy)) and np.all(sy > 0)
    w = 1.0 / sy if weighted else np.ones_like(y)

    def resid(p):
        return (model(x, *p) - y) * w

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = optimize.least_squares(resid, p0, bounds=bounds, x_scale="jac", max_nfev=2000)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return {"converged": False, "reason": f"least squares failed: {exc}", "n_points": int(x.size)}
    if not res.success:
        return {"converged": False, "reason": f"least squares did not converge: {res.message}", "n_points": int(x.size)}
    J = res.jac
    dof = x.size - n_par
    chi2 = float(np.sum(res.fun ** 2))
    try:
        cov = np.linalg.inv(J.T @ J) * (chi2 / dof)
    except np.linalg.LinAlgError:
        return {"converged": False, "reason": "singular Jacobian: the parameters are not determined by the data",
                "n_points": int(x.size)}
    if not np.all(np.isfinite(cov)) or np.any(np.diag(cov) < 0):
        return {"converged": False, "reason": "parameter covariance is not finite", "n_points": int(x.size)}
    lo, hi = bounds
    at_bound = [names[k] for k in range(n_par) if np.isclose(res.x[k], lo[k], rtol=1e-6, atol=1e-12)
                or np.isclose(res.x[k], hi[k], rtol=1e-6, atol=1e-12)]
    if at_bound:
        return {"converged": False, "reason": f"parameter(s) {', '.join(at_bound)} stopped at their bounds",
                "n_points": int(x.size)}
    rel = [math.sqrt(cov[k, k]) / abs(res.x[k]) if res.x[k] != 0 else math.inf for k in range(n_par)]
    loose = [names[k] for k in range(n_par) if rel[k] > 1.0]
    if loose:
        return {"converged": False, "n_points": int(x.size),
                "reason": f"parameter(s) {', '.join(loose)} not determined by the data (standard error above 100 %)"}
    resid_raw = model(x, *res.x) - y
    params = {names[k]: {"value": float(res.x[k]), "stderr": float(math.sqrt(cov[k, k]))} for k in range(n_par)}
    return {"converged": True, "parameters": params, "n_points": int(x.size), "dof": int(dof),
            "rms_residual": float(np.sqrt(np.mean(resid_raw ** 2))),
            "reduced_chi2": chi2 / dof if weighted else None, "weighted": bool(weighted),
            "residuals": resid_raw.tolist(), "x": x.tolist(), "y": y.tolist()}


def fit_f0(c, fo, sigma=None, *, c_star=0.64, fit_c_star=False):
    """Fit f_o(c) = (C* - c)^m / (gamma + (C* - c)^m): m, gamma (and C* if asked)."""
    c = np.asarray(c, float)
    fo = np.asarray(fo, float)
    sig = None if sigma is None else np.asarray(sigma, float)
    if fit_c_star:
        cmax = float(np.nanmax(c)) if c.size else 0.5
        res = _fit(c, fo, sig, lambda x, m, g, cs: f0_model(x, m, g, cs), [2.0, 0.01, max(c_star, cmax + 0.01)],
                   ([0.01, 1e-10, cmax + 1e-4], [20.0, 1e3, 0.7405]), ["m", "gamma", "c_star"])
        return _say_why_out_of_range(res, c, fo, sig)
    res = _fit(c, fo, sig, lambda x, m, g: f0_model(x, m, g, c_star), [2.0, 0.01],
               ([0.01, 1e-10], [20.0, 1e3]), ["m", "gamma"])
    if res.get("converged"):
        res["parameters"]["c_star"] = {"value": c_star, "stderr": 0.0}
    return _say_why_out_of_range(res, c, fo, sig)


def _say_why_out_of_range(res: dict, c, fo, sig) -> dict:
    """A failed fit whose data leave the model's range 0 < f_o < 1 (beyond two standard errors)
    says so: the model cannot represent them, whatever the optimiser reports."""
    if res.get("converged"):
        return res
    se = np.zeros_like(fo) if sig is None else np.nan_to_num(sig)
    out = np.isfinite(fo) & ((fo - 2 * se > 1.0) | (fo + 2 * se <= 0.0))
    n = int(np.isfinite(fo).sum())
    if out.any():
        k = int(np.nanargmax(np.where(out, np.abs(fo - 0.5), -np.inf)))
        res = dict(res, reason=(
            f"{res.get('reason', 'not fitted')}; f_o lies outside the model's range (0, 1) at "
            f"{int(out.sum())} of {n} points (f_o = {fo[k]:.3g} at c = {c[k]:.3f}): the kinetic-theory "
            "stress exceeds the DEM's total there, which f_o = (C* - c)^m / (gamma + (C* - c)^m) "
            "cannot represent"), points_out_of_range=int(out.sum()))
    return res


def fit_mu_I(I, mu, sigma=None):
    """Fit mu(I) = mu_s + (mu_2 - mu_s) / (I_0 / I + 1)."""
    I = np.asarray(I, float)
    mu = np.asarray(mu, float)
    good = np.isfinite(I) & (I > 0) & np.isfinite(mu)
    sig = None if sigma is None else np.asarray(sigma, float)[good]
    lo_mu = float(np.nanmin(mu[good])) if good.any() else 0.3
    return _fit(I[good], mu[good], sig, mu_model, [max(lo_mu, 0.05), lo_mu + 0.3, 0.3],
                ([0.0, 0.0, 1e-6], [5.0, 10.0, 100.0]), ["mu_s", "mu_2", "I_0"])


def analyse(fm: FieldMap, co: Coefficients, spec: RheologySpec = RheologySpec()) -> dict:
    """f_o profiles and fits (and mu(I) when the FieldMap has stress) for one run."""
    geo = fm.geometry
    if not math.isfinite(geo.slope):
        return {"available": False, "reason": "the slope is unknown (no scene): the weight balance needs it"}
    if not math.isfinite(geo.restitution):
        return {"available": False, "reason": "the particle restitution is unknown (no scene)"}
    d = geo.diameter
    theta = math.radians(geo.slope)
    if "T" not in fm.fields:
        return {"available": False, "reason": "the FieldMap has no temperature"}
    cols = _centre_columns(fm.fields["c"].shape[0], spec.centre_fraction)
    zb = float(np.mean(np.asarray(co.profiles["z_bed"], float)[cols]))
    zs = float(np.mean(np.asarray(co.profiles["z_surface"], float)[cols]))
    z_lo, z_hi = zb + spec.exclude_base * d, zs - spec.exclude_surface * d
    if z_hi <= z_lo:
        return {"available": False, "reason": f"the flowing layer ({(zs - zb) / d:.2g} d) is too thin once "
                                              f"{spec.exclude_base:g} d and {spec.exclude_surface:g} d are left out"}
    rho = geo.density
    prof = _profile(fm.fields["c"], fm.fields["v"], fm.fields["T"], fm.z_edges, d, theta, geo.restitution, spec,
                    z_lo, z_hi, cols, dem_stress(fm.fields, cols), rho)
    nb = fm.blocks["c"].shape[0]
    blocks = [_profile(fm.blocks["c"][b], fm.blocks["v"][b], fm.blocks["T"][b], fm.z_edges, d, theta,
                       geo.restitution, spec, z_lo, z_hi, cols,
                       dem_stress({k: fm.blocks[k][b] for k in fm.blocks if k.startswith("P_")}, cols), rho)
              for b in range(nb)]
    m = prof["mask"]
    if not m.any():
        # a layer a few grains deep can leave no bin between the excluded base and surface bands
        # that holds flowing material below C*: there is no profile to report, not an empty one
        return {"available": False, "reason": f"no bin between {(z_lo - zb) / d:.2g} d and {(z_hi - zb) / d:.2g} d "
                                              f"above the bed holds flowing material (0 < c < {spec.c_star:g}; "
                                              f"the layer is {(zs - zb) / d:.2g} d deep)"}
    out = {"available": True, "centre_columns": [cols.start, cols.stop], "z_range": [z_lo, z_hi],
           "c_star_for_g0": spec.c_star, "restitution": geo.restitution, "stress_source": prof["stress_source"],
           "stress_note": ("f_o from the DEM stress tensor (kinetic + contact)" if prof["stress_source"] == "dem"
                           else "f_o from the weight of the column above (no stress recorded): in narrow channels "
                                "the side walls carry part of it")}
    profiles = {"z": prof["z"][m], "c": prof["c"][m], "T": prof["T"][m], "dvdz": prof["dvdz"][m],
                "tau_over_rho": prof["tau_total"][m], "p_over_rho": prof["p_total"][m],
                "tau_star": prof["tau_star"][m], "p_star": prof["p_star"][m], "T_star": prof["T_star"][m]}
    for key in ("fo_tau", "fo_p"):
        bl = np.array([b[key][m] for b in blocks])
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            se = np.nanstd(bl, axis=0, ddof=1) / math.sqrt(bl.shape[0])
        profiles[key] = prof[key][m]
        profiles[key + "_stderr"] = se
        out["fit_" + key] = fit_f0(prof["c"][m], prof[key][m], se, c_star=spec.c_star, fit_c_star=spec.fit_c_star)
    if "P_con_zz" in fm.fields and math.isfinite(geo.density):
        tau, p = dem_stress(fm.fields, cols)
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = tau / p
            I = np.abs(prof["dvdz"]) * d / np.sqrt(p / rho)
        mk = m & np.isfinite(mu) & (p > 0)
        profiles.update(p_dem=p[m], tau_dem=tau[m], p_weight=rho * prof["p_weight"][m],
                        tau_weight=rho * prof["tau_weight"][m], mu=mu[m], I=I[m])
        out["fit_mu_I"] = fit_mu_I(I[mk], mu[mk])
    else:
        out["fit_mu_I"] = {"converged": False, "reason": "the run recorded no per-particle stress"}
    out["profiles"] = profiles
    return out
