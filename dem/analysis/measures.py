"""Measures of one uniform-flow run from its FieldMap (thesis 3.1.1, 3.1.2; model-notes "Measures").

Definitions (x across the width, z normal to the bed, v downstream):

- free surface z_s(x): where the time-averaged volume fraction of column x,
  linearly interpolated between bin centres, falls through
  ``surface_fraction`` times that column's largest c (half the maximum by
  default; a relative level, so the geometrically thinner wall column is
  treated like the others);
- bed z_b(x): scanning down from the free surface, where v falls through
  ``velocity_threshold`` (0.1 % by default, as in the thesis) times the
  largest free-surface velocity of the section; the base plane if it never
  does (a smooth base with slip);
- h(x) = z_s - z_b; h_wall is the mean over the two columns touching the
  side walls, h_mean the mean over the width (3.1.7);
- over the flowing section A = int h dx: U = (1/A) int v dA, C = (1/A) int c dA;
  U_wall, C_wall the depth averages over the wall columns' flowing depth;
- r_h = h_mean / h_wall, r_U = U / U_wall, r_C = C / C_wall;
- shape factors, dimensionless: alpha_cu = <c v> / (C U), beta_cu =
  <c v^2> / (C U^2), <.> the average over the flowing section (the depth
  form of model-notes applied to the section; ``alpha_cu_centre`` and
  ``beta_cu_centre`` are the depth forms of the centre column);
- Fr = U / sqrt(g h_mean), d_over_h = d / h_mean;
- wall-influence lengths L_v and L_c: the distance from the wall of the
  first column from which every column up to the centre matches the centre
  column's profile within ``plateau_tolerance`` (max over the centre's
  flowing depth of |f - f_centre| / max |f_centre|, both walls averaged). If
  the columns that match span less than ``min_plateau`` diameters the
  channel is "too narrow for a centre plateau" and no length is given.

Every number carries a standard error from the FieldMap's blocks (the
coefficient computed block by block, the spread over sqrt(n_blocks)), and
``stderr_vs_time`` lists how that error falls as more blocks (more sampled
simulated time) are used.
"""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from dem.analysis.fields import FieldMap
from dem.analysis.wall_layer import PLATEAU, fit_wall_layer, wall_value
from granflow_io import write_text

FORMAT = "granflow.coefficients/1"
PLATEAU_VERDICT = "too narrow for a centre plateau"


class MeasureError(ValueError):
    """Fields from which a measure cannot be taken (no flow, bins too short, ...)."""


class NoFlowError(MeasureError):
    """No flowing particles in the section."""


@dataclass(frozen=True)
class MeasureSpec:
    velocity_threshold: float = 1e-3  # bed: fraction of the largest free-surface velocity
    surface_fraction: float = 0.5  # free surface: fraction of the column's largest c
    plateau_tolerance: float = 0.05  # relative deviation allowed from the centre profile
    min_plateau: float = 2.0  # diameters: narrowest centre plateau that counts as one
    gravity: float = 9.81  # m/s^2
    min_velocity: float = 1e-6  # m/s: below this the section does not flow

    def __post_init__(self):
        checks = (("velocity_threshold", 0.0, 0.5), ("surface_fraction", 0.01, 0.99),
                  ("plateau_tolerance", 1e-4, 1.0), ("min_plateau", 0.0, 1e6), ("gravity", 1e-6, 1e3),
                  ("min_velocity", 0.0, 1e3))
        for name, lo, hi in checks:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi) or (name == "velocity_threshold" and v <= 0):
                raise MeasureError(f"{name} = {v!r}: allowed range ({lo:g}, {hi:g}]" if name == "velocity_threshold"
                                   else f"{name} = {v!r}: allowed range [{lo:g}, {hi:g}]")


# --------------------------------------------------------------------------- column geometry


def _crossing_down(values, zc, level, k_start):
    """Scanning down from bin k_start, the z where ``values`` first falls below ``level``
    (linear between centres); None if it never does."""
    for k in range(k_start, -1, -1):
        val = values[k]
        if not (val >= level):  # NaN (empty bin) counts as below
            if k == k_start:
                return zc[k]
            upper = values[k + 1]
            val = 0.0 if not math.isfinite(val) else val
            frac = (upper - level) / (upper - val) if upper != val else 0.0
            return zc[k + 1] - frac * (zc[k + 1] - zc[k])
    return None


