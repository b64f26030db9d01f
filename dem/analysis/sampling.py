"""Helpers of ``fields.coarse_grain``: the sampled window along the flow, the frames used, the
grains that cannot move and the base top, the reference velocity profile of the fluctuation pass,
and the progress bar. Arrays and plain values only; no file is written here."""
from __future__ import annotations

from typing import Mapping

import numpy as np

from dem.particles.frames import ParticleFrames


class FieldSpecError(ValueError):
    """A sampling or binning request that cannot be met; names the field, value and allowed range."""


def weir_span(scene: Mapping, geo) -> tuple[float, float] | None:
    """(y0, y1) of the weir block in m, as the run placed it (dem.scene.Scene.weir_span)."""
    chan = (scene or {}).get("channel", {})
    if not float(chan.get("weir_height", 0) or 0) > 0:
        return None
    try:
        from dem.simulation.scene import Scene  # the one definition of where the weir sits

        span = Scene.from_dict(dict(scene)).weir_span
        if span is not None:
            return float(span[0]), float(span[1])
    except (ValueError, TypeError, KeyError, ImportError):
        pass
    # Partial scene (e.g. given with a LAMMPS dump): same rule, one diameter short of the boundary.
    y1 = geo.length - geo.diameter
    return y1 - float(chan.get("weir_thickness", 2.0)) * geo.diameter, y1


def sampling_window(spec, geo, scene: Mapping) -> tuple[float, float, str]:
    L = geo.length
    exclude = spec.exclude_y
    note = "whole periodic length"
    span = weir_span(scene, geo) if exclude is None and spec.weir_exclusion > 0 else None
    if span is not None:
        half = spec.weir_exclusion * geo.diameter
        exclude = (span[0] - half, span[1] + half)
        note = (f"weir block y in ({span[0]:g}, {span[1]:g}) m excluded with {spec.weir_exclusion:g} d "
                "either side")
    if exclude is None:
        return 0.0, L, note
    y0, y1 = exclude
    if y0 < -L or y1 > 2 * L:
        raise FieldSpecError(f"exclude_y = ({y0:g}, {y1:g}) m lies outside the box (periodic length {L:g} m)")
    if y1 - y0 >= L - geo.diameter:
        raise FieldSpecError(f"exclude_y = ({y0:g}, {y1:g}) m leaves less than one diameter of the "
                             f"periodic length {L:g} m to sample (shorten the weir exclusion)")
    if note.startswith("whole"):
        note = f"y in ({y0:g}, {y1:g}) m excluded"
    return y1 % L, (L - (y1 - y0)), note  # window start (mod L) and its length


def frame_indices(frames: ParticleFrames, spec) -> np.ndarray:
    t = frames.times
    idx = np.arange(frames.n_frames)
    if spec.start_time is not None or spec.stop_time is not None:
        if np.any(np.isnan(t)):
            raise FieldSpecError("start_time/stop_time given but the frames have no times "
                                 "(a LAMMPS dump without ITEM: TIME; pass its timestep)")
        lo = -np.inf if spec.start_time is None else spec.start_time
        hi = np.inf if spec.stop_time is None else spec.stop_time
        idx = idx[(t >= lo) & (t <= hi)]
        if idx.size == 0:
            raise FieldSpecError(f"no frames in the time window [{lo:g}, {hi:g}] s "
                                 f"(the file holds {t[0]:g} to {t[-1]:g} s)")
    idx = idx[:: spec.stride]
    if idx.size < spec.n_blocks:
        raise FieldSpecError(f"n_blocks = {spec.n_blocks} needs at least as many frames; only {idx.size} "
                             "selected (use fewer blocks, a smaller stride or a longer window)")
    return idx


FROZEN_TYPE = 2  # dem.simulation writes its base grains (rough base, frozen bed) as type 2


def frozen_types(scene: Mapping, types: np.ndarray) -> tuple[int, ...]:
    """Types of grains that cannot move: type 2 in a granflow scene with a rough base or a frozen bed."""
    base = ((scene or {}).get("channel") or {}).get("base")
    return (FROZEN_TYPE,) if base in ("rough", "bed") and np.any(types == FROZEN_TYPE) else ()


def base_top(frames: ParticleFrames, idx, frozen, radius) -> float | None:
    """Mean top (z + r) of the frozen grains of the topmost layer (within one diameter of the
    highest): the lowest elevation the bed can have (m); None without frozen grains."""
    if not frozen:
        return None
    fr = next(frames.iter_frames(int(idx[0]), int(idx[0]) + 1))
    mask = np.isin(frames.types, np.asarray(frozen))
    top = fr.position[mask, 2] + radius[mask]
    return float(np.mean(top[top >= top.max() - 2 * float(np.mean(radius[mask]))]))


def reference_profile(msum, mom, mz):
    """Each column's mean velocity as points (mass-weighted mean grain height of a bin, its mean
    velocity), for kernels._reference: (ref_z (nx, nz), ref_v (nx, nz, 3), ref_n (nx,))."""
    nx, nz = msum.shape
    ref_z, ref_v = np.zeros((nx, nz)), np.zeros((nx, nz, 3))
    ref_n = np.zeros(nx, dtype=np.int64)
    for i in range(nx):
        filled = np.nonzero(msum[i] > 0)[0]
        ref_n[i] = filled.size
        ref_z[i, :filled.size] = mz[i, filled] / msum[i, filled]
        ref_v[i, :filled.size] = mom[i, filled] / msum[i, filled, None]
    return ref_z, ref_v, ref_n


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def progress_bar(total, enabled):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc="binning frames", unit="frame")
