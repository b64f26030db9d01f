"""Writing ``particles.h5`` in situ, in the H5MD layout of :mod:`dem.particles.h5md`.

The writer fills ``PATH.tmp`` and renames it to ``PATH`` on a successful
close, so an interrupted run never leaves a file that looks finished.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from dem.particles import h5md
from dem.particles.errors import ParticleDataError
from granflow_io import temporary_path


def _granflow_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("granflow")
    except PackageNotFoundError:  # run from a source tree without installing
        return "unknown"


def frames_per_chunk(n_particles: int, width: int) -> int:
    """Frames per HDF5 chunk: about 1 MiB, large enough for fast sequential reads, small
    enough that appending a frame rewrites little."""
    per_frame = max(1, n_particles * width * 8)
    return int(max(1, min(256, (1 << 20) // per_frame)))


def check_particles(path, ids, radius, types, scene_json):
    """The per-particle arrays as int64 / float64 / int32 and the scene as JSON text, or a one-line error."""
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    radius = np.asarray(radius, dtype=np.float64).reshape(-1)
    types = np.asarray(types, dtype=np.int32).reshape(-1)
    n = ids.size
    if n == 0:
        raise ParticleDataError(f"{path}: ids is empty; a particle file needs at least one particle")
    if radius.size != n or types.size != n:
        raise ParticleDataError(
            f"{path}: ids, radius and types must have the same length, got {n}, {radius.size}, {types.size}")
    if not np.all(np.isfinite(radius)) or np.any(radius <= 0):
        raise ParticleDataError(f"{path}: radius must be finite and > 0 (min {radius.min()!r})")
    if np.unique(ids).size != n:
        raise ParticleDataError(f"{path}: ids must be unique")
    if not isinstance(scene_json, str):
        scene_json = json.dumps(scene_json, sort_keys=True)
    json.loads(scene_json)  # must be valid JSON; raises ValueError otherwise
    return ids, radius, types, scene_json


def check_frame(writer, time, position, velocity, stress):
    """One frame's arrays as float64 of the right shapes, or a one-line error naming the field."""
    if writer._closed:
        raise ParticleDataError(f"{writer.path}: append after close")
    n = writer.n_particles
    position = np.asarray(position, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    if position.shape != (n, 3):
        raise ParticleDataError(f"{writer.path}: position must have shape ({n}, 3), got {position.shape}")
    if velocity.shape != (n, 3):
        raise ParticleDataError(f"{writer.path}: velocity must have shape ({n}, 3), got {velocity.shape}")
    if writer.with_stress:
        if stress is None:
            raise ParticleDataError(f"{writer.path}: the writer was opened with_stress=True; append needs stress (N, 6)")
        stress = np.asarray(stress, dtype=np.float64)
        if stress.shape != (n, 6):
            raise ParticleDataError(f"{writer.path}: stress must have shape ({n}, 6), got {stress.shape}")
    elif stress is not None:
        raise ParticleDataError(f"{writer.path}: stress given but the writer was opened with_stress=False")
    if writer.n_frames and time < writer._last_time:
        raise ParticleDataError(f"{writer.path}: time must not decrease ({time!r} after {writer._last_time!r})")
    return position, velocity, stress


def check_box(path, box, periodic):
    """``box`` as (3, 2) lower/upper bounds (or None) and ``periodic`` as three booleans."""
    periodic = tuple(bool(p) for p in periodic)
    if len(periodic) != 3:
        raise ParticleDataError(f"{path}: periodic must name 3 axes (x, y, z), got {len(periodic)}")
    if box is None:
        return None, periodic
    box = np.asarray(box, dtype=np.float64)
    if box.shape != (3, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 1] <= box[:, 0]):
        raise ParticleDataError(f"{path}: box must be (3, 2) finite [lower, upper] bounds with upper > lower, "
                                f"got {box.tolist()}")
    return box, periodic


