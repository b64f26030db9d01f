"""Writing ``particles.h5`` in situ (layout in :mod:`dem.particles.frames`).

The writer fills ``PATH.tmp`` and renames it to ``PATH`` on a successful
close, so an interrupted run never leaves a file that looks finished.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from dem.particles.frames import FORMAT, ParticleDataError
from granflow_io import temporary_path


def _frames_per_chunk(n_particles: int, width: int) -> int:
    # About 1 MiB per chunk: large enough for fast sequential reads, small
    # enough that appending a frame rewrites little.
    per_frame = max(1, n_particles * width * 8)
    return int(max(1, min(256, (1 << 20) // per_frame)))


class ParticleWriter:
    """Append frames to ``particles.h5``; a context manager.

    Parameters
    ----------
    path : output file; data go to ``path + ".tmp"`` until :meth:`close`.
    ids, radius, types : per-particle arrays of length N (fixed for the file).
    scene_json : the scene as a JSON string (stored verbatim).
    lammps_version : LAMMPS version string.
    with_stress : reserve the optional ``stress (T,N,6)`` dataset.
    """

    def __init__(self, path, *, ids, radius, types, scene_json, lammps_version, with_stress=False):
        self.path = Path(path)
        self.tmp_path = temporary_path(self.path)
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        radius = np.asarray(radius, dtype=np.float64).reshape(-1)
        types = np.asarray(types, dtype=np.int32).reshape(-1)
        n = ids.size
        if n == 0:
            raise ParticleDataError(f"{self.path}: ids is empty; a particle file needs at least one particle")
        if radius.size != n or types.size != n:
            raise ParticleDataError(
                f"{self.path}: ids, radius and types must have the same length, got {n}, {radius.size}, {types.size}"
            )
        if not np.all(np.isfinite(radius)) or np.any(radius <= 0):
            raise ParticleDataError(f"{self.path}: radius must be finite and > 0 (min {radius.min()!r})")
        if np.unique(ids).size != n:
            raise ParticleDataError(f"{self.path}: ids must be unique")
        if not isinstance(scene_json, str):
            scene_json = json.dumps(scene_json, sort_keys=True)
        json.loads(scene_json)  # must be valid JSON; raises ValueError otherwise
        self.n_particles = n
        self.with_stress = bool(with_stress)
        self.n_frames = 0
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._h5 = h5py.File(self.tmp_path, "w")
        f = self._h5
        f.attrs["format"] = FORMAT
        f.attrs["scene"] = scene_json
        f.attrs["units"] = "si"
        f.attrs["lammps_version"] = str(lammps_version)
        f.attrs["complete"] = False
        f.create_dataset("id", data=ids)
        f.create_dataset("radius", data=radius)
        f.create_dataset("type", data=types)
        k = _frames_per_chunk(n, 3)
        f.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        f.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        for name, width in (("position", 3), ("velocity", 3)) + ((("stress", 6),) if self.with_stress else ()):
            f.create_dataset(
                name, shape=(0, n, width), maxshape=(None, n, width), dtype="f8",
                chunks=(_frames_per_chunk(n, width) if width != 3 else k, n, width),
            )

    def append(self, time, step, position, velocity, stress=None) -> None:
        """Append one frame: ``position`` and ``velocity`` (N,3), ``stress`` (N,6) if reserved."""
        if self._closed:
            raise ParticleDataError(f"{self.path}: append after close")
        n = self.n_particles
        position = np.asarray(position, dtype=np.float64)
        velocity = np.asarray(velocity, dtype=np.float64)
        if position.shape != (n, 3):
            raise ParticleDataError(f"{self.path}: position must have shape ({n}, 3), got {position.shape}")
        if velocity.shape != (n, 3):
            raise ParticleDataError(f"{self.path}: velocity must have shape ({n}, 3), got {velocity.shape}")
        if self.with_stress:
            if stress is None:
                raise ParticleDataError(f"{self.path}: the writer was opened with_stress=True; append needs stress (N, 6)")
            stress = np.asarray(stress, dtype=np.float64)
            if stress.shape != (n, 6):
                raise ParticleDataError(f"{self.path}: stress must have shape ({n}, 6), got {stress.shape}")
        elif stress is not None:
            raise ParticleDataError(f"{self.path}: stress given but the writer was opened with_stress=False")
        if self.n_frames and time < self._last_time:
            raise ParticleDataError(f"{self.path}: time must not decrease ({time!r} after {self._last_time!r})")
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

    def close(self) -> Path:
        """Finish the file and rename ``PATH.tmp`` to ``PATH``; returns ``PATH``."""
        if self._closed:
            return self.path
        self._h5.attrs["complete"] = True
        self._h5.close()
        self._closed = True
        # Written incrementally across append() calls, so the file cannot sit inside one
        # granflow_io.atomic_path block; the same temporary name and rename, by hand.
        os.replace(self.tmp_path, self.path)
        return self.path

    def abort(self) -> None:
        """Close and delete the temporary file (nothing half-written is left)."""
        if not self._closed:
            try:
                self._h5.close()
            finally:
                self._closed = True
                self.tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> "ParticleWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
