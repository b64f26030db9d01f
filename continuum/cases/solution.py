"""Solution: the result of a continuum run, and its HDF5 file ``solution.h5``."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import h5py
import numpy as np

from granflow_io import atomic_path


@dataclass(frozen=True)
class Solution:
    x: np.ndarray                      # cell centres (N,), m
    t: np.ndarray                      # snapshot times (S,), s
    fields: Mapping[str, np.ndarray]   # name -> (S, N) primitive fields
    case_json: str
    scheme: str
    cells: int
    steps: int
    rejected_steps: int
    wall_time: float                   # s
    conservation_error: Mapping[str, float]   # relative budget error per conserved component
    removed_volume: float = 0.0        # mixture volume removed by deposition [m^3], cells weighed B dx (B = 1 m unless given)
    extra: Mapping[str, float] = field(default_factory=dict)

    def final(self, name: str) -> np.ndarray:
        return self.fields[name][-1]

    def write(self, path: str | Path) -> Path:
        """Write to a temporary name in the same folder, then rename."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            f.create_dataset("x", data=self.x)
            f.create_dataset("t", data=self.t)
            for name, data in self.fields.items():
                f.create_dataset(name, data=data, compression="gzip", compression_opts=4)
            f.attrs["case"] = self.case_json
            f.attrs["scheme"] = self.scheme
            f.attrs["cells"] = self.cells
            f.attrs["steps"] = self.steps
            f.attrs["rejected_steps"] = self.rejected_steps
            f.attrs["wall_time_s"] = self.wall_time
            f.attrs["conservation_error"] = json.dumps(dict(self.conservation_error))
            f.attrs["removed_volume"] = self.removed_volume
            f.attrs["extra"] = json.dumps(dict(self.extra))
            f.attrs["units"] = "SI: x m, t s, depths and elevations m, velocities m/s"
        return path

    @classmethod
    def read(cls, path: str | Path) -> "Solution":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"solution file {str(path)!r} does not exist")
        with h5py.File(path, "r") as f:
            names = [k for k in f.keys() if k not in ("x", "t")]
            return cls(
                x=f["x"][...], t=f["t"][...], fields={k: f[k][...] for k in names},
                case_json=str(f.attrs["case"]), scheme=str(f.attrs["scheme"]),
                cells=int(f.attrs["cells"]), steps=int(f.attrs["steps"]),
                rejected_steps=int(f.attrs["rejected_steps"]), wall_time=float(f.attrs["wall_time_s"]),
                conservation_error=json.loads(f.attrs["conservation_error"]),
                removed_volume=float(f.attrs["removed_volume"]),
                extra=json.loads(f.attrs["extra"]),
            )
