"""Reading particle frames: ``particles.h5`` (H5MD, or the previous layout) or, through an injected source,
a LAMMPS dump or any trajectory MDAnalysis reads.

``particles.h5`` is an H5MD 1.1 file; its layout (SI units, one H5MD ``unit``
attribute per quantity) is in :mod:`dem.particles.h5md` and docs/contracts.md.
Files of the previous layout (``granflow.particles/1``, datasets at the root,
:mod:`dem.particles.legacy`) are recognised and read the same way.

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

from pathlib import Path
from typing import Iterator

import h5py

from dem.particles import h5md, legacy
from dem.particles.errors import Frame, ParticleDataError
from granflow_io import temporary_path

FORMAT = h5md.FORMAT
__all__ = ["FORMAT", "Frame", "ParticleDataError", "ParticleFrames"]


class ParticleFrames:
    """A streaming reader of particle frames (``particles.h5`` or a LAMMPS dump).

    Build with :meth:`open` (HDF5) or :func:`dem.particles.lammps_dump.read_lammps_dump`;
    a dump's frames come from its index object (``dump_index.iter_frames``), so this
    module knows nothing of the text format. Per-particle
    arrays are loaded once; frames are read lazily by :meth:`iter_frames`.
    """

    def __init__(self, *, path, ids, radius, types, times, steps, scene, has_stress, lammps_version,
                 source, box=None, dump_index=None, periodic=None, datasets=None):
        self.path = Path(path)
        self.ids = ids
        self.radius = radius
        self.types = types
        self.times = times
        self.steps = steps
        self.scene = scene
        self.has_stress = has_stress
        self.lammps_version = lammps_version
        self.source = source  # "h5md", "hdf5" (the previous layout), "lammps-dump" or "mdanalysis"
        self.box = box  # (3, 2) lower/upper bounds of the first frame, m, or None if unknown
        self.periodic = periodic  # (px, py, pz) booleans, or None if unknown
        self._dump = dump_index  # an object with iter_frames(frames, indices) for non-HDF5 sources
        self._datasets = datasets or {"position": "position", "velocity": "velocity", "stress": "stress"}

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
            if h5md.is_h5md(f):
                head, source = h5md.read_header(f, path), "h5md"
            elif legacy.is_legacy(f):
                head, source = legacy.read_header(f, path), "hdf5"
            else:
                raise ParticleDataError(f"{path}: neither an H5MD particle file (no h5md and {h5md.GROUP} groups) "
                                        "nor the previous granflow layout (no root 'position' and 'id')")
            n, t = head["ids"].size, head["times"].size
            if head["radius"].size != n or head["types"].size != n:
                raise ParticleDataError(f"{path}: id, radius and type lengths differ "
                                        f"({n}, {head['radius'].size}, {head['types'].size})")
            if head["steps"].size != t:
                raise ParticleDataError(f"{path}: time and step lengths differ ({t}, {head['steps'].size})")
            names = head["datasets"]
            for name, width in (("position", 3), ("velocity", 3)) + ((("stress", 6),) if head["has_stress"] else ()):
                if f[names[name]].shape != (t, n, width):
                    raise ParticleDataError(f"{path}: {name} has shape {f[names[name]].shape}, "
                                            f"expected ({t}, {n}, {width})")
            if t == 0:
                raise ParticleDataError(f"{path}: the file holds no frames")
        return cls(path=path, source=source, **head)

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
            names = self._datasets
            pos, vel = f[names["position"]], f[names["velocity"]]
            st = f[names["stress"]] if self.has_stress else None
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
