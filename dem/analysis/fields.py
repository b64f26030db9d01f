"""FieldMap: time-averaged fields over the channel cross-section, with standard errors.

``coarse_grain(frames, BinSpec(...))`` streams over particle frames (memory
independent of their number) and returns a frozen :class:`FieldMap`:

- ``c``: volume fraction, from the exact volume each sphere shares with each
  bin (dem/analysis/kernels.py), so bins cut by a wall or the base are right and the
  integral of c over the bins is the particles' volume;
- ``u, v, w``: mass-weighted (Favre) velocity across, along and normal to
  the bed (m/s); ``v`` is the downstream velocity;
- ``T``: granular temperature, (1/3) of the mass-weighted mean square of the
  velocity fluctuations about the local mean velocity at each grain's own
  height (m^2/s^2): a second pass over the frames subtracts from every grain
  its column's time-averaged profile, interpolated linearly between the
  mass-weighted mean grain heights of the bins, so neither the mean shear
  across a bin nor variation along the flow enters T (a linear shear without
  fluctuations gives T = 0 to round-off);
- when asked: the kinetic stress ``P_kin_ab`` = rho c <v'_a v'_b> (the same fluctuations) and the
  contact stress ``P_con_ab`` from per-atom stress (Pa, compression positive,
  ab in xx yy zz xy xz yz);
- the camera's view at the side walls: ``c2d_wall`` (z), the area fraction of
  the discs cut by a plane at ``camera_offset`` from each wall, and
  ``c3d_wall`` = 0.74 (c2d / 0.906)^(3/2) (thesis 6.2.14);
- the wall layer: ``c_wall_layer`` and ``v_wall_layer`` (z), volume fraction
  and mass-weighted downstream velocity of the strips one diameter wide
  touching the side walls (both walls together), binned exactly like c
  whatever the bin width, so the wall values of the measures do not depend on
  it;

Standard errors come from block averaging: the sampled frames are split into
``n_blocks`` consecutive blocks, each block gives its own estimate, and the
standard error is their standard deviation over sqrt(n_blocks). Per-block
estimates are kept (``FieldMap.blocks``) so later measures get their errors
the same way.

Time averages of ratios are ratios of time-summed sums (a Favre average over
the whole sample), not averages of per-frame ratios.
"""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import h5py
import numpy as np

from dem.analysis import kernels
from dem.analysis.sampling import (FieldSpecError, base_top, frame_indices, frozen_types, progress_bar,  # noqa: F401
                                   reference_profile, sampling_window)
from dem.particles.frames import ParticleFrames
from granflow_io import atomic_path

STRESS_COMPONENTS = ("xx", "yy", "zz", "xy", "xz", "yz")
C3D_STAR = 0.74
C2D_STAR = 0.906
FORMAT = "granflow.fields/1"




