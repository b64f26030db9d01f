"""``granflow dem render RUN_DIR``: a picture of the grains of one frame, at their true size.

Two panels, lengths in particle diameters, equal axes:

- side view: the plane x = ``wall_offset`` from the side wall at x = 0 (the
  camera plane of the analysis, d/2 by default) cuts each grain it meets in a
  disc of radius sqrt(r^2 - (x - x_plane)^2); discs are drawn in (y, z) and
  coloured by the grain's downstream velocity v; the bed and free surface of
  the wall column (from coefficients.json) are drawn over it;
- cross-section: the plane y = ``section_y`` (mid-length by default) cuts the
  grains in discs drawn in (x, z), coloured by the time-averaged local volume
  fraction c of the bin holding the disc's centre (fields.h5), over a faint map
  of c, with the bed z_b(x) and free surface z_s(x) of the analysis.

Frozen base grains (type 2) are grey. Needs the run's analysis
(``granflow dem analyze`` first) for c and the lines.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dem.analysis import sources
from dem.analysis.fields import FieldMap
from dem.analysis.measures import Coefficients
from dem.particles.errors import ParticleDataError
from granflow_io import save_figure

FROZEN_TYPE = 2


def register(group) -> None:
    p = group.add_parser("render", help="a picture of the grains of one frame (side view and cross-section)",
                         description="Draw the grains of one frame at their true size: a side view through the "
                                     "wall plane coloured by velocity and a cross-section coloured by the local "
                                     "volume fraction, with the analysis's bed and free surface. Needs "
                                     "`granflow dem analyze` first.")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder (or a particle file)")
    p.add_argument("--analysis", type=Path, help="folder with fields.h5 and coefficients.json "
                                                 "(default: RUN_DIR, then RUN_DIR/analysis)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, help="frame index (default: the last; negative counts from the end)")
    which.add_argument("--time", type=float, help="the frame nearest this sampled time, s")
    p.add_argument("--wall-offset", type=float, default=0.5,
                   help="side-view plane distance from the wall at x = 0, in diameters (default 0.5)")
    p.add_argument("--section-y", type=float, help="cross-section plane y, in diameters (default: mid-length)")
    p.add_argument("--out", type=Path, help="PNG file (default: ANALYSIS/grains.png)")
    p.set_defaults(handler=render_command)


def _analysis_dir(run_dir: Path, given: Path | None) -> Path:
    base = run_dir if run_dir.is_dir() else run_dir.parent
    for cand in ([given] if given else [base, base / "analysis"]):
        if (cand / "fields.h5").exists() and (cand / "coefficients.json").exists():
            return cand
    where = given or f"{base} or {base / 'analysis'}"
    raise ParticleDataError(f"--analysis: no fields.h5 and coefficients.json in {where}; "
                            f"run `granflow dem analyze {run_dir}` first")


def _pick_frame(frames, frame: int | None, time: float | None) -> int:
    n = frames.n_frames
    if time is not None:
        if not np.isfinite(time):
            raise ParticleDataError(f"--time: {time!r} is not a finite time")
        return int(np.argmin(np.abs(frames.times - time)))
    k = n - 1 if frame is None else frame
    k = k + n if k < 0 else k
    if not 0 <= k < n:
        raise ParticleDataError(f"--frame: {frame} is outside the file's {n} frames (0..{n - 1}, or negative)")
    return k


def _cut_discs(offset_axis, plane, radius, period=None):
    """Indices of spheres a plane cuts and the discs' radii (periodic distance if ``period``)."""
    dist = offset_axis - plane
    if period is not None:
        dist = (dist + 0.5 * period) % period - 0.5 * period
    cut = np.abs(dist) < radius
    return np.flatnonzero(cut), np.sqrt(np.maximum(radius[cut] ** 2 - dist[cut] ** 2, 0.0))


def _discs(ax, centres, radii, values, cmap, norm, frozen):
    """Discs of true size (data units) coloured by ``values``; frozen grains grey."""
    from matplotlib.collections import EllipseCollection

    col = EllipseCollection(2 * radii, 2 * radii, np.zeros(radii.size), units="xy", offsets=centres,
                            offset_transform=ax.transData, cmap=cmap, norm=norm, linewidths=0.2,
                            edgecolors="k")
    col.set_array(np.ma.masked_where(frozen, values))
    col.cmap.set_bad("0.6")
    ax.add_collection(col)
    return col


