"""The previous layout of ``particles.h5`` (``granflow.particles/1``, before H5MD): its reader and writer.

Files in this layout stay readable: :meth:`dem.particles.frames.ParticleFrames.open`
recognises them. The writer is kept as the baseline of
``benchmarks/dem_analysis.py`` and to make test files; runs write H5MD.

Layout (float64, SI; at the file's root)::

    time (T) s; step (T) int64; id (N) int64; radius (N) m; type (N) int32
    position (T,N,3) m; velocity (T,N,3) m/s; stress (T,N,6) Pa m^3 (optional)
    attributes: scene (JSON), units ("si"), lammps_version, format, complete
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from dem.particles.errors import ParticleDataError
from dem.particles.writer import ParticleWriter, check_frame, check_particles, frames_per_chunk
from granflow_io import temporary_path

FORMAT = "granflow.particles/1"


def is_legacy(f) -> bool:
    return "position" in f and "id" in f


def read_header(f, path) -> dict:
    """Per-particle arrays, times, metadata and dataset names of an open file in the previous layout."""
    missing = [k for k in ("time", "step", "id", "radius", "type", "position") if k not in f]
    if missing:
        raise ParticleDataError(f"{path}: missing dataset(s) {', '.join(missing)}")
    if "velocity" not in f:
        raise ParticleDataError(f"{path}: frames have no velocities (dataset 'velocity' missing)")
    try:
        out = {"ids": f["id"][...].astype(np.int64), "radius": f["radius"][...].astype(np.float64),
               "types": f["type"][...].astype(np.int32), "times": f["time"][...].astype(np.float64),
               "steps": f["step"][...].astype(np.int64)}
    except OSError as exc:
        raise ParticleDataError(f"{path}: cannot read per-particle data (truncated?): {exc}") from None
    units = str(f.attrs.get("units", "si"))
    if units.lower() != "si":
        raise ParticleDataError(f"{path}: units attribute is {units!r}; only 'si' is supported")
    scene_text = f.attrs.get("scene", "{}")
    try:
        scene = json.loads(scene_text) if scene_text else {}
    except ValueError:
        raise ParticleDataError(f"{path}: the 'scene' attribute is not valid JSON") from None
    out.update(box=None, periodic=None, scene=scene, lammps_version=str(f.attrs.get("lammps_version", "unknown")),
               has_stress="stress" in f, datasets={"position": "position", "velocity": "velocity", "stress": "stress"})
    return out


class LegacyParticleWriter(ParticleWriter):
    """The writer of the previous layout (today's runs write H5MD with :class:`ParticleWriter`)."""

    def __init__(self, path, *, ids, radius, types, scene_json, lammps_version, with_stress=False):
        self.path = Path(path)
        self.tmp_path = temporary_path(self.path)
        ids, radius, types, scene_json = check_particles(self.path, ids, radius, types, scene_json)
        n = ids.size
        self.n_particles = n
        self.with_stress = bool(with_stress)
        self.n_frames = 0
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._h5 = f = h5py.File(self.tmp_path, "w")
        self._meta = f
        f.attrs.update({"format": FORMAT, "scene": scene_json, "units": "si",
                        "lammps_version": str(lammps_version), "complete": False})
        f.create_dataset("id", data=ids)
        f.create_dataset("radius", data=radius)
        f.create_dataset("type", data=types)
        k = frames_per_chunk(n, 3)
        f.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        f.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        for name, width in (("position", 3), ("velocity", 3)) + ((("stress", 6),) if self.with_stress else ()):
            f.create_dataset(name, shape=(0, n, width), maxshape=(None, n, width), dtype="f8",
                             chunks=(frames_per_chunk(n, width) if width != 3 else k, n, width))

    def append(self, time, step, position, velocity, stress=None) -> None:
        position, velocity, stress = check_frame(self, time, position, velocity, stress)
        t = self.n_frames
        f = self._h5
        for name in ("time", "step", "position", "velocity") + (("stress",) if self.with_stress else ()):
            f[name].resize(t + 1, axis=0)
        f["time"][t] = float(time)
        f["step"][t] = int(step)
        f["position"][t] = position
        f["velocity"][t] = velocity
        if self.with_stress:
            f["stress"][t] = stress
        self._last_time = float(time)
        self.n_frames = t + 1