@dataclass(frozen=True)
class BinSpec:
    """How to bin and average. Lengths in m, times in s; ``None`` means "from the data".

    bin_width, bin_height : bin size across the width and normal to the bed
        (default: the mean particle diameter, as in the thesis).
    z_top : top of the binned region (default: highest particle top in a few
        sampled frames plus two diameters).
    exclude_y : (y0, y1) interval along the flow left out of the sampling
        window (a weir region); the window is the rest of the periodic length.
        Default: when the scene has a weir, its block (``Scene.weir_span``)
        widened by ``weir_exclusion`` diameters on either side.
    start_time, stop_time : sampled time interval (default: all frames).
    stride : use every stride-th frame.
    n_blocks : blocks for the standard errors (>= 2).
    types : particle types to include (default: all that can move; the frozen base grains,
        type 2 of a scene with a rough base or a frozen bed, are left out).
    stress : bin the stress (None: when the file has it).
    camera_offset : distance of the camera plane from each side wall
        (default: half a diameter, through the centres of touching grains).
    min_bin_over_d : smallest allowed bin size in diameters.
    """

    bin_width: float | None = None
    bin_height: float | None = None
    z_top: float | None = None
    exclude_y: tuple[float, float] | None = None
    weir_exclusion: float = 5.0  # diameters either side of the weir
    start_time: float | None = None
    stop_time: float | None = None
    stride: int = 1
    n_blocks: int = 10
    types: tuple[int, ...] | None = None
    stress: bool | None = None
    camera_offset: float | None = None
    min_bin_over_d: float = 0.5

    def __post_init__(self):
        for name in ("bin_width", "bin_height", "z_top", "camera_offset"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise FieldSpecError(f"{name} = {v!r} m: must be a finite number > 0")
        if not (isinstance(self.stride, int) and self.stride >= 1):
            raise FieldSpecError(f"stride = {self.stride!r}: must be an integer >= 1")
        if not (isinstance(self.n_blocks, int) and 2 <= self.n_blocks <= 1000):
            raise FieldSpecError(f"n_blocks = {self.n_blocks!r}: must be an integer in [2, 1000]")
        if self.weir_exclusion < 0:
            raise FieldSpecError(f"weir_exclusion = {self.weir_exclusion!r} diameters: must be >= 0")
        if not (0 < self.min_bin_over_d <= 10):
            raise FieldSpecError(f"min_bin_over_d = {self.min_bin_over_d!r}: must be in (0, 10]")
        if self.exclude_y is not None:
            y0, y1 = self.exclude_y
            if not (y1 > y0):
                raise FieldSpecError(f"exclude_y = {self.exclude_y!r}: must be an interval (y0, y1) with y1 > y0")


@dataclass(frozen=True)
class Geometry:
    """Channel geometry the analysis needs (SI)."""

    width: float  # m, side walls at x = 0 and x = width
    length: float  # m, periodic length along y
    diameter: float  # m, mean particle diameter
    density: float  # kg/m^3 (NaN if unknown)
    slope: float  # degrees (NaN if unknown)
    side_walls: bool
    restitution: float  # particle-particle (NaN if unknown)
    gravity: float = 9.81

    @classmethod
    def from_frames(cls, frames: ParticleFrames, **override) -> "Geometry":
        sc = frames.scene or {}
        parts, chan, walls = sc.get("particles", {}), sc.get("channel", {}), sc.get("walls", {})
        d = float(parts.get("diameter", 2.0 * float(np.mean(frames.radius))))
        box = frames.box
        width = chan.get("width")
        length = chan.get("length")
        g = dict(
            width=float(width) * d if width is not None else (float(box[0, 1] - box[0, 0]) if box is not None else np.nan),
            length=float(length) * d if length is not None else (float(box[1, 1] - box[1, 0]) if box is not None else np.nan),
            diameter=d,
            density=float(parts.get("density", np.nan)),
            slope=float(chan.get("slope", np.nan)),
            side_walls=bool(walls.get("side_walls", True)),
            restitution=float(parts.get("restitution", np.nan)),
        )
        g.update({k: v for k, v in override.items() if v is not None})
        for name in ("width", "length"):
            if not (math.isfinite(g[name]) and g[name] > 0):
                raise FieldSpecError(f"channel {name} unknown or invalid ({g[name]!r} m): give it explicitly "
                                     "(the file has no scene with channel.{name})")
        return cls(**g)


def _readonly(a):
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FieldMap:
    """Binned, time-averaged cross-section fields (x across the width, z normal to the bed).

    ``fields[name]`` has shape (nx, nz) (``c2d_wall``, ``c3d_wall``, ``c_wall_layer``, ``v_wall_layer``: (nz,));
    ``stderr[name]`` its block-averaging standard error; ``blocks[name]`` the
    per-block estimates (n_blocks, ...); ``block_time`` the sampled simulated
    time in each block (s).
    """

    x_edges: np.ndarray
    z_edges: np.ndarray
    fields: Mapping[str, np.ndarray]
    stderr: Mapping[str, np.ndarray]
    blocks: Mapping[str, np.ndarray]
    block_time: np.ndarray
    n_frames: int
    time_window: tuple[float, float]
    y_window: tuple[float, float]
    geometry: Geometry
    scene: Mapping = field(default_factory=dict)
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self):
        nx, nz = self.x_edges.size - 1, self.z_edges.size - 1
        for name, a in self.fields.items():
            want = (nz,) if a.ndim == 1 else (nx, nz)
            if a.shape != want:
                raise FieldSpecError(f"field {name!r} has shape {a.shape}, expected {want}")
            if name not in self.stderr:
                raise FieldSpecError(f"field {name!r} has no stderr twin")

    @property
    def x_centres(self) -> np.ndarray:
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def z_centres(self) -> np.ndarray:
        return 0.5 * (self.z_edges[1:] + self.z_edges[:-1])

    @property
    def dx(self) -> float:
        return float(self.x_edges[1] - self.x_edges[0])

    @property
    def dz(self) -> float:
        return float(self.z_edges[1] - self.z_edges[0])

    @property
    def sampled_time(self) -> float:
        return float(np.sum(self.block_time))

    def c_integral(self) -> float:
        """Particle volume implied by c: integral of c over the bins times the window length (m^3)."""
        return float(np.sum(self.fields["c"]) * self.dx * self.dz * (self.y_window[1] - self.y_window[0]))

    # ------------------------------------------------------------------ HDF5
    def save(self, path) -> Path:
        """Write ``fields.h5`` (temporary name, then rename)."""
        path = Path(path)
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["frames_used"] = self.n_frames
            f.attrs["averaging_window"] = np.asarray(self.time_window, dtype=float)
            f.attrs["y_window"] = np.asarray(self.y_window, dtype=float)
            f.attrs["scene"] = json.dumps(dict(self.scene), sort_keys=True)
            f.attrs["geometry"] = json.dumps(self.geometry.__dict__)
            f.attrs["meta"] = json.dumps(dict(self.meta), sort_keys=True, default=float)
            f.create_dataset("x_edges", data=self.x_edges)
            f.create_dataset("z_edges", data=self.z_edges)
            f.create_dataset("block_time", data=self.block_time)
            for name, a in self.fields.items():
                f.create_dataset(name, data=a)
                f.create_dataset(name + "_stderr", data=self.stderr[name])
                f.create_dataset("blocks/" + name, data=self.blocks[name])
        return path

    @classmethod
    def load(cls, path) -> "FieldMap":
        path = Path(path)
        if not path.exists():
            raise FieldSpecError(f"{path}: no such fields file")
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise FieldSpecError(f"{path}: not a readable HDF5 file (truncated?): {exc}") from None
        with f:
            if f.attrs.get("format") != FORMAT:
                raise FieldSpecError(f"{path}: not a granflow fields file (format {f.attrs.get('format')!r})")
            fields, stderr, blocks = {}, {}, {}
            for name in f:
                if name in ("x_edges", "z_edges", "block_time", "blocks") or name.endswith("_stderr"):
                    continue
                fields[name] = _readonly(f[name][...])
                stderr[name] = _readonly(f[name + "_stderr"][...])
                blocks[name] = _readonly(f["blocks/" + name][...])
            return cls(
                x_edges=_readonly(f["x_edges"][...]), z_edges=_readonly(f["z_edges"][...]),
                fields=fields, stderr=stderr, blocks=blocks, block_time=_readonly(f["block_time"][...]),
                n_frames=int(f.attrs["frames_used"]), time_window=tuple(float(t) for t in f.attrs["averaging_window"]),
                y_window=tuple(float(t) for t in f.attrs["y_window"]),
                geometry=Geometry(**json.loads(f.attrs["geometry"])),
                scene=json.loads(f.attrs["scene"]), meta=json.loads(f.attrs["meta"]),
            )


