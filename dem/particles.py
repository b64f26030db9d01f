"""Particle data on disk: ``particles.h5`` (ours) and LAMMPS ``dump custom`` text.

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
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, NamedTuple

import h5py
import numpy as np

from granflow_io import atomic_path, temporary_path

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


# --------------------------------------------------------------------------- writer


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


# --------------------------------------------------------------------------- readers


@dataclass(frozen=True)
class _DumpIndex:
    offsets: np.ndarray  # byte offset of each frame's atom lines
    ends: np.ndarray  # byte offset just after them
    n_atoms: int
    columns: tuple[str, ...]
    box: np.ndarray  # (T, 3, 2) box bounds


class ParticleFrames:
    """A streaming reader of particle frames (``particles.h5`` or a LAMMPS dump).

    Build with :meth:`open` (HDF5) or :func:`read_lammps_dump`. Per-particle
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
            yield from self._iter_dump(indices)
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

    # ------------------------------------------------------------------ LAMMPS dump
    def _iter_dump(self, indices) -> Iterator[Frame]:
        d = self._dump
        cols = d.columns
        ci = {c: k for k, c in enumerate(cols)}
        pos_cols = [ci[c] for c in _position_columns(cols)]
        vel_cols = [ci["vx"], ci["vy"], ci["vz"]]
        stress_cols = [ci[c] for c in _stress_columns(cols)] if self.has_stress else None
        id_col = ci["id"]
        n, m = d.n_atoms, len(cols)
        with open(self.path, "rb") as fh:
            for t in indices:
                fh.seek(int(d.offsets[t]))
                data = _parse_rows(fh.read(int(d.ends[t] - d.offsets[t])), n, m, self.path, t)
                order = np.argsort(data[:, id_col], kind="stable")
                data = data[order]
                if not np.array_equal(data[:, id_col].astype(np.int64), self.ids):
                    raise ParticleDataError(f"{self.path}: frame {t} holds a different set of atom ids than frame 0")
                pos = data[:, pos_cols]
                if _position_columns(cols)[0] == "xs":  # scaled coordinates
                    lo, hi = d.box[t, :, 0], d.box[t, :, 1]
                    pos = lo + pos * (hi - lo)
                yield Frame(float(self.times[t]), int(self.steps[t]), np.ascontiguousarray(pos),
                            np.ascontiguousarray(data[:, vel_cols]),
                            np.ascontiguousarray(data[:, stress_cols]) if stress_cols else None)


def _parse_rows(text: bytes, n: int, m: int, path, t) -> np.ndarray:
    # np.fromstring in text mode is a C float parser: several times faster than
    # np.loadtxt and it keeps float64 (MDAnalysis converts to float32).
    flat = np.fromstring(text, dtype=np.float64, sep=" ")
    if flat.size != n * m:
        raise ParticleDataError(f"{path}: frame {t} is truncated or malformed ({flat.size} numbers, expected {n * m})")
    return flat.reshape(n, m)


def _skip_lines(fh, n: int, chunk: int = 1 << 20) -> bool:
    """Move ``fh`` (binary) past the next n lines; False if the file ends first."""
    while n > 0:
        start = fh.tell()
        buf = fh.read(chunk)
        if not buf:
            return False
        k = buf.count(b"\n")
        if k >= n:
            pos = int(np.flatnonzero(np.frombuffer(buf, dtype=np.uint8) == 10)[n - 1])
            fh.seek(start + pos + 1)
            return True
        n -= k
        if len(buf) < chunk:  # last line without a newline counts as a line
            return n == 1 and not buf.endswith(b"\n")
    return True