def render(run_dir, out=None, *, analysis_dir=None, frame=None, time=None, wall_offset=0.5, section_y=None,
           source: sources.SourceSpec | None = None) -> Path:
    """Draw one frame's grains (see the module docstring); returns the PNG path."""
    import matplotlib  # only when a picture is asked for: the CLI starts without it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    frames = sources.open_source(run_dir, source)
    an = _analysis_dir(run_dir, Path(analysis_dir) if analysis_dir else None)
    fm, co = FieldMap.load(an / "fields.h5"), Coefficients.load(an / "coefficients.json")
    geo = fm.geometry
    d, W, L = geo.diameter, geo.width, geo.length
    if not 0 < wall_offset * d < W:
        raise ParticleDataError(f"--wall-offset: {wall_offset:g} d is outside the channel (0, {W / d:.3g}) d")
    y_sec = 0.5 * L if section_y is None else section_y * d
    if not 0 <= y_sec <= L:
        raise ParticleDataError(f"--section-y: {section_y:g} d is outside the channel length [0, {L / d:.3g}] d")
    k = _pick_frame(frames, frame, time)
    fr = next(iter(frames.iter_frames(k, k + 1)))
    pos, vel, r = fr.position / d, fr.velocity, frames.radius / d
    frozen = frames.types == FROZEN_TYPE
    prof = co.profiles
    x_prof = np.asarray(prof["x"], float) / d
    z_s, z_b = np.asarray(prof["z_surface"], float) / d, np.asarray(prof["z_bed"], float) / d
    z_top = max(float(fm.z_edges[-1] / d), float(np.nanmax(pos[:, 2] + r)))

    fig, (side, sec) = plt.subplots(1, 2, figsize=(13, 4.6), gridspec_kw={"width_ratios": [L / d, W / d]})
    # Side view through the wall plane; grains near the periodic ends are drawn on both sides.
    idx, a = _cut_discs(pos[:, 0], wall_offset, r)
    yz = pos[idx][:, [1, 2]]
    near = np.abs(yz[:, 0] - 0.5 * L / d) > 0.5 * L / d - a
    shift = np.where(yz[near, 0] < 0.5 * L / d, L / d, -L / d)
    yz_all = np.vstack([yz, np.column_stack([yz[near, 0] + shift, yz[near, 1]])])
    sel = np.concatenate([idx, idx[near]])
    a_all = np.concatenate([a, a[near]])
    v = vel[sel, 1]
    vmax = float(np.nanmax(np.abs(vel[~frozen, 1]))) if np.any(~frozen) else 1.0
    col = _discs(side, yz_all, a_all, v, "magma", plt.Normalize(min(0.0, float(v.min())), vmax), frozen[sel])
    fig.colorbar(col, ax=side, label="downstream velocity v (m/s)", fraction=0.03)
    wall_col = 0
    for z, style, label in ((z_s[wall_col], "c--", "free surface (wall column)"),
                            (z_b[wall_col], "c:", "bed (wall column)")):
        if np.isfinite(z):
            side.axhline(z, color=style[0], ls=style[1:], lw=1.2, label=label)
    side.set(xlim=(0, L / d), ylim=(0, z_top), aspect="equal", xlabel="y / d (downstream)", ylabel="z / d",
             title=f"side view, plane x = {wall_offset:g} d from the wall")
    side.legend(loc="upper right", fontsize=7)

    # Cross-section at y = y_sec, coloured by the local (time-averaged) volume fraction.
    idx, a = _cut_discs(pos[:, 1], y_sec / d, r, period=L / d)
    xe, ze = fm.x_edges / d, fm.z_edges / d
    c_map = np.asarray(fm.fields["c"], float)
    ix = np.clip(np.searchsorted(xe, pos[idx, 0]) - 1, 0, xe.size - 2)
    iz = np.clip(np.searchsorted(ze, pos[idx, 2]) - 1, 0, ze.size - 2)
    inside = (pos[idx, 2] >= ze[0]) & (pos[idx, 2] <= ze[-1])
    c_local = np.where(inside, c_map[ix, iz], np.nan)
    norm = plt.Normalize(0.0, max(0.64, float(np.nanmax(c_map))))
    sec.pcolormesh(xe, ze, np.ma.masked_invalid(c_map).T, cmap="viridis", norm=norm, alpha=0.3, shading="flat")
    col = _discs(sec, pos[idx][:, [0, 2]], a, c_local, "viridis", norm, frozen[idx] | ~inside)
    fig.colorbar(col, ax=sec, label="local volume fraction c (time average)", fraction=0.08)
    sec.plot(x_prof, z_s, "w--", lw=1.2, label="free surface z_s(x)")
    sec.plot(x_prof, z_b, "w:", lw=1.2, label="bed z_b(x)")
    sec.set(xlim=(0, W / d), ylim=(0, z_top), aspect="equal", xlabel="x / d (across)",
            title=f"cross-section y = {y_sec / d:.3g} d")
    sec.legend(loc="upper right", fontsize=7)
    fig.suptitle(f"{frames.path.name}: frame {k} of {frames.n_frames}, t = {fr.time:.4g} s, "
                 f"d = {d * 1e3:.3g} mm", fontsize=10)
    out = Path(out) if out else an / "grains.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def render_command(args) -> int:
    out = render(args.run_dir, args.out, analysis_dir=args.analysis, frame=args.frame, time=args.time,
                 wall_offset=args.wall_offset, section_y=args.section_y)
    print(f"wrote {out}")
    return 0
