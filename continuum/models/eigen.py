"""Eigenvalues of the granular model's quasi-linear 3x3 matrix over Froude number and d/h.

    table = eigen_map(Closure())                 # pandas DataFrame, one row per (Fr, d/h)
    write_eigen_report(table, "eigen-out")       # eigen.csv, figures, eigen.md

The matrix is the one the solver uses (``continuum.granular.jacobian``, the
analytic A = dF/dQ + B(Q) of the conserved system, checked against finite
differences in the tests); its eigenvalues are computed numerically
(numpy.linalg.eigvals, complex-aware), not from printed formulas. A state
(Fr, d/h) is built on the closure: h = d / (d/h), U = Fr sqrt(g h),
C = C* E1 / (E1 + alpha_cu Fr d/h). Fr = 0 is evaluated at Fr = 1e-9 (at U = 0
exactly the state is at rest and the closure is degenerate). For the map the
rest-layer regularisation is switched off (h_r and M_r negligibly small), so
the eigenvalues are those of the closure itself.

Strict hyperbolicity: three real, distinct eigenvalues. A state is flagged
``complex`` when |Im lambda| > 1e-9 |lambda|_max and ``degenerate`` when two real
eigenvalues are closer than 1e-6 |lambda|_max.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from continuum.models.closures import Closure
from granflow_io import save_figure, write_csv, write_text

FROUDE = np.linspace(0.0, 5.0, 101)
THESIS_D_OVER_H = (0.0025, 0.0075)
D_OVER_H = tuple(sorted(set(np.round(np.logspace(-4, -1, 31), 12)) | set(THESIS_D_OVER_H)))


def _params(closure: Closure) -> np.ndarray:
    from continuum.models.registry import _gr_params

    values = closure.model_values()
    values.update({"rest_layer": 1e-9, "rest_dilation": 1e-12, "max_flow_depth": 1e9, "rigid_base": -1e30})
    return _gr_params(values)


def state(closure: Closure, froude: float, d_over_h: float) -> tuple[float, float, float]:
    """Conserved state on the closure for (Fr, d/h), bed at z_b = 0."""
    h = closure.d / d_over_h
    fr = max(froude, 1e-9)
    u = fr * math.sqrt(closure.g * h)
    c = float(closure.concentration(np.array([h]), np.array([u]))[0])
    return (c * h, h, float(closure.alpha(c)) * c * h * u)


def eigenvalues_at(closure: Closure, froude: float, d_over_h: float, p=None) -> np.ndarray:
    """Complex eigenvalues (sorted by real part) of A at (Fr, d/h), in m/s."""
    from continuum.models import granular_waves as gw

    p = _params(closure) if p is None else p
    a = np.zeros((3, 3))
    gw.jacobian(np.array(state(closure, froude, d_over_h)), p, a)
    lam = np.linalg.eigvals(a)
    return lam[np.argsort(lam.real)]


def eigen_map(closure: Closure | None = None, froude=FROUDE, d_over_h=D_OVER_H) -> pd.DataFrame:
    closure = closure or Closure()
    p = _params(closure)
    rows = []
    for r in d_over_h:
        h = closure.d / r
        c0 = math.sqrt(closure.g * h)
        for fr in froude:
            lam = eigenvalues_at(closure, float(fr), float(r), p)
            scale = max(np.abs(lam).max(), 1e-300)
            im = float(np.abs(lam.imag).max())
            complex_ = im > 1e-9 * scale
            re = np.sort(lam.real)
            gap = float(np.min(np.diff(re))) if not complex_ else 0.0
            degenerate = (not complex_) and gap < 1e-6 * scale
            rows.append({
                "Fr": float(fr), "d_over_h": float(r), "h_m": h,
                "lambda1": float(re[0]), "lambda2": float(re[1]), "lambda3": float(re[2]),
                "lambda1_over_c": float(re[0] / c0), "lambda2_over_c": float(re[1] / c0),
                "lambda3_over_c": float(re[2] / c0),
                "max_imag": im, "min_gap": gap,
                "strictly_hyperbolic": bool(not complex_ and not degenerate),
                "complex": bool(complex_), "degenerate": bool(degenerate),
            })
    return pd.DataFrame(rows)


def summary(table: pd.DataFrame) -> str:
    """One paragraph: where strict hyperbolicity is lost."""
    bad = table[~table.strictly_hyperbolic]
    if bad.empty:
        return (f"Strictly hyperbolic (three real, distinct eigenvalues) at every one of the "
                f"{len(table)} states, Fr in [{table.Fr.min():g}, {table.Fr.max():g}], "
                f"d/h in [{table.d_over_h.min():g}, {table.d_over_h.max():g}].")
    parts = []
    for r, grp in bad.groupby("d_over_h"):
        kinds = "complex" if grp.complex.any() else "coinciding"
        parts.append(f"d/h = {r:g}: Fr in [{grp.Fr.min():.3g}, {grp.Fr.max():.3g}] ({kinds})")
    return ("Strict hyperbolicity is lost at " + f"{len(bad)} of {len(table)} states: " + "; ".join(parts) + ".")


def _atomic_fig(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def write_eigen_report(table: pd.DataFrame, out_dir: str | Path, closure: Closure | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    closure = closure or Closure()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(table, out / "eigen.csv", index=False)

    # figures like thesis 4.6 / 4.7: the three eigenvalues against Fr at the thesis's d/h
    fig, axes = plt.subplots(1, len(THESIS_D_OVER_H), figsize=(11, 4), sharey=False)
    for ax, r in zip(axes, THESIS_D_OVER_H):
        grp = table[np.isclose(table.d_over_h, r)].sort_values("Fr")
        for k, style in zip((1, 2, 3), ("-", "--", "-.")):
            ax.plot(grp.Fr, grp[f"lambda{k}_over_c"], style, label=f"lambda{k}")
        bad = grp[~grp.strictly_hyperbolic]
        if not bad.empty:
            ax.plot(bad.Fr, bad.lambda2_over_c, "rx", label="not strictly hyperbolic")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_title(f"d/h = {r:g} (h = {closure.d / r:.3g} m)")
        ax.set_xlabel("Fr = U / sqrt(g h)")
        ax.set_ylabel("lambda / sqrt(g h)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _atomic_fig(fig, out / "eigenvalues_vs_froude.png")

    # map over (Fr, d/h): the smallest gap between eigenvalues relative to sqrt(g h)
    frs = np.sort(table.Fr.unique())
    rs = np.sort(table.d_over_h.unique())
    piv = table.assign(gap_over_c=np.where(table.strictly_hyperbolic,
                                           table.min_gap / np.sqrt(closure.g * table.h_m), np.nan))
    grid = piv.pivot_table(index="d_over_h", columns="Fr", values="gap_over_c", dropna=False).reindex(
        index=rs, columns=frs)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    m = ax.pcolormesh(frs, rs, np.log10(grid.to_numpy()), shading="auto")
    fig.colorbar(m, ax=ax, label="log10(min eigenvalue gap / sqrt(g h)); blank: not strictly hyperbolic")
    ax.set_yscale("log")
    ax.set_xlabel("Fr")
    ax.set_ylabel("d / h")
    ax.set_title("Hyperbolicity of the granular model")
    _atomic_fig(fig, out / "hyperbolicity_map.png")

    text = f"""# Eigenvalues of the granular mobile-bed model

Closure: {closure.concentration_relation.formula}, C* = {closure.c_star}, E1 = {closure.e1},
{closure.alpha_text()}, beta_cu = {closure.beta_cu}, d = {closure.d} m, g = {closure.g} m/s^2
(source: {closure.source}).

Matrix: the solver's own Jacobian A = dF/dQ + B(Q) (continuum.granular.jacobian); eigenvalues by
numpy.linalg.eigvals. Fr from {frs.min():g} to {frs.max():g} ({len(frs)} values), d/h from
{rs.min():g} to {rs.max():g} ({len(rs)} values).

{summary(table)}

Files: `eigen.csv` (every state), `eigenvalues_vs_froude.png` (d/h = 0.0025 and 0.0075, like the
thesis's figures 4.6 and 4.7), `hyperbolicity_map.png` (smallest gap between eigenvalues over the map).
"""
    return write_text(out / "eigen.md", text)

