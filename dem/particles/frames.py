"""Reading particle frames: ``particles.h5`` (ours) or, through an injected source, a LAMMPS dump.

Layout of ``particles.h5`` (float64, SI units; see docs/contracts.md)::

    time      (T)       s
    step      (T)       LAMMPS step (int64)
    id        (N)       LAMMPS atom id (int64), the same order in every frame
    radius    (N)       m
    type      (N)       1 = free grain, 2 = frozen base grain (int32)
    position  (T,N,3)   m, axes x (width), y (flow, periodic), z (bed normal)
    velocity  (T,N,3)   m/s
    stress    (T,N,6)   optional: per-atom contact stress x volume, Pa m^3,
                        order xx yy zz xy xz yz, with the sign of LAMMPS
                        ``compute stress/atom NULL virial`` (negative in
                        compression; the kinetic part is left out because the
                        analysis forms it from velocity fluctuations)
    attributes: scene (JSON), units ("si"), lammps_version, format
                ("granflow.particles/1"), complete (True once closed)

The writer fills ``PATH.tmp`` and renames it to ``PATH`` on a successful
close, so an interrupted run never leaves a file that looks finished.

Example
-------
>>> with ParticleWriter(path, ids=ids, radius=r, types=t,
...                     scene_json="{}", lammps_version="22 Jul 2025") as w:
...     w.append(0.0, 0, positions, velocities)
>>> frames = ParticleFrames.open(path)
>>> for frame in frames.iter_frames(stride=2):
...     frame.position.shape
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator, NamedTuple

import h5py
import numpy as np

from granflow_io import temporary_path

FORMAT = "granflow.particles/1"


class ParticleDataError(ValueError):
    """Particle data that cannot be used; the message names the file and the problem."""


class Frame(NamedTuple):
    """One sampled frame, arrays in the reader's particle order (sorted by id)."""

    time: float
    step: int
    position: np.ndarray  # (N, 3) float64, m
    velocity: np.ndarray  # (N, 3) float64, m/s
    stress: np.ndarray | None  # (N, 6) float64, Pa m^3, or None


