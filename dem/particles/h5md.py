"""The H5MD layout of ``particles.h5`` (H5MD 1.1, https://www.nongnu.org/h5md/): names and the header reader.

Every quantity is SI and carries an H5MD ``unit`` attribute::

    h5md/                       attrs version = [1, 1]; author/ (name), creator/ (name "granflow", version)
    particles/all/
        box/                    attrs dimension = 3, boundary = ["none", "periodic", "none"]
                                ("periodic" or "none" per axis x, y, z: side walls and base are fixed)
            edges/  value (T,3) m, step -> position/step, time -> position/time (hard links)
            offset  (3)  m      the lower corner (0, 0, 0 for our runs; not in H5MD 1.1, read by us only)
        position/   value (T,N,3) m, step (T) int64, time (T) s
        velocity/   value (T,N,3) m s-1, step and time hard links to position's
        stress/     optional, value (T,N,6) Pa m3 (contact stress x volume, xx yy zz xy xz yz,
                    negative in compression, the sign of LAMMPS compute stress/atom)
        id          (N) int64 LAMMPS atom id, the same order in every frame
        species     (N) int32 particle type: 1 = free grain, 2 = frozen base grain
        radius      (N) m
    parameters/                 attrs format ("granflow.particles.h5md/1"), scene (JSON),
                                lammps_version, units ("si"), complete (True once closed)

The time and step of a frame are stored once and hard-linked into every
time-dependent element, so the layout costs no more to write than the
previous one (``dem.particles.legacy``). A box without edges (the writer was
given no box) has only its attributes; readers then report ``box = None``.
"""
from __future__ import annotations

import json

import numpy as np

from dem.particles.errors import ParticleDataError

FORMAT = "granflow.particles.h5md/1"
GROUP = "particles/all"
VERSION = (1, 1)
UNITS = {"position": "m", "velocity": "m s-1", "stress": "Pa m3", "time": "s", "radius": "m", "box": "m"}
AXES_BOUNDARY = ("periodic", "none")


def is_h5md(f) -> bool:
    """Whether the open h5py file ``f`` holds the H5MD layout."""
    return "h5md" in f and GROUP in f


def read_header(f, path) -> dict:
    """Per-particle arrays, times, metadata and dataset names of an open H5MD ``particles.h5``."""
    g = f[GROUP]
    missing = [k for k in ("position", "id", "species", "radius", "box") if k not in g]
    if missing:
        raise ParticleDataError(f"{path}: H5MD group {GROUP} lacks {', '.join(missing)}")
    if "velocity" not in g:
        raise ParticleDataError(f"{path}: frames have no velocities ({GROUP}/velocity missing)")
    params = f["parameters"].attrs if "parameters" in f else {}
    units = str(params.get("units", "si"))
    if units.lower() != "si":
        raise ParticleDataError(f"{path}: parameters/units is {units!r}; only 'si' is supported")
    for name in ("position", "velocity") + (("stress",) if "stress" in g else ()):
        unit = g[f"{name}/value"].attrs.get("unit")
        if unit is not None and _text(unit) != UNITS[name]:
            raise ParticleDataError(f"{path}: {name} unit is {_text(unit)!r}, expected {UNITS[name]!r} (SI)")
    try:
        out = {
            "ids": g["id"][...].astype(np.int64),
            "radius": g["radius"][...].astype(np.float64),
            "types": g["species"][...].astype(np.int32),
            "times": g["position/time"][...].astype(np.float64),
            "steps": g["position/step"][...].astype(np.int64),
        }
        box = None
        if "edges" in g["box"]:
            edges = g["box/edges/value"][0] if g["box/edges/value"].shape[0] else None
            offset = g["box/offset"][...] if "offset" in g["box"] else np.zeros(3)
            if edges is not None:
                box = np.column_stack([offset, offset + edges]).astype(np.float64)
    except OSError as exc:
        raise ParticleDataError(f"{path}: cannot read per-particle data (truncated?): {exc}") from None
    except KeyError as exc:
        raise ParticleDataError(f"{path}: H5MD element incomplete: {exc}") from None
    boundary = [_text(b) for b in g["box"].attrs.get("boundary", ["none"] * 3)]
    out.update(box=box, periodic=tuple(b == "periodic" for b in boundary),
               scene=_json(params.get("scene", "{}"), path), lammps_version=_text(params.get("lammps_version", "unknown")),
               has_stress="stress" in g,
               datasets={"position": f"{GROUP}/position/value", "velocity": f"{GROUP}/velocity/value",
                         "stress": f"{GROUP}/stress/value"})
    return out


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _json(text, path) -> dict:
    try:
        return json.loads(_text(text)) if text else {}
    except ValueError:
        raise ParticleDataError(f"{path}: the 'scene' parameter is not valid JSON") from None
