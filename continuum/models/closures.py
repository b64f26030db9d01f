"""Closure: the calibrated relations the granular mobile-bed model needs, as one frozen value.

    closure = Closure.from_json("closure.json")     # written by `granflow calibrate`
    closure = Closure()                               # the documented defaults (see DEFAULTS)

Values (SI; angles in degrees on disk):

- ``c_star``   C*, concentration of the bed (the loosest packing that is at rest), in (0, 0.74]
- ``e1``       E1 of the concentration closure, > 0
- ``alpha_cu`` shape factor of the solids discharge, alpha C h U, in (0, 1.5]: the constant the
  model uses when the closure has no ``alpha_law`` (a campaign's mean otherwise, for reports)
- ``alpha_law`` (optional, closure.json's "alpha_law" table) the shape factor as a law of C,
  ``continuum.models.shape_factor.AlphaLaw``: alpha(C*) = 1, alpha_flow in dilute flow. Absent
  from a closure.json: alpha is the constant alpha_cu (what older files mean). The defaults and
  an inline [closure] table without alpha_cu carry the thesis-shaped law (alpha_flow = 0.663);
  in Python, ``Closure(alpha_cu=x)`` keeps that law: pass ``alpha_law=None`` for the constant x
- ``beta_cu``  shape factor of the momentum flux, beta C h U^2, in (0, 2]
- ``phi``      bed friction angle [deg] in tau0 = rho_s C g h sin(phi), in (0, 60)
- ``d``        grain diameter [m], > 0
- ``rho_s``    grain density [kg/m^3], > 0
- ``g``        gravity [m/s^2], > 0

Defaults: the values the thesis reports (E1 = 0.025 from its fit of 6.3.12,
alpha_cu = 0.663 measured, C* near 0.61, beta_cu = 1 for want of a measurement,
d = 0.75 mm, rho_s = 1035 kg/m^3 (model-notes: the printed 0.075 mm and
1.03 kg/m^3 are typos), and a friction angle of 20 degrees inside the reported
16 - 26 degree band). The thesis's constants are not mutually consistent
(model-notes); use a calibrated closure.json for anything quantitative.

The concentration closure is a ``ConcentrationRelation``: the thesis's
dilatancy relation C = C* E1 / (E1 + alpha_cu Fr d / h) is one implementation.
A relation supplies its formula on arrays (for initial states and reports)
and a numba code that the granular kernels branch on for the exact primitive
recovery; a new relation adds one class here and one branch in
``continuum.granular._recover``; the solver does not change.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from continuum.errors import CaseError
from continuum.models.shape_factor import AlphaLaw, dilatancy_concentration
from granflow_io import write_text

FORMAT = "granflow.closure/1"
# The densest packing of equal spheres (pi / sqrt(18) = 0.7405, rounded as the thesis does):
# no bed concentration C* and no fitted concentration may exceed it.
C_STAR_MAX = 0.74
UNITS = {"c_star": "1", "e1": "1", "alpha_cu": "1", "beta_cu": "1",
         "phi": "deg", "d": "m", "rho_s": "kg/m^3", "g": "m/s^2"}
DEFAULTS = {"c_star": 0.61, "e1": 0.025, "alpha_cu": 0.663, "beta_cu": 1.0,
            "phi": 20.0, "d": 7.5e-4, "rho_s": 1035.0, "g": 9.81}
# Allowed ranges (open/closed as in the checks below), named in the error messages.
RANGES = {"c_star": f"(0, {C_STAR_MAX}]", "e1": "> 0", "alpha_cu": "(0, 1.5]", "beta_cu": "(0, 2]",
          "phi": "(0, 60) deg", "d": "(0, 1] m", "rho_s": "> 0 kg/m^3", "g": "> 0 m/s^2"}


# --- concentration relations ------------------------------------------------

DILATANCY_FORMULA = "C = C* E1 / (E1 + alpha_cu Fr d / h)"  # written in closure.json as 'relation'

class ConcentrationRelation:
    """Interface of a concentration closure C(h, U)."""

    name: str = ""
    code: int = -1            # branch id in the numba recovery
    formula: str = ""

    def concentration(self, h: np.ndarray, u: np.ndarray, closure: "Closure") -> np.ndarray:
        raise NotImplementedError


class DilatancyRelation(ConcentrationRelation):
    """C = C* E1 / (E1 + alpha_cu Fr d / h), Fr = |U| / sqrt(g h) (thesis 6.3.12)."""

    name = "dilatancy"
    code = 0
    formula = DILATANCY_FORMULA

    def concentration(self, h, u, closure):
        return dilatancy_concentration(h, u, closure.c_star, closure.e1, closure.d, closure.g,
                                       closure.alpha_law, closure.alpha_cu)


RELATIONS: dict[str, ConcentrationRelation] = {"dilatancy": DilatancyRelation()}
_RELATION_BY_TEXT = {DilatancyRelation.formula: "dilatancy"}


def _relation_name(text: str) -> str:
    if text in RELATIONS:
        return text
    norm = " ".join(str(text).split())
    if norm in _RELATION_BY_TEXT:
        return _RELATION_BY_TEXT[norm]
    raise CaseError(f"closure relation {text!r} is not a known concentration closure; "
                    f"choose one of {', '.join(RELATIONS)} ({DilatancyRelation.formula!r})")


# --- the Closure value --------------------------------------------------------

@dataclass(frozen=True)
class Closure:
    c_star: float = DEFAULTS["c_star"]
    e1: float = DEFAULTS["e1"]
    alpha_cu: float = DEFAULTS["alpha_cu"]
    beta_cu: float = DEFAULTS["beta_cu"]
    phi: float = DEFAULTS["phi"]            # deg
    d: float = DEFAULTS["d"]                # m
    rho_s: float = DEFAULTS["rho_s"]        # kg/m^3
    g: float = DEFAULTS["g"]                # m/s^2
    relation: str = "dilatancy"
    alpha_law: AlphaLaw | None = field(default_factory=AlphaLaw)    # None: alpha = alpha_cu
    source: str = "defaults (thesis values, see continuum/models/closures.py)"
    runs: tuple = field(default_factory=tuple, compare=False)
    # the ranges of the calibration runs (h_over_d, Fr, width_over_d, slope_deg: [lo, hi]), if known
    validity: Mapping = field(default_factory=dict, compare=False)

    def __post_init__(self):
        for key in UNITS:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise CaseError(f"closure.{key} = {v!r} must be a finite number; allowed: {RANGES[key]}")
        checks = {
            "c_star": 0.0 < self.c_star <= C_STAR_MAX,
            "e1": self.e1 > 0.0,
            "alpha_cu": 0.0 < self.alpha_cu <= 1.5,
            "beta_cu": 0.0 < self.beta_cu <= 2.0,
            "phi": 0.0 < self.phi < 60.0,
            "d": 0.0 < self.d <= 1.0,
            "rho_s": self.rho_s > 0.0,
            "g": self.g > 0.0,
        }
        for key, ok in checks.items():
            if not ok:
                raise CaseError(f"closure.{key} = {getattr(self, key)!r} is outside the allowed range "
                                f"{RANGES[key]}")
        object.__setattr__(self, "relation", _relation_name(self.relation))
        if self.alpha_law is not None and not isinstance(self.alpha_law, AlphaLaw):
            object.__setattr__(self, "alpha_law", AlphaLaw.from_mapping(self.alpha_law))

    # -- derived ---------------------------------------------------------------
    @property
    def concentration_relation(self) -> ConcentrationRelation:
        return RELATIONS[self.relation]

    @property
    def sin_phi(self) -> float:
        return math.sin(math.radians(self.phi))

    def concentration(self, h, u) -> np.ndarray:
        return self.concentration_relation.concentration(h, u, self)

    def values(self) -> dict:
        return {k: float(getattr(self, k)) for k in UNITS}

    def alpha(self, c) -> np.ndarray:
        """The shape factor the model uses at concentration C: the law, or the constant alpha_cu."""
        if self.alpha_law is None:
            return np.full(np.shape(c), float(self.alpha_cu))
        return self.alpha_law.alpha(c, self.c_star)

    def alpha_text(self) -> str:
        """The shape factor in words, for logs and reports."""
        law = self.alpha_law
        if law is None:
            return f"constant alpha_cu = {self.alpha_cu:g} (no alpha_law)"
        return f"alpha(C) with alpha_flow = {law.alpha_flow:g}, dilation_scale = {law.dilation_scale:g}"

    def model_values(self) -> dict:
        """values() plus the shape factor as the model's parameter vector takes it: alpha_flow and
        alpha_dilation_scale (0: the constant alpha_flow = alpha_cu)."""
        law = self.alpha_law
        return {**self.values(), "alpha_flow": float(law.alpha_flow if law else self.alpha_cu),
                "alpha_dilation_scale": float(law.dilation_scale if law else 0.0)}

    @classmethod
    def from_model_values(cls, values: Mapping[str, float]) -> "Closure":
        """The inverse of model_values() (for code that receives a case's parameter values)."""
        scale = float(values.get("alpha_dilation_scale", 0.0))
        law = AlphaLaw(float(values["alpha_flow"]), scale) if scale > 0.0 else None
        return cls(**{k: float(values[k]) for k in UNITS}, alpha_law=law)

    def to_json_dict(self) -> dict:
        out = {"format": FORMAT, "relation": self.concentration_relation.formula,
               "values": self.values(), "units": dict(UNITS), "source": self.source,
               "runs": list(self.runs)}
        if self.validity:
            out["validity"] = {k: list(v) for k, v in self.validity.items()}
        if self.alpha_law is not None:
            out["alpha_law"] = self.alpha_law.to_json_dict()
        return out

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "inline",
                     pinned: Mapping[str, float] | None = None) -> "Closure":
        """From a closure.json object (with "values"/"units") or a flat inline table.

        A closure.json value that calibration left not fitted (null, reason under "not_fitted")
        is refused unless ``pinned`` (the case's inline values) gives it."""
        validity: Mapping = {}
        if "values" in data:
            fmt = data.get("format", FORMAT)
            if fmt != FORMAT:
                raise CaseError(f"closure format = {fmt!r} is not supported; expected {FORMAT!r}")
            values = data["values"]
            if not isinstance(values, Mapping):
                raise CaseError("closure.values must be a table of numbers")
            missing = [k for k in UNITS if k not in values]
            if missing:
                raise CaseError(f"closure.values.{missing[0]} is missing; required keys: {', '.join(UNITS)}")
            units = data.get("units")
            if not isinstance(units, Mapping):
                raise CaseError(f"closure.units is missing; required: {json.dumps(UNITS)}")
            for k, unit in UNITS.items():
                if k not in units:
                    raise CaseError(f"closure.units.{k} is missing; expected {unit!r}")
                if str(units[k]).strip() != unit:
                    raise CaseError(f"closure.units.{k} = {units[k]!r} is not the expected unit {unit!r}")
            extra = [k for k in values if k not in UNITS]
            if extra:
                raise CaseError(f"closure.values.{extra[0]} is not a known closure value; "
                                f"allowed: {', '.join(UNITS)}")
            relation = data.get("relation", "dilatancy")
            runs = tuple(str(r) for r in data.get("runs", ()))
            flat = dict(values)
            not_fitted = data.get("not_fitted") or {}
            for k in UNITS:
                if flat[k] is None and k in (pinned or {}):
                    flat[k] = pinned[k]
                elif flat[k] is None:
                    why = not_fitted.get(k, "no value")
                    raise CaseError(f"closure.values.{k} is not fitted in {source} ({why}); give {k} inline in "
                                    "the case's [closure] table to run with it")
            validity = data.get("validity") or {}
            # absent from a file: the constant alpha_cu (what a closure.json meant before the law)
            law = AlphaLaw.from_mapping(data["alpha_law"]) if data.get("alpha_law") is not None else None
        else:
            flat = dict(data)
            relation = flat.pop("relation", "dilatancy")
            runs = ()
            # inline: a table that gives alpha_cu means that constant; otherwise the default law
            law_table = flat.pop("alpha_law", None)
            if law_table is not None:
                law = AlphaLaw.from_mapping(law_table)
            else:
                law = None if "alpha_cu" in flat else AlphaLaw()
            for k in flat:
                if k not in UNITS:
                    import difflib
                    close = difflib.get_close_matches(k, list(UNITS), n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise CaseError(f"closure.{k} is not a known closure value{hint}; "
                                    f"allowed: {', '.join(UNITS)}")
            merged = dict(DEFAULTS)
            merged.update(flat)
            flat = merged
        for k, v in flat.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise CaseError(f"closure.{k} = {v!r} must be a finite number; allowed: {RANGES[k]}")
        return cls(**{k: float(flat[k]) for k in UNITS}, relation=relation, alpha_law=law, source=source,
                   runs=runs, validity={str(k): tuple(float(x) for x in v) for k, v in validity.items()})

    @classmethod
    def from_json(cls, path: str | Path, pinned: Mapping[str, float] | None = None) -> "Closure":
        path = Path(path)
        if not path.is_file():
            raise CaseError(f"closure file {str(path)!r} does not exist")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise CaseError(f"closure file {str(path)!r} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
        if not isinstance(data, Mapping) or "values" not in data:
            raise CaseError(f"closure file {str(path)!r} has no \"values\" table; see docs/contracts.md")
        return cls.from_mapping(data, source=str(path), pinned=pinned)

    def write_json(self, path: str | Path) -> Path:
        return write_text(path, json.dumps(self.to_json_dict(), indent=2))


def closure_dict(closure: Closure) -> dict:
    d = asdict(closure)
    d["runs"] = list(closure.runs)
    d["alpha_law"] = closure.alpha_law.to_json_dict() if closure.alpha_law is not None else None
    return d