class ParticleFrames:
    """A streaming reader of particle frames (``particles.h5`` or a LAMMPS dump).

    Build with :meth:`open` (HDF5) or :func:`dem.particles.lammps_dump.read_lammps_dump`;
    a dump's frames come from its index object (``dump_index.iter_frames``), so this
    module knows nothing of the text format. Per-particle
    arrays are loaded once; frames are read lazily by :meth:`iter_frames`.
    """

    def __init__(self, *, path, ids, radius, types, times, steps, scene, has_stress, lammps_version,
                 source, box=None, dump_index=None):
        self.path = Path(path)
        self.ids = ids
        self.radius = radius
        self.types = types
        self.times = times
        self.steps = steps
        self.scene = scene
        self.has_stress = has_stress
        self.lammps_version = lammps_version
        self.source = source  # "hdf5" or "lammps-dump"
        self.box = box  # (3, 2) bounds of the first frame for dumps, else None
        self._dump = dump_index

    @property
    def n_frames(self) -> int:
        return int(self.times.size)

    @property
    def n_particles(self) -> int:
        return int(self.ids.size)

    def __repr__(self) -> str:
        return (f"ParticleFrames({str(self.path)!r}, source={self.source}, frames={self.n_frames}, "
                f"particles={self.n_particles}, stress={self.has_stress})")

    # ------------------------------------------------------------------ HDF5
    @classmethod
    def open(cls, path) -> "ParticleFrames":
        """Open ``particles.h5``; raises :class:`ParticleDataError` (one line) if unusable."""
        path = Path(path)
        if not path.exists():
            tmp = temporary_path(path)
            hint = " (only an unfinished .tmp file exists: the writing run did not complete)" if tmp.exists() else ""
            raise ParticleDataError(f"{path}: no such particle file{hint}")
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise ParticleDataError(f"{path}: not a readable HDF5 file (truncated or corrupt?): {exc}") from None
        with f:
            missing = [k for k in ("time", "step", "id", "radius", "type", "position") if k not in f]
            if missing:
                raise ParticleDataError(f"{path}: missing dataset(s) {', '.join(missing)}")
            if "velocity" not in f:
                raise ParticleDataError(f"{path}: frames have no velocities (dataset 'velocity' missing)")
            try:
                ids = f["id"][...].astype(np.int64)
                radius = f["radius"][...].astype(np.float64)
                types = f["type"][...].astype(np.int32)
                times = f["time"][...].astype(np.float64)
                steps = f["step"][...].astype(np.int64)
            except OSError as exc:
                raise ParticleDataError(f"{path}: cannot read per-particle data (truncated?): {exc}") from None
            n, t = ids.size, times.size
            if radius.size != n or types.size != n:
                raise ParticleDataError(f"{path}: id, radius and type lengths differ ({n}, {radius.size}, {types.size})")
            if steps.size != t:
                raise ParticleDataError(f"{path}: time and step lengths differ ({t}, {steps.size})")
            for name in ("position", "velocity"):
                if f[name].shape != (t, n, 3):
                    raise ParticleDataError(f"{path}: {name} has shape {f[name].shape}, expected ({t}, {n}, 3)")
            has_stress = "stress" in f
            if has_stress and f["stress"].shape != (t, n, 6):
                raise ParticleDataError(f"{path}: stress has shape {f['stress'].shape}, expected ({t}, {n}, 6)")
            if t == 0:
                raise ParticleDataError(f"{path}: the file holds no frames")
            units = str(f.attrs.get("units", "si"))
            if units.lower() != "si":
                raise ParticleDataError(f"{path}: units attribute is {units!r}; only 'si' is supported")
            scene_text = f.attrs.get("scene", "{}")
            try:
                scene = json.loads(scene_text) if scene_text else {}
            except ValueError:
                raise ParticleDataError(f"{path}: the 'scene' attribute is not valid JSON") from None
            version = str(f.attrs.get("lammps_version", "unknown"))
        return cls(path=path, ids=ids, radius=radius, types=types, times=times, steps=steps, scene=scene,
                   has_stress=has_stress, lammps_version=version, source="hdf5")

    def iter_frames(self, start: int = 0, stop: int | None = None, stride: int = 1) -> Iterator[Frame]:
        """Yield frames ``start, start+stride, ... < stop`` (Python slice semantics, stride >= 1)."""
        if stride < 1:
            raise ParticleDataError(f"stride must be >= 1, got {stride}")
        indices = range(*slice(start, stop, stride).indices(self.n_frames))
        if self._dump is not None:
            yield from self._dump.iter_frames(self, indices)
            return
        try:
            f = h5py.File(self.path, "r")
        except OSError as exc:
            raise ParticleDataError(f"{self.path}: cannot reopen: {exc}") from None
        with f:
            pos, vel = f["position"], f["velocity"]
            st = f["stress"] if self.has_stress else None
            # Read whole chunks of consecutive frames: far fewer HDF5 calls.
            block = max(1, pos.chunks[0] if pos.chunks else 16)
            idx = list(indices)
            i = 0
            while i < len(idx):
                if stride == 1:
                    j = min(len(idx), i + block)
                    lo, hi = idx[i], idx[j - 1] + 1
                    try:
                        p = pos[lo:hi]
                        v = vel[lo:hi]
                        s = st[lo:hi] if st is not None else None
                    except OSError as exc:
                        raise ParticleDataError(f"{self.path}: frames {lo}-{hi - 1} unreadable (truncated?): {exc}") from None
                    for k in range(hi - lo):
                        yield Frame(float(self.times[lo + k]), int(self.steps[lo + k]), p[k], v[k],
                                    s[k] if s is not None else None)
                    i = j
                else:
                    n = idx[i]
                    try:
                        yield Frame(float(self.times[n]), int(self.steps[n]), pos[n], vel[n],
                                    st[n] if st is not None else None)
                    except OSError as exc:
                        raise ParticleDataError(f"{self.path}: frame {n} unreadable (truncated?): {exc}") from None
                    i += 1