class ParticleWriter:
    """Append frames to ``particles.h5`` (H5MD); a context manager.

    Parameters
    ----------
    path : output file; data go to ``path + ".tmp"`` until :meth:`close`.
    ids, radius, types : per-particle arrays of length N (fixed for the file).
    scene_json : the scene as a JSON string (stored verbatim).
    lammps_version : LAMMPS version string.
    with_stress : reserve the optional ``stress (T,N,6)`` element.
    box : (3, 2) lower and upper bounds of the simulation box, m (optional; per frame
        it may be replaced with ``append(..., box=)``, e.g. a shrink-wrapped top).
    periodic : which of x, y, z are periodic (default: y only, the channel's flow direction).
    """

    def __init__(self, path, *, ids, radius, types, scene_json, lammps_version, with_stress=False,
                 box=None, periodic=(False, True, False)):
        self.path = Path(path)
        self.tmp_path = temporary_path(self.path)
        ids, radius, types, scene_json = check_particles(self.path, ids, radius, types, scene_json)
        self._box, periodic = check_box(self.path, box, periodic)
        n = ids.size
        self.n_particles = n
        self.with_stress = bool(with_stress)
        self.n_frames = 0
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._h5 = f = h5py.File(self.tmp_path, "w")
        root = f.create_group("h5md")
        root.attrs["version"] = np.array(h5md.VERSION, dtype=np.int32)
        root.create_group("author").attrs["name"] = "granflow"
        root.create_group("creator").attrs.update({"name": "granflow", "version": _granflow_version()})
        self._meta = params = f.create_group("parameters")
        params.attrs.update({"format": h5md.FORMAT, "scene": scene_json, "units": "si",
                             "lammps_version": str(lammps_version), "complete": False})
        g = f.create_group(h5md.GROUP)
        g.create_dataset("id", data=ids)
        g.create_dataset("species", data=types)
        g.create_dataset("radius", data=radius).attrs["unit"] = h5md.UNITS["radius"]
        k = frames_per_chunk(n, 3)
        pos = g.create_group("position")
        time_ds = pos.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        time_ds.attrs["unit"] = h5md.UNITS["time"]
        step_ds = pos.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        self._series = [time_ds, step_ds]
        self._values = {}
        for name, width in (("position", 3), ("velocity", 3)) + ((("stress", 6),) if self.with_stress else ()):
            el = g.require_group(name)
            if name != "position":  # one time and step for all: H5MD allows hard links
                el["time"], el["step"] = time_ds, step_ds
            ds = el.create_dataset("value", shape=(0, n, width), maxshape=(None, n, width), dtype="f8",
                                   chunks=(frames_per_chunk(n, width) if width != 3 else k, n, width))
            ds.attrs["unit"] = h5md.UNITS[name]
            self._values[name] = ds
        box_g = g.create_group("box")
        box_g.attrs["dimension"] = np.int32(3)
        box_g.attrs["boundary"] = np.array([h5md.AXES_BOUNDARY[0] if p else h5md.AXES_BOUNDARY[1]
                                            for p in periodic], dtype=h5py.string_dtype("ascii", 8))
        self._edges = None
        if self._box is not None:
            box_g.create_dataset("offset", data=self._box[:, 0]).attrs["unit"] = h5md.UNITS["box"]
            edges = box_g.create_group("edges")
            edges["time"], edges["step"] = time_ds, step_ds
            self._edges = edges.create_dataset("value", shape=(0, 3), maxshape=(None, 3), dtype="f8",
                                               chunks=(1024, 3))
            self._edges.attrs["unit"] = h5md.UNITS["box"]
            self._series.append(self._edges)

    def append(self, time, step, position, velocity, stress=None, *, box=None) -> None:
        """Append one frame: ``position`` and ``velocity`` (N,3), ``stress`` (N,6) if reserved,
        ``box`` (3,2) if this frame's box differs from the one given at opening."""
        position, velocity, stress = check_frame(self, time, position, velocity, stress)
        if box is not None:
            if self._edges is None:
                raise ParticleDataError(f"{self.path}: a per-frame box needs a box when the writer is opened")
            box, _ = check_box(self.path, box, (False,) * 3)
            if not np.array_equal(box[:, 0], self._box[:, 0]):
                raise ParticleDataError(f"{self.path}: the box's lower corner must not move "
                                        f"({box[:, 0].tolist()} after {self._box[:, 0].tolist()})")
        t = self.n_frames
        for ds in self._series:
            ds.resize(t + 1, axis=0)
        for ds in self._values.values():
            ds.resize(t + 1, axis=0)
        self._series[0][t] = float(time)
        self._series[1][t] = int(step)
        if self._edges is not None:
            b = self._box if box is None else box
            self._edges[t] = b[:, 1] - b[:, 0]
        self._values["position"][t] = position
        self._values["velocity"][t] = velocity
        if self.with_stress:
            self._values["stress"][t] = stress
        self._last_time = float(time)
        self.n_frames = t + 1

    def close(self) -> Path:
        """Finish the file and rename ``PATH.tmp`` to ``PATH``; returns ``PATH``."""
        if self._closed:
            return self.path
        self._meta.attrs["complete"] = True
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