def _position_columns(cols) -> list[str]:
    for triple in (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs")):
        if all(c in cols for c in triple):
            return list(triple)
    return []


_STRESS_RE = re.compile(r"^(c_\w+)\[([1-6])\]$")


def _stress_columns(cols) -> list[str]:
    """Six columns ``c_NAME[1..6]`` of one compute (e.g. ``compute s all stress/atom NULL virial``)."""
    names: dict[str, dict[int, str]] = {}
    for c in cols:
        mt = _STRESS_RE.match(c)
        if mt:
            names.setdefault(mt.group(1), {})[int(mt.group(2))] = c
    for comp in names.values():
        if len(comp) == 6:
            return [comp[k] for k in range(1, 7)]
    return []


def read_lammps_dump(path, *, timestep: float | None = None, scene: dict | None = None) -> ParticleFrames:
    """Index a LAMMPS ``dump custom`` text file and return a streaming :class:`ParticleFrames`.

    Needs columns ``id``, positions (``x y z``, ``xu yu zu`` or ``xs ys zs``),
    ``vx vy vz`` and ``radius`` (or ``diameter``); ``type`` is optional
    (default 1) and six ``c_NAME[1..6]`` columns are read as per-atom stress.
    Units must be SI. Times come from ``ITEM: TIME`` (``dump_modify time
    yes``) when present, else ``step * timestep``; with neither they are NaN.

    This is our own reader, not MDAnalysis: it keeps float64, reads the
    ``TIME`` item, the types and stress columns, sorts each frame by id, and
    parses several times faster (see benchmarks/dem_analysis.py).
    """
    path = Path(path)
    if not path.exists():
        raise ParticleDataError(f"{path}: no such LAMMPS dump file")
    offsets, ends, steps, times, boxes = [], [], [], [], []
    columns: tuple[str, ...] | None = None
    n_atoms = None
    with open(path, "rb") as fh:
        line = fh.readline()
        if not line.startswith(b"ITEM:"):
            raise ParticleDataError(f"{path}: not a LAMMPS dump (first line is not an 'ITEM:' header)")
        while line:
            # A frame's header items come in LAMMPS's order, which depends on dump_modify:
            # UNITS and TIME (if asked for) precede TIMESTEP; then NUMBER OF ATOMS, BOX BOUNDS, ATOMS.
            step = None
            time_value = np.nan
            n = None
            box = None
            while line and not line.startswith(b"ITEM: ATOMS"):
                if line.startswith(b"ITEM: TIMESTEP"):
                    try:
                        step = int(fh.readline().split()[0])
                    except (ValueError, IndexError):
                        raise ParticleDataError(f"{path}: frame {len(offsets)} has no valid step number") from None
                elif line.startswith(b"ITEM: TIME"):
                    time_value = float(fh.readline())
                elif line.startswith(b"ITEM: UNITS"):
                    fh.readline()
                elif line.startswith(b"ITEM: NUMBER OF ATOMS"):
                    n = int(fh.readline())
                elif line.startswith(b"ITEM: BOX BOUNDS"):
                    box = [[float(v) for v in fh.readline().split()[:2]] for _ in range(3)]
                else:
                    raise ParticleDataError(f"{path}: malformed dump near frame {len(offsets)}: {line[:40]!r}")
                line = fh.readline()
            if not line:
                raise ParticleDataError(f"{path}: frame {len(offsets)} is truncated (no 'ITEM: ATOMS')")
            for item, value in (("TIMESTEP", step), ("NUMBER OF ATOMS", n), ("BOX BOUNDS", box)):
                if value is None:
                    raise ParticleDataError(f"{path}: frame {len(offsets)} lacks 'ITEM: {item}'")
            steps.append(step)
            cols = tuple(line.decode().split()[2:])
            if columns is None:
                columns, n_atoms = cols, n
            elif cols != columns:
                raise ParticleDataError(f"{path}: frame {len(offsets)} has columns {cols}, frame 0 has {columns}")
            elif n != n_atoms:
                raise ParticleDataError(f"{path}: frame {len(offsets)} has {n} atoms, frame 0 has {n_atoms}; "
                                        "a changing particle count is not supported")
            offset = fh.tell()
            if not _skip_lines(fh, n):
                raise ParticleDataError(f"{path}: frame {len(offsets)} is truncated")
            offsets.append(offset)
            ends.append(fh.tell())
            times.append(time_value)
            boxes.append(box)
            line = fh.readline()
    assert columns is not None and n_atoms is not None
    if "id" not in columns:
        raise ParticleDataError(f"{path}: the dump has no 'id' column (columns: {' '.join(columns)})")
    if not _position_columns(columns):
        raise ParticleDataError(f"{path}: the dump has no x y z (or xu yu zu, xs ys zs) columns")
    if not all(c in columns for c in ("vx", "vy", "vz")):
        raise ParticleDataError(f"{path}: frames have no velocities (columns vx vy vz missing)")
    if "radius" not in columns and "diameter" not in columns:
        raise ParticleDataError(f"{path}: the dump has no 'radius' or 'diameter' column")
    steps_a = np.asarray(steps, dtype=np.int64)
    times_a = np.asarray(times, dtype=np.float64)
    if np.any(np.isnan(times_a)):
        times_a = steps_a * float(timestep) if timestep is not None else np.full(steps_a.size, np.nan)
    idx = _DumpIndex(np.asarray(offsets, dtype=np.int64), np.asarray(ends, dtype=np.int64), n_atoms, columns,
                     np.asarray(boxes, dtype=np.float64))
    # First frame: per-particle constants (id order, radius, type).
    with open(path, "rb") as fh:
        fh.seek(int(idx.offsets[0]))
        data = _parse_rows(fh.read(int(idx.ends[0] - idx.offsets[0])), n_atoms, len(columns), path, 0)
    ci = {c: k for k, c in enumerate(columns)}
    data = data[np.argsort(data[:, ci["id"]], kind="stable")]
    ids = data[:, ci["id"]].astype(np.int64)
    if np.unique(ids).size != ids.size:
        raise ParticleDataError(f"{path}: duplicate atom ids in frame 0")
    radius = data[:, ci["radius"]].copy() if "radius" in ci else 0.5 * data[:, ci["diameter"]]
    types = data[:, ci["type"]].astype(np.int32) if "type" in ci else np.ones(ids.size, dtype=np.int32)
    return ParticleFrames(path=path, ids=ids, radius=radius, types=types, times=times_a, steps=steps_a,
                          scene=dict(scene or {}), has_stress=bool(_stress_columns(columns)),
                          lammps_version="unknown (LAMMPS dump)", source="lammps-dump",
                          box=idx.box[0], dump_index=idx)


def write_lammps_dump(path, frames: ParticleFrames, *, start=0, stop=None, stride=1, with_time=True) -> Path:
    """Write frames as a LAMMPS ``dump custom`` text file (id type x y z vx vy vz radius).

    Used to hand data to other tools and by the benchmark; written to a
    temporary name and renamed when complete. ``with_time=False`` leaves out
    the ``ITEM: TIME`` block, which MDAnalysis 2.10's dump parser rejects.
    """
    path = Path(path)
    box = frames.box
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        for fr in frames.iter_frames(start, stop, stride):
            b = box if box is not None else np.stack(
                [fr.position.min(axis=0) - frames.radius.max(), fr.position.max(axis=0) + frames.radius.max()],
                axis=1)
            fh.write((f"ITEM: TIME\n{float(fr.time)!r}\n" if with_time else "") + f"ITEM: TIMESTEP\n{fr.step}\n"
                     + f"ITEM: NUMBER OF ATOMS\n{frames.n_particles}\n"
                     "ITEM: BOX BOUNDS ff pp ff\n")
            for k in range(3):
                fh.write(f"{float(b[k, 0])!r} {float(b[k, 1])!r}\n")
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            rows = np.column_stack([frames.ids, frames.types, fr.position, fr.velocity, frames.radius])
            np.savetxt(fh, rows, fmt=["%d", "%d"] + ["%.17g"] * 7)
    return path