def surface_elevation(c_col, zc, fraction):
    """Free surface of one column: where c falls through fraction * max(c), from the top down."""
    cmax = np.nanmax(c_col) if np.any(np.isfinite(c_col)) else 0.0
    if not cmax > 0:
        return math.nan
    level = fraction * cmax
    above = np.nonzero(c_col >= level)[0]
    k = int(above[-1])
    if k == c_col.size - 1:
        raise MeasureError("the free surface reaches the top bin: raise z_top so the bins cover the flow")
    frac = (c_col[k] - level) / (c_col[k] - c_col[k + 1])
    return float(zc[k] + frac * (zc[k + 1] - zc[k]))


def _depth_integral(f_col, z_edges, z_lo, z_hi):
    """Integral over [z_lo, z_hi] of a piecewise-constant bin profile (NaN bins count as 0)."""
    lo = np.clip(z_edges[:-1], z_lo, z_hi)
    hi = np.clip(z_edges[1:], z_lo, z_hi)
    return float(np.sum(np.nan_to_num(f_col) * (hi - lo)))


def _smooth_across(c, dx, d):
    """c averaged over about one diameter across the width (bins narrower than d only), so the free
    surface of a column does not depend on the bin width through the layering at a flat wall."""
    k = int(round(d / dx))
    if k <= 1:
        return c
    nx = c.shape[0]
    out = np.empty_like(c)
    for i in range(nx):
        lo = min(max(i - k // 2, 0), nx - k)
        out[i] = np.mean(c[lo:lo + k], axis=0)
    return out


def _section(c, v, z_edges, dx, spec, z_base, d):
    """Free surface, bed, depth and section integrals for one (c, v) map pair."""
    nx, nz = c.shape
    zc = 0.5 * (z_edges[1:] + z_edges[:-1])
    cs = _smooth_across(c, dx, d)
    zs = np.array([surface_elevation(cs[i], zc, spec.surface_fraction) for i in range(nx)])
    if np.any(~np.isfinite(zs)):
        raise NoFlowError("a column of the section holds no particles")
    ks = [min(int(np.searchsorted(zc, zs[i])) - 1, nz - 1) for i in range(nx)]
    ks = [max(k, 0) for k in ks]
    # Free-surface velocity: that of the bin holding the surface (or the nearest filled one below).
    v_surface = np.empty(nx)
    for i in range(nx):
        k = ks[i]
        while k > 0 and not math.isfinite(v[i, k]):
            k -= 1
        v_surface[i] = v[i, k] if math.isfinite(v[i, k]) else 0.0
    v_ref = float(np.max(v_surface))
    if not v_ref > spec.min_velocity:
        raise NoFlowError(f"no flowing particles: the largest free-surface velocity is {v_ref:.3g} m/s "
                          f"(needs > {spec.min_velocity:g} m/s)")
    level = spec.velocity_threshold * v_ref
    zb = np.empty(nx)
    for i in range(nx):
        crossing = _crossing_down(v[i], zc, level, ks[i])
        zb[i] = z_base if crossing is None else max(crossing, z_base)
    h = zs - zb
    return zs, zb, h, v_surface, v_ref


def _coefficients(c, v, z_edges, dx, d, spec, side_walls, c3d_wall=None, z_base=0.0, wall_layer=None):
    """All scalar coefficients (and profiles) for one map pair; pure function of arrays."""
    nx, nz = c.shape
    zs, zb, h, v_surface, v_ref = _section(c, v, z_edges, dx, spec, z_base, d)
    if np.any(h <= 0):
        raise MeasureError("the flowing layer has zero depth in some column (the bed reaches the free surface)")
    cv = c * np.nan_to_num(v)
    cvv = c * np.nan_to_num(v) ** 2
    Iv = np.array([_depth_integral(v[i], z_edges, zb[i], zs[i]) for i in range(nx)])
    Ic = np.array([_depth_integral(c[i], z_edges, zb[i], zs[i]) for i in range(nx)])
    Icv = np.array([_depth_integral(cv[i], z_edges, zb[i], zs[i]) for i in range(nx)])
    Icvv = np.array([_depth_integral(cvv[i], z_edges, zb[i], zs[i]) for i in range(nx)])
    A = float(np.sum(h) * dx)
    U = float(np.sum(Iv) * dx / A)
    C = float(np.sum(Ic) * dx / A)
    out = {}
    walls = [0, nx - 1] if side_walls and nx > 1 else []
    out["h_mean"] = float(np.mean(h))
    out["U"] = U
    out["C"] = C
    out["alpha_cu"] = float(np.sum(Icv) * dx / A / (C * U))
    out["beta_cu"] = float(np.sum(Icvv) * dx / A / (C * U * U))
    mid = [nx // 2] if nx % 2 else [nx // 2 - 1, nx // 2]
    hc = float(np.mean(h[mid]))
    Uc = float(np.mean(Iv[mid]) / hc)
    Cc = float(np.mean(Ic[mid]) / hc)
    out["h_centre"] = hc
    out["U_centre"] = Uc
    out["C_centre"] = Cc
    out["alpha_cu_centre"] = float(np.mean(Icv[mid]) / hc / (Cc * Uc))
    out["beta_cu_centre"] = float(np.mean(Icvv[mid]) / hc / (Cc * Uc * Uc))
    out["Fr"] = U / math.sqrt(spec.gravity * out["h_mean"])
    out["d_over_h"] = d / out["h_mean"]
    out["v_surface_max"] = v_ref
    out["z_bed_mean"] = float(np.mean(zb))
    if walls:
        # The wall layer one diameter wide, independent of the bin width: the strips binned for it
        # (fields.py), or, for maps without them, a quadratic through the first bins (wall_layer.py).
        if wall_layer is not None:
            cw, vw = wall_layer
            zs_w = surface_elevation(cw, zc_all := 0.5 * (z_edges[1:] + z_edges[:-1]), spec.surface_fraction)
            k_w = max(min(int(np.searchsorted(zc_all, zs_w)) - 1, nz - 1), 0)
            crossing = _crossing_down(vw, zc_all, spec.velocity_threshold * v_ref, k_w)
            zb_w = z_base if crossing is None else max(crossing, z_base)
            hw = zs_w - zb_w
            out["U_wall"] = _depth_integral(vw, z_edges, zb_w, zs_w) / hw
            out["C_wall"] = _depth_integral(cw, z_edges, zb_w, zs_w) / hw
        else:
            x_edges = np.arange(nx + 1) * dx
            hw = wall_value(x_edges, h, d)
            out["U_wall"] = wall_value(x_edges, Iv, d) / hw
            out["C_wall"] = wall_value(x_edges, Ic, d) / hw
        out["h_wall"] = hw
        out["r_h"] = out["h_mean"] / hw
        out["r_U"] = U / out["U_wall"]
        out["r_C"] = C / out["C_wall"]
        # The first columns (the definition before issue 16; it changes with the bin width).
        out["h_wall_column"] = float(np.mean(h[walls]))
        out["U_wall_column"] = float(np.mean(Iv[walls] / h[walls]))
        out["C_wall_column"] = float(np.mean(Ic[walls] / h[walls]))
        if c3d_wall is not None:
            zlo, zhi = float(np.mean(zb[walls])), float(np.mean(zs[walls]))
            out["C_wall_camera"] = _depth_integral(c3d_wall, z_edges, zlo, zhi) / (zhi - zlo)
    profiles = {"z_surface": zs, "z_bed": zb, "h": h, "v_surface": v_surface, "U_column": Iv / h, "C_column": Ic / h}
    return out, profiles


# --------------------------------------------------------------------------- result value

SCALARS = ("h_wall", "h_mean", "h_centre", "U", "U_wall", "U_centre", "C", "C_wall", "C_centre", "C_wall_camera",
           "r_h", "r_U", "r_C", "alpha_cu", "beta_cu", "alpha_cu_centre", "beta_cu_centre", "Fr", "d_over_h",
           "v_surface_max", "z_bed_mean", "h_wall_column", "U_wall_column", "C_wall_column")
SENSITIVITY_THRESHOLDS = (5e-4, 1e-3, 3e-3, 1e-2)  # the bed's velocity criterion, swept
SENSITIVITY_NAMES = ("h_mean", "U", "C", "r_h", "r_U", "r_C")


@dataclass(frozen=True)
class Coefficients:
    """One run's measured numbers, each ``{"value": ..., "stderr": ...}`` (SI).

    ``values["L_v"]`` and ``values["L_c"]`` also carry a ``"verdict"``:
    ``"plateau"`` or ``"too narrow for a centre plateau"`` (then value None).
    """

    values: Mapping[str, Mapping]
    profiles: Mapping[str, list]
    stderr_vs_time: Mapping[str, list]
    parameters: Mapping
    provenance: Mapping
    rheology: Mapping = field(default_factory=dict)
    wall_layer: Mapping = field(default_factory=dict)   # "v", "c": the wall-layer fits (wall_layer.py)
    sensitivity: Mapping = field(default_factory=dict)  # coefficients against the bed's velocity criterion

    def __getitem__(self, name) -> float | None:
        return self.values[name]["value"]

    def stderr(self, name) -> float | None:
        return self.values[name]["stderr"]

    def to_dict(self) -> dict:
        return {"format": FORMAT, "coefficients": _clean(dict(self.values)), "profiles": _clean(dict(self.profiles)),
                "stderr_vs_time": _clean(dict(self.stderr_vs_time)), "parameters": _clean(dict(self.parameters)),
                "provenance": _clean(dict(self.provenance)), "rheology": _clean(dict(self.rheology)),
                "wall_layer": _clean(dict(self.wall_layer)), "sensitivity": _clean(dict(self.sensitivity))}

    def save(self, path) -> Path:
        """Write ``coefficients.json`` (temporary name, then rename)."""
        path = Path(path)
        return write_text(path, json.dumps(self.to_dict(), indent=1, sort_keys=False, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path) -> "Coefficients":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise MeasureError(f"{path}: no such coefficients file") from None
        except ValueError as exc:
            raise MeasureError(f"{path}: not valid JSON ({exc})") from None
        if data.get("format") != FORMAT:
            raise MeasureError(f"{path}: not a granflow coefficients file (format {data.get('format')!r})")
        return cls(values=data["coefficients"], profiles=data["profiles"], stderr_vs_time=data["stderr_vs_time"],
                   parameters=data["parameters"], provenance=data["provenance"], rheology=data.get("rheology", {}),
                   wall_layer=data.get("wall_layer", {}), sensitivity=data.get("sensitivity", {}))

    def with_rheology(self, rheology: Mapping) -> "Coefficients":
        return Coefficients(self.values, self.profiles, self.stderr_vs_time, self.parameters, self.provenance,
                            dict(rheology), self.wall_layer, self.sensitivity)


def _clean(obj):
    """JSON-safe: numpy to Python, NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _block_stderr(values):
    vals = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if vals.size < 2:
        return None
    return float(np.std(vals, ddof=1) / math.sqrt(vals.size))


def measure(fm: FieldMap, spec: MeasureSpec = MeasureSpec(), *, wall_time_per_sampled_second: float | None = None,
            z_base: float | None = None) -> Coefficients:
    """Coefficients of one run from its FieldMap, with block-averaging errors.

    Parameters
    ----------
    wall_time_per_sampled_second : wall-clock seconds the run spent per
        second of simulated time (from run.json), to translate the error
        against sampled time into the cost of sampling.
    z_base : elevation of the base (m), the lowest possible bed; default: the mean top of the
        frozen base grains the FieldMap found (``meta["base_top"]``), else the plane z = 0.
    """
    if "c" not in fm.fields or "v" not in fm.fields:
        raise MeasureError("the FieldMap lacks c or v")
    geo = fm.geometry
    d = geo.diameter
    dx = fm.dx
    if fm.fields["c"].shape[1] < 3:
        raise MeasureError("fewer than 3 bins over the depth: the flow depth cannot be measured")
    c3d = fm.fields.get("c3d_wall")
    if z_base is None:
        z_base = float(fm.meta.get("base_top") or 0.0)
    strips = "c_wall_layer" in fm.fields

    def wall_maps(source):
        return (source["c_wall_layer"], source["v_wall_layer"]) if strips else None
    total, profiles = _coefficients(fm.fields["c"], fm.fields["v"], fm.z_edges, dx, d, spec, geo.side_walls,
                                    c3d, z_base, wall_maps(fm.fields))
    nb = fm.blocks["c"].shape[0]
    per_block, block_profiles = [], []
    for b in range(nb):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                out, prof = _coefficients(fm.blocks["c"][b], fm.blocks["v"][b], fm.z_edges, dx, d, spec,
                                          geo.side_walls, fm.blocks["c3d_wall"][b] if c3d is not None else None,
                                          z_base, wall_maps({k: fm.blocks[k][b] for k in fm.blocks if "wall_layer" in k}))
        except MeasureError:
            out, prof = {}, None
        per_block.append(out)
        block_profiles.append(prof)
    values = {}
    for name in SCALARS:
        if name not in total:
            continue
        series = [pb.get(name) for pb in per_block]
        values[name] = {"value": total[name], "stderr": _block_stderr(series)}
    wall_layer = {}
    if geo.side_walls and fm.x_edges.size > 2:
        for short, key in (("v", "U_column"), ("c", "C_column")):
            cols = np.array([p[key] for p in block_profiles if p is not None])
            se = cols.std(axis=0, ddof=1) / math.sqrt(len(cols)) if len(cols) >= 2 else np.full(profiles[key].size, np.nan)
            fit = fit_wall_layer(fm.x_edges - fm.x_edges[0], profiles[key], se, geo.width, d, spec.plateau_tolerance,
                                 spec.min_plateau)
            wall_layer[short] = fit
            plateau = fit["verdict"] == PLATEAU
            values["L_" + short] = {"value": fit["L"] if plateau else None,
                                    "stderr": fit["L_stderr"] if plateau else None,
                                    "verdict": PLATEAU if plateau else PLATEAU_VERDICT}
            values["l_" + short] = {"value": fit.get("l"), "stderr": fit.get("l_stderr")}
    values["slope_deg"] = {"value": geo.slope, "stderr": 0.0}
    values["diameter"] = {"value": d, "stderr": 0.0}
    values["width"] = {"value": geo.width, "stderr": 0.0}
    values["width_over_d"] = {"value": geo.width / d, "stderr": 0.0}

    prof_out = {"x": fm.x_centres, **{k: v for k, v in profiles.items()}}
    for k in ("h", "z_bed", "z_surface"):
        arr = np.array([p[k] for p in block_profiles if p is not None])
        prof_out[k + "_stderr"] = arr.std(axis=0, ddof=1) / math.sqrt(len(arr)) if len(arr) >= 2 else \
            np.full(fm.x_centres.size, np.nan)

    # Error against sampled time: the first k blocks only.
    bt = np.asarray(fm.block_time, dtype=float)
    svt = {"sampled_time": [], "wall_time": [] if wall_time_per_sampled_second else None}
    for k in range(2, nb + 1):
        t = float(np.sum(bt[:k]))
        svt["sampled_time"].append(t)
        if wall_time_per_sampled_second:
            svt["wall_time"].append(t * wall_time_per_sampled_second)
    for name in values:
        if name not in SCALARS:
            continue
        series = [pb.get(name) for pb in per_block]
        svt[name] = [_block_stderr(series[:k]) for k in range(2, nb + 1)]
    svt["note"] = ("stderr of each coefficient from the first k of the n_blocks blocks; "
                   "for uncorrelated blocks it falls as 1/sqrt(sampled_time)")

    sensitivity = _bed_sensitivity(fm, dx, d, spec, geo.side_walls, c3d, z_base, total, wall_maps(fm.fields))
    for name, rel in sensitivity["relative_change"].items():
        values["bed_sensitivity_" + name] = {"value": rel, "stderr": None}
    params = dict(spec.__dict__)
    params["z_base"] = z_base
    prov = dict(fm.meta)
    prov.update(frames_used=fm.n_frames, time_window=list(fm.time_window), y_window=list(fm.y_window),
                sampled_time=fm.sampled_time, n_blocks=nb,
                scene_name=(fm.scene or {}).get("name"), blocks_failed=sum(1 for p in block_profiles if p is None),
                wall_time_per_sampled_second=wall_time_per_sampled_second)
    return Coefficients(values=values, profiles=prof_out, stderr_vs_time=svt, parameters=params, provenance=prov,
                        wall_layer=wall_layer, sensitivity=sensitivity)


def _bed_sensitivity(fm, dx, d, spec, side_walls, c3d, z_base, total, wall_maps) -> dict:
    """h, U, C and the ratios with the bed's velocity criterion swept over SENSITIVITY_THRESHOLDS;
    ``relative_change`` is (value at the largest - value at the smallest threshold) / value."""
    rows = {}
    for thr in SENSITIVITY_THRESHOLDS:
        alt = MeasureSpec(**{**spec.__dict__, "velocity_threshold": thr})
        try:
            out, _ = _coefficients(fm.fields["c"], fm.fields["v"], fm.z_edges, dx, d, alt, side_walls, c3d, z_base,
                                   wall_maps)
        except MeasureError as exc:
            rows[f"{thr:g}"] = {"error": str(exc)}
            continue
        rows[f"{thr:g}"] = {k: out.get(k) for k in SENSITIVITY_NAMES + ("z_bed_mean",)}
    lo, hi = rows.get(f"{SENSITIVITY_THRESHOLDS[0]:g}", {}), rows.get(f"{SENSITIVITY_THRESHOLDS[-1]:g}", {})
    rel = {}
    for k in SENSITIVITY_NAMES:
        if lo.get(k) is not None and hi.get(k) is not None and total.get(k):
            rel[k] = (hi[k] - lo[k]) / total[k]
    return {"velocity_threshold": rows, "relative_change": rel,
            "note": "bed where v falls to the threshold times the largest free-surface velocity"}
