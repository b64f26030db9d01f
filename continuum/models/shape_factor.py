"""The shape factor of the solids discharge as a law of the concentration: alpha(C).

    alpha(C) = alpha_flow + (1 - alpha_flow) exp(-(1 - C/C*) / dilation_scale)

alpha_cu = <c u> / (C U) measures how the concentration and the velocity co-vary over the
depth. Compact material (C = C*) has a uniform c, so alpha = 1 exactly; a dilute, fast flow
has its flowing value alpha_flow (the thesis: 0.663, tending to 1 as the flow comes to rest,
Fig. 6.22). The law's variable is the relative dilation 1 - C/C*, and dilation_scale is the
dilation over which alpha loses 1 - 1/e of its excess over alpha_flow. Why this form
(docs/granular-model.md, "alpha(C)"): it is 1 at C*, bounded between alpha_flow and 1 and
monotone (no clipping, unlike a power of the dilation), smooth with a bounded derivative
(the Jacobian's d alpha/dC terms stay finite), and it is a function of C alone, so the
closure's alpha and the transport's alpha cancel in the depth recovery, which stays exact
and closed form.

The numba kernels evaluate the same law (``continuum.models.granular.alpha_of_c``); this
module holds the value a closure carries (``AlphaLaw``) and the numpy forms for initial
states and reports.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from continuum.errors import CaseError

FORM = "exponential"
FORMULA = "alpha(C) = alpha_flow + (1 - alpha_flow) exp(-(1 - C/C*) / dilation_scale)"
RANGES = {"alpha_flow": "(0, 1]", "dilation_scale": "(0, 1]"}
# The thesis's flowing value, and a dilation scale read off its Fig. 6.22 through the closure
# (docs/granular-model.md): an estimate to be replaced by a campaign's fit (workflows/alpha_law.py).
DEFAULT_ALPHA_FLOW = 0.663
DEFAULT_DILATION_SCALE = 0.1


@dataclass(frozen=True)
class AlphaLaw:
    alpha_flow: float = DEFAULT_ALPHA_FLOW
    dilation_scale: float = DEFAULT_DILATION_SCALE
    form: str = FORM

    def __post_init__(self):
        if self.form != FORM:
            raise CaseError(f"closure.alpha_law.form = {self.form!r} is not a known shape-factor law; "
                            f"allowed: {FORM!r} ({FORMULA})")
        for key, ok in (("alpha_flow", lambda v: 0.0 < v <= 1.0), ("dilation_scale", lambda v: 0.0 < v <= 1.0)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not ok(v):
                raise CaseError(f"closure.alpha_law.{key} = {v!r} is outside the allowed range {RANGES[key]}")

    def alpha(self, c, c_star: float) -> np.ndarray:
        x = np.maximum(1.0 - np.asarray(c, dtype=np.float64) / c_star, 0.0)
        return self.alpha_flow + (1.0 - self.alpha_flow) * np.exp(-x / self.dilation_scale)

    def slope(self, c, c_star: float) -> np.ndarray:
        """d alpha / dC (0 above C*, where alpha is held at 1)."""
        x = 1.0 - np.asarray(c, dtype=np.float64) / c_star
        return np.where(x >= 0.0, (1.0 - self.alpha_flow) * np.exp(-np.maximum(x, 0.0) / self.dilation_scale)
                        / (self.dilation_scale * c_star), 0.0)

    def to_json_dict(self) -> dict:
        return {"form": self.form, "alpha_flow": float(self.alpha_flow),
                "dilation_scale": float(self.dilation_scale), "formula": FORMULA}

    @classmethod
    def from_mapping(cls, data: Any) -> "AlphaLaw":
        if not isinstance(data, Mapping):
            raise CaseError(f"closure.alpha_law = {data!r} must be a table: {{form = {FORM!r}, alpha_flow, "
                            "dilation_scale}")
        extra = [k for k in data if k not in ("form", "alpha_flow", "dilation_scale", "formula")]
        if extra:
            raise CaseError(f"closure.alpha_law.{extra[0]} is not a field of the law; allowed: form, alpha_flow, "
                            "dilation_scale")
        for key in ("alpha_flow", "dilation_scale"):
            if key not in data:
                raise CaseError(f"closure.alpha_law.{key} is missing; allowed range {RANGES[key]}")
        return cls(alpha_flow=data["alpha_flow"], dilation_scale=data["dilation_scale"],
                   form=data.get("form", FORM))


def dilatancy_concentration(h, u, c_star: float, e1: float, d: float, g: float, law: AlphaLaw | None,
                            alpha_cu: float) -> np.ndarray:
    """C of the dilatancy closure C = C* E1 / (E1 + alpha(C) Fr d/h) at given (h, U).

    With alpha(C) the relation is implicit: f(C) = C (E1 + alpha(C) X) - C* E1 = 0 with
    X = |U| d / (sqrt(g) h^1.5). f increases (alpha grows with C) and is bracketed by the
    constant-alpha answers with alpha = 1 (below) and alpha = alpha_flow (above): a
    bracketed Newton iteration, bisecting where Newton would leave the bracket."""
    h = np.asarray(h, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x = np.abs(u) * d / (math.sqrt(g) * h ** 1.5)
    x = np.where(np.isfinite(x), x, 0.0)
    if law is None:
        c = c_star * e1 / (e1 + alpha_cu * x)
    else:
        a_f, delta = law.alpha_flow, law.dilation_scale
        lo = c_star * e1 / (e1 + x)
        hi = c_star * e1 / (e1 + a_f * x)
        c = hi.copy()
        for _ in range(100):
            ex = np.exp(-np.maximum(1.0 - c / c_star, 0.0) / delta)
            al = a_f + (1.0 - a_f) * ex
            f = c * (e1 + al * x) - c_star * e1
            lo = np.where(f <= 0.0, c, lo)
            hi = np.where(f >= 0.0, c, hi)
            df = e1 + x * (al + c * (1.0 - a_f) * ex / (delta * c_star))
            with np.errstate(divide="ignore", invalid="ignore"):
                nxt = c - f / df
            bad = ~((nxt > lo) & (nxt < hi))
            nxt = np.where(bad, 0.5 * (lo + hi), nxt)
            done = np.abs(nxt - c) <= 1e-15 * c_star
            c = nxt
            if np.all(done):
                break
    return np.where(np.abs(u) > 0, c, c_star)