# --------------------------------------------------------------------------- coarse graining


def coarse_grain(frames: ParticleFrames, spec: BinSpec = BinSpec(), *, geometry: Geometry | None = None,
                 progress: bool = False) -> FieldMap:
    """Bin and time-average particle frames into a :class:`FieldMap` (streaming)."""
    geo = geometry or Geometry.from_frames(frames)
    d = geo.diameter
    dxw = spec.bin_width or d
    dzh = spec.bin_height or dxw
    for name, v in (("bin_width", dxw), ("bin_height", dzh)):
        if v < spec.min_bin_over_d * d:
            raise FieldSpecError(f"{name} = {v:g} m is thinner than {spec.min_bin_over_d:g} particle diameters "
                                 f"({spec.min_bin_over_d * d:g} m); allowed: >= {spec.min_bin_over_d * d:g} m")
    nx = max(1, int(round(geo.width / dxw)))
    dx = geo.width / nx  # bins fit the width exactly
    if abs(dx - dxw) > 0.05 * dxw:
        raise FieldSpecError(f"bin_width = {dxw:g} m does not divide the width {geo.width:g} m "
                             f"(closest that does: {dx:g} m)")
    if dxw > geo.width:
        raise FieldSpecError(f"bin_width = {dxw:g} m exceeds the channel width {geo.width:g} m")
    idx = frame_indices(frames, spec)
    y_lo, y_len, y_note = sampling_window(spec, geo, frames.scene)
    types = frames.types
    frozen = frozen_types(frames.scene, types)
    if spec.types is None:  # every grain that can move
        select = (~np.isin(types, np.asarray(frozen, dtype=types.dtype))).astype(np.uint8)
    else:
        select = np.isin(types, np.asarray(spec.types)).astype(np.uint8)
    if not select.any():
        raise FieldSpecError(f"types = {spec.types!r}: no particle of those types (present: {sorted(set(types.tolist()))})")
    radius = np.ascontiguousarray(frames.radius, dtype=np.float64)
    if radius.max() * 2 >= min(y_len, geo.length / 2):
        raise FieldSpecError("the sampling window is shorter than a particle diameter")
    density = geo.density
    with_stress = frames.has_stress if spec.stress is None else bool(spec.stress)
    if with_stress and not frames.has_stress:
        raise FieldSpecError(f"{frames.path}: stress maps requested but the frames carry no per-atom stress")
    if with_stress and not math.isfinite(density):
        raise FieldSpecError("stress maps need the particle density (scene particles.density); none known")
    mass = (density if math.isfinite(density) else 1.0) * 4.0 / 3.0 * math.pi * radius ** 3

    # z range: from the base plane to above the highest particle seen in a few frames.
    if spec.z_top is not None:
        z_top = spec.z_top
    else:
        probe = np.unique(np.linspace(0, idx.size - 1, min(8, idx.size)).astype(int))
        z_top = 0.0
        for k in probe:
            fr = next(frames.iter_frames(int(idx[k]), int(idx[k]) + 1))
            z_top = max(z_top, float(np.max(fr.position[select == 1, 2] + radius[select == 1])))
        z_top += 2 * d
    top_of_base = base_top(frames, idx, frozen, radius)
    nz = max(1, int(math.ceil(z_top / dzh - 1e-9)))
    z_edges = np.arange(nz + 1) * dzh
    x_edges = np.arange(nx + 1) * dx
    if nx * nz > 4_000_000:
        raise FieldSpecError(f"{nx} x {nz} bins is too many (at most 4e6)")

    nb = spec.n_blocks
    block_of = np.minimum((np.arange(idx.size) * nb) // idx.size, nb - 1)
    vol = np.zeros((nb, nx, nz))
    msum = np.zeros((nb, nx, nz))
    mom = np.zeros((nb, nx, nz, 3))
    mom2 = np.zeros((nb, nx, nz, 6))
    sts = np.zeros((nb, nx, nz, 6)) if with_stress else np.zeros((1, 1, 1, 6))
    area = np.zeros((nb, nz))
    nfr = np.zeros(nb, dtype=np.int64)
    tmin = np.full(nb, np.inf)
    tmax = np.full(nb, -np.inf)
    outside = 0.0
    offset = spec.camera_offset or 0.5 * d
    if offset >= geo.width / 2:
        raise FieldSpecError(f"camera_offset = {offset:g} m: must be less than half the width ({geo.width / 2:g} m)")
    planes = (offset, geo.width - offset) if geo.side_walls else ()
    dummy_stress = np.zeros((1, 6))
    kernels.warm_up()
    mz = np.zeros((nb, nx, nz))
    no_ref = (np.zeros((1, 1)), np.zeros((1, 1, 3)), np.zeros(nx, dtype=np.int64))
    lo_i, hi_i = int(idx[0]), int(idx[-1]) + 1

    def frames_in_order():
        # idx is a contiguous range of frames taken every stride-th (times never decrease).
        for n_read, fr in enumerate(frames.iter_frames(lo_i, hi_i, spec.stride)):
            pos = np.ascontiguousarray(fr.position, dtype=np.float64)
            if pos.shape[0] and not geo.side_walls:
                pos = pos.copy()
                pos[:, 0] %= geo.width
            yield int(block_of[n_read]), fr, pos, np.ascontiguousarray(fr.velocity, dtype=np.float64)

    # The wall layers: strips one diameter wide at each side wall, whatever the bin width.
    strips = (0.0, geo.width - d) if geo.side_walls and geo.width >= 2 * d else ()
    wacc = [np.zeros((nb, 1, nz)), np.zeros((nb, 1, nz)), np.zeros((nb, 1, nz, 3)), np.zeros((1, nz, 6)),
            np.zeros((1, nz, 6)), np.zeros((1, nz))]
    # Pass 1: volume, mass, momentum, mass-weighted height, stress, camera planes.
    bar = progress_bar(2 * idx.size, progress)
    for b, fr, pos, vel in frames_in_order():
        st = np.ascontiguousarray(fr.stress, dtype=np.float64) if with_stress else dummy_stress
        outside += kernels.bin_frame(pos, vel, radius, mass, st, select, 0.0, dx, nx, 0.0, dzh, nz,
                                     y_lo, y_len, geo.length, not geo.side_walls, False, with_stress,
                                     vol[b], msum[b], mom[b], mom2[b], sts[b] if with_stress else sts[0], mz[b],
                                     False, *no_ref)
        for px in planes:
            kernels.plane_area(pos, radius, select, px, 0.0, dzh, nz, y_lo, y_len, geo.length, area[b])
        for x0 in strips:
            kernels.bin_frame(pos, vel, radius, mass, dummy_stress, select, x0, d, 1, 0.0, dzh, nz,
                              y_lo, y_len, geo.length, False, False, False, wacc[0][b], wacc[1][b], wacc[2][b],
                              wacc[3], wacc[4], wacc[5], False, *no_ref)
        nfr[b] += 1
        tmin[b] = min(tmin[b], fr.time)
        tmax[b] = max(tmax[b], fr.time)
        bar.update(1)
    # Pass 2: velocity fluctuations about each column's time-averaged profile at each grain's own
    # height, so T and the kinetic stress hold no mean shear (nor variation along the flow).
    ref = reference_profile(msum.sum(0), mom.sum(0), mz.sum(0))
    scratch = [np.zeros((nx, nz)), np.zeros((nx, nz)), np.zeros((nx, nz, 3)), np.zeros((nx, nz, 6)), np.zeros((nx, nz))]
    for b, fr, pos, vel in frames_in_order():
        kernels.bin_frame(pos, vel, radius, mass, dummy_stress, select, 0.0, dx, nx, 0.0, dzh, nz,
                          y_lo, y_len, geo.length, not geo.side_walls, True, False,
                          scratch[0], scratch[1], scratch[2], mom2[b], scratch[3], scratch[4], True, *ref)
        bar.update(1)
    bar.close()

    vbin = dx * dzh * y_len
    times = frames.times[idx]
    dt_frame = float(np.median(np.diff(times))) if idx.size > 1 and np.all(np.isfinite(times)) else np.nan
    block_time = nfr * dt_frame  # each frame stands for one sampling interval

    def derive(vol, msum, mom, mom2, sts, area, n, wvol, wmsum, wmom):
        out = {}
        with np.errstate(invalid="ignore", divide="ignore"):
            out["c"] = vol / (n * vbin)
            vel = mom / msum[..., None]
            out["u"], out["v"], out["w"] = vel[..., 0], vel[..., 1], vel[..., 2]
            # Mass-weighted covariance of the fluctuations about the local mean at each grain's height.
            cov = mom2 / msum[..., None]
            out["T"] = np.maximum(cov[..., 0] + cov[..., 1] + cov[..., 2], 0.0) / 3.0
            if with_stress:
                rho_c = msum / (n * vbin)  # kg/m^3 of bin volume
                for q, name in enumerate(STRESS_COMPONENTS):
                    out["P_kin_" + name] = rho_c * cov[..., q]
                    out["P_con_" + name] = -sts[..., q] / (n * vbin)
            if planes:
                c2d = area / (n * len(planes) * y_len * dzh)
                out["c2d_wall"] = c2d
                out["c3d_wall"] = C3D_STAR * (c2d / C2D_STAR) ** 1.5
            if strips:
                out["c_wall_layer"] = wvol[0] / (n * len(strips) * d * dzh * y_len)
                out["v_wall_layer"] = wmom[0, :, 1] / wmsum[0]
        return out

    total = derive(vol.sum(0), msum.sum(0), mom.sum(0), mom2.sum(0), sts.sum(0) if with_stress else None,
                   area.sum(0), int(nfr.sum()), wacc[0].sum(0), wacc[1].sum(0), wacc[2].sum(0))
    per_block = [derive(vol[b], msum[b], mom[b], mom2[b], sts[b] if with_stress else None, area[b], int(nfr[b]),
                        wacc[0][b], wacc[1][b], wacc[2][b])
                 for b in range(nb)]
    fields, stderr, blocks = {}, {}, {}
    for name, val in total.items():
        bl = np.stack([pb[name] for pb in per_block])
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # empty bins: NaN, reported as such
            good = np.sum(np.isfinite(bl), axis=0)
            se = np.nanstd(bl, axis=0, ddof=1) / np.sqrt(np.maximum(good, 1)) if nb > 1 else np.zeros_like(val)
        se = np.where(good >= 2, se, np.nan)
        fields[name] = _readonly(val)
        stderr[name] = _readonly(se)
        blocks[name] = _readonly(bl)
    particle_volume = float(np.sum(4.0 / 3.0 * math.pi * radius[select == 1] ** 3))
    lost = outside / idx.size / (particle_volume * y_len / geo.length)
    if lost > 0.05:
        raise FieldSpecError(f"{100 * lost:.1f} % of the particle volume lies outside the bins (x in [0, {geo.width:g}] m, "
                             f"z in [0, {z_edges[-1]:g}] m): the channel geometry or z_top does not match the data")
    meta = dict(
        source=str(frames.path), source_kind=frames.source, lammps_version=frames.lammps_version,
        frame_indices=[int(idx[0]), int(idx[-1]), int(spec.stride)], n_blocks=nb,
        frame_interval=dt_frame, y_window_note=y_note,
        types=list(spec.types) if spec.types else sorted(set(types[select == 1].tolist())),
        frozen_types=list(frozen), base_top=top_of_base,
        particle_volume=particle_volume, volume_outside_bins=outside / idx.size,
        camera_offset=offset, with_stress=with_stress, density_known=math.isfinite(density),
        kernel="exact sphere-rectangle volume in x-z; spherical-slab fraction in y",
    )
    return FieldMap(
        x_edges=_readonly(x_edges), z_edges=_readonly(z_edges), fields=fields, stderr=stderr, blocks=blocks,
        block_time=_readonly(block_time.astype(float)), n_frames=int(idx.size),
        time_window=(float(times[0]), float(times[-1])), y_window=(float(y_lo), float(y_lo + y_len)),
        geometry=geo, scene=dict(frames.scene or {}), meta=meta,
    )
