"""LAMMPS ``dump custom`` text files: an indexed, streaming reader and a writer.

Our own parser rather than MDAnalysis: it keeps float64, reads the ``TIME``
item, the types and stress columns, and sorts each frame by atom id.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from dem.particles.frames import Frame, ParticleDataError, ParticleFrames
from granflow_io import atomic_path


@dataclass(frozen=True)
class DumpIndex:
    """Where each frame's atom lines sit in the file, and how to read them."""

    offsets: np.ndarray  # byte offset of each frame's atom lines
    ends: np.ndarray  # byte offset just after them
    n_atoms: int
    columns: tuple[str, ...]
    box: np.ndarray  # (T, 3, 2) box bounds

    # ------------------------------------------------------------------ LAMMPS dump
    def iter_frames(self, frames, indices) -> Iterator[Frame]:
        """Frames ``indices`` of the dump behind ``frames`` (a ParticleFrames), sorted by id."""
        d = self
        cols = d.columns
        ci = {c: k for k, c in enumerate(cols)}
        pos_cols = [ci[c] for c in _position_columns(cols)]
        vel_cols = [ci["vx"], ci["vy"], ci["vz"]]
        stress_cols = [ci[c] for c in _stress_columns(cols)] if frames.has_stress else None
        id_col = ci["id"]
        n, m = d.n_atoms, len(cols)
        with open(frames.path, "rb") as fh:
            for t in indices:
                fh.seek(int(d.offsets[t]))
                data = _parse_rows(fh.read(int(d.ends[t] - d.offsets[t])), n, m, frames.path, t)
                order = np.argsort(data[:, id_col], kind="stable")
                data = data[order]
                if not np.array_equal(data[:, id_col].astype(np.int64), frames.ids):
                    raise ParticleDataError(f"{frames.path}: frame {t} holds a different set of atom ids than frame 0")
                pos = data[:, pos_cols]
                if _position_columns(cols)[0] == "xs":  # scaled coordinates
                    lo, hi = d.box[t, :, 0], d.box[t, :, 1]
                    pos = lo + pos * (hi - lo)
                yield Frame(float(frames.times[t]), int(frames.steps[t]), np.ascontiguousarray(pos),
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
    periodic = None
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
                    flags = line.split()[3:6]  # e.g. ff pp fm: "pp" marks a periodic axis
                    periodic = tuple(f == b"pp" for f in flags) if len(flags) == 3 else None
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
    idx = DumpIndex(np.asarray(offsets, dtype=np.int64), np.asarray(ends, dtype=np.int64), n_atoms, columns,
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
                          box=idx.box[0], periodic=periodic, dump_index=idx)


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
