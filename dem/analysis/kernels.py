"""numba kernels for coarse-graining particles onto cross-section bins.

Arrays and floats only: no files, no validation (dem/analysis/fields.py does that).

Geometry of the weights
-----------------------
Bins are rectangles in the cross-section (x across the width, z normal to
the bed) that extend over the sampling window along the flow (y). The weight
of sphere i in bin b is the fraction of the sphere's volume inside the bin:

    w_ib = f_y(i) * V(sphere_i  ∩  [x_lo, x_hi] x R x [z_lo, z_hi]) / V_i

The cross-section part is exact: the volume a sphere shares with an
infinite rectangular prism along y has a closed form (``_corner``, below),
combined over the four corners of the rectangle by inclusion-exclusion.
``f_y`` is the exact fraction of the sphere inside the y window (a spherical
slab). When the window is the whole periodic length, f_y = 1 and the
weights are exact. With a shorter window (a weir region excluded) the two
factors are treated as independent, which is exact for the total volume in
the window and approximate only for the few spheres cut by the window ends.

Because the weights of a sphere sum to f_y over all bins (telescoping sums
of the corner function), the integral of the volume fraction over the bins
equals the particles' volume in the window to round-off, including bins cut
by the side walls and the base.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = math.pi


@njit(cache=True, inline="always", error_model="python")
def _corner_pos(a, b, R):
    """Integral of sqrt(R^2 - x^2 - z^2)_+ over 0 <= x <= a, 0 <= z <= b (a, b >= 0).

    Twice this is the volume of {sphere of radius R at the origin} ∩ {0<x<a,
    0<z<b, any y}. Derived by integrating the circle-segment area in z in
    closed form and then x by parts; checked against quadrature in the tests.
    """
    if a <= 0.0 or b <= 0.0:
        return 0.0
    R2 = R * R
    # Fast paths: an edge beyond the sphere leaves a half spherical slab.
    if a >= R:
        if b >= R:
            return _PI * R2 * R / 6.0
        return 0.25 * _PI * (R2 * b - b * b * b / 3.0)
    if b >= R:
        return 0.25 * _PI * (R2 * a - a * a * a / 3.0)
    if a * a + b * b > R2:
        # Corner outside the circle: full-height strip up to x0, where the
        # inner integral reaches the circle, then quarter-disc slices.
        x0 = math.sqrt(max(R2 - b * b, 0.0))
        tail = 0.25 * _PI * (R2 * (a - x0) - (a * a * a - x0 * x0 * x0) / 3.0)
        return _corner_inside(x0, b, R) + tail
    return _corner_inside(a, b, R)


@njit(cache=True, inline="always", error_model="python")
def _corner_inside(a, b, R):
    # Valid for a, b >= 0 with a^2 + b^2 <= R^2.
    if a <= 0.0 or b <= 0.0:
        return 0.0
    R2 = R * R
    k2 = R2 - b * b
    q2 = R2 - a * a - b * b
    q = math.sqrt(q2) if q2 > 0.0 else 0.0
    # asin(a / sqrt(R^2 - b^2)) and asin(b / sqrt(R^2 - a^2)) written as atan2 with the
    # same q: exact (pi/2) on the circle, where asin would lose half the digits.
    asin_ak = math.atan2(a, q)
    asin_bc = math.atan2(b, q)
    first = 0.5 * b * (a * q + k2 * asin_ak)
    boundary = (R2 * a - a * a * a / 3.0) * asin_bc
    rest = b * (k2 / 6.0 * asin_ak - a * q / 6.0 - 2.0 * R2 / 3.0 * asin_ak) \
        + 2.0 * R2 * R / 3.0 * math.atan2(a * b, R * q)
    return 0.5 * (first + boundary - rest)


@njit(cache=True, inline="always", error_model="python")
def corner(a, b, R):
    """Signed corner integral: odd in a and in b, so rectangles combine by inclusion-exclusion."""
    sa = 1.0 if a >= 0.0 else -1.0
    sb = 1.0 if b >= 0.0 else -1.0
    return sa * sb * _corner_pos(abs(a), abs(b), R)


@njit(cache=True, inline="always", error_model="python")
def slab_fraction(lo, hi, R):
    """Fraction of a sphere's volume (centre 0, radius R) with lo < y < hi."""
    lo = min(max(lo, -R), R)
    hi = min(max(hi, -R), R)
    if hi <= lo:
        return 0.0
    # Cumulative volume of a sphere below y: pi (R^2 y - y^3/3) + 2 pi R^3 / 3.
    v = _PI * (R * R * (hi - lo) - (hi * hi * hi - lo * lo * lo) / 3.0)
    return v / (4.0 / 3.0 * _PI * R * R * R)


@njit(cache=True, error_model="python")
def rect_volume(x1, x2, z1, z2, R):
    """Exact volume a sphere at the origin shares with [x1,x2] x R x [z1,z2]."""
    return 2.0 * (corner(x2, z2, R) - corner(x1, z2, R) - corner(x2, z1, R) + corner(x1, z1, R))


@njit(cache=True, inline="always", error_model="python")
def _window_fraction(y, R, y_lo, y_len, period):
    # Fraction of a sphere centred at y inside [y_lo, y_lo + y_len] in a
    # periodic direction of length `period` (nearest images only).
    yy = (y - y_lo) % period
    f = slab_fraction(-yy, y_len - yy, R)
    if yy + R > period:  # the part beyond the period wraps to the window start
        f += slab_fraction(period - yy, period - yy + y_len, R)
    if yy - R < 0.0 and y_len + R > period:  # the part below 0 wraps to the window end
        f += slab_fraction(-yy - period, y_len - yy - period, R)
    return f


@njit(cache=True, inline="always", error_model="python")
def _reference(ref_z, ref_v, ref_n, i, z, a):
    """Component a of column i's mean velocity at height z: piecewise linear through the points
    (ref_z[i, j], ref_v[i, j, a]), j < ref_n[i], extended linearly beyond the end points."""
    n = ref_n[i]
    if n == 0:
        return 0.0
    if n == 1:
        return ref_v[i, 0, a]
    j = 0
    while j < n - 2 and z > ref_z[i, j + 1]:
        j += 1
    z1 = ref_z[i, j]
    z2 = ref_z[i, j + 1]
    f = (z - z1) / (z2 - z1) if z2 != z1 else 0.0
    return ref_v[i, j, a] + f * (ref_v[i, j + 1, a] - ref_v[i, j, a])


@njit(cache=True, error_model="python")
def bin_frame(pos, vel, radius, mass, stress, select, x0, dx, nx, z0, dz, nz,
              y_lo, y_len, period, x_periodic, second, with_stress,
              vol, msum, mom, mom2, sts, mz, fluct, ref_z, ref_v, ref_n):
    """Add one frame's particles to the bin sums (in place).

    Parameters (all arrays C-contiguous float64 unless said)
    ----------
    pos, vel : (N, 3); radius, mass : (N,); stress : (N, 6) or (1, 6) unused
    select : (N,) uint8, 1 = include the particle
    x0, dx, nx, z0, dz, nz : uniform bins [x0 + i dx, x0 + (i+1) dx] etc.
    y_lo, y_len, period : sampling window along y and the periodic length
    x_periodic : the width is periodic (no side walls): bins wrap in x
    second : also accumulate second moments of velocity (temperature, kinetic stress)
    with_stress : also accumulate per-atom stress
    vol (nx,nz) : sum of w V_i (m^3); msum (nx,nz) : sum of w m_i (kg)
    mom (nx,nz,3) : sum of w m_i v_i; mom2 (nx,nz,6) : sum of w m_i v_a v_b
    (xx yy zz xy xz yz); sts (nx,nz,6) : sum of w S_i; mz (nx,nz) : sum of w m_i z_i
    fluct : the second moments are of v_i - V(z_i), V the reference profile of the column
        (``_reference``: ref_z (nx, m) heights, ref_v (nx, m, 3) velocities, ref_n (nx,) int64
        points per column), so fluctuations are taken about the mean at each grain's own height

    Returns the particle volume that fell outside the bins (m^3), so the
    caller can check that the bins cover the material.
    """
    n = pos.shape[0]
    outside = 0.0
    tmpx = np.empty(64)
    tmpz = np.empty(64)
    grid = np.empty((64, 64))
    for p in range(n):
        if select[p] == 0:
            continue
        R = radius[p]
        fy = _window_fraction(pos[p, 1], R, y_lo, y_len, period)
        if fy <= 0.0:
            continue
        Vp = 4.0 / 3.0 * _PI * R * R * R
        xc = pos[p, 0]
        zc = pos[p, 2]
        i_lo = int(math.floor((xc - R - x0) / dx))
        i_hi = int(math.floor((xc + R - x0) / dx))
        k_lo = int(math.floor((zc - R - z0) / dz))
        k_hi = int(math.floor((zc + R - z0) / dz))
        ni = i_hi - i_lo + 2
        nk = k_hi - k_lo + 2
        if ni > 64 or nk > 64:
            continue  # caller guarantees bins >= a fraction of d; never reached
        # Edge coordinates relative to the centre, clipped to the sphere.
        for a in range(ni):
            e = x0 + (i_lo + a) * dx - xc
            tmpx[a] = min(max(e, -R), R)
        for c in range(nk):
            e = z0 + (k_lo + c) * dz - zc
            tmpz[c] = min(max(e, -R), R)
        # Corner integrals at every edge crossing, each computed once.
        for a in range(ni):
            for c in range(nk):
                grid[a, c] = corner(tmpx[a], tmpz[c], R)
        scale = fy / Vp  # weight per unit shared volume
        inside = 0.0
        m = mass[p]
        vx = vel[p, 0]
        vy = vel[p, 1]
        vz = vel[p, 2]
        for a in range(ni - 1):
            i = i_lo + a
            if x_periodic:
                i = i % nx
            elif i < 0 or i >= nx:
                continue
            for c in range(nk - 1):
                k = k_lo + c
                if k < 0 or k >= nz:
                    continue
                v = 2.0 * (grid[a + 1, c + 1] - grid[a, c + 1] - grid[a + 1, c] + grid[a, c])
                if v <= 0.0:
                    continue
                w = v * scale
                inside += w
                vol[i, k] += w * Vp
                wm = w * m
                msum[i, k] += wm
                mom[i, k, 0] += wm * vx
                mom[i, k, 1] += wm * vy
                mom[i, k, 2] += wm * vz
                mz[i, k] += wm * zc
                if second:
                    ux = vx
                    uy = vy
                    uz = vz
                    if fluct:
                        ux = vx - _reference(ref_z, ref_v, ref_n, i, zc, 0)
                        uy = vy - _reference(ref_z, ref_v, ref_n, i, zc, 1)
                        uz = vz - _reference(ref_z, ref_v, ref_n, i, zc, 2)
                    mom2[i, k, 0] += wm * ux * ux
                    mom2[i, k, 1] += wm * uy * uy
                    mom2[i, k, 2] += wm * uz * uz
                    mom2[i, k, 3] += wm * ux * uy
                    mom2[i, k, 4] += wm * ux * uz
                    mom2[i, k, 5] += wm * uy * uz
                if with_stress:
                    for q in range(6):
                        sts[i, k, q] += w * stress[p, q]
        outside += (fy - inside) * Vp
    return outside


@njit(cache=True, inline="always", error_model="python")
def _strip_area(r, lo, hi):
    """Area of a disc (radius r, centre 0) with lo < z < hi."""
    lo = min(max(lo, -r), r)
    hi = min(max(hi, -r), r)
    if hi <= lo:
        return 0.0
    return _disc_primitive(hi, r) - _disc_primitive(lo, r)


@njit(cache=True, inline="always", error_model="python")
def _disc_primitive(t, r):
    # d/dt of this is the chord length 2 sqrt(r^2 - t^2).
    return t * math.sqrt(max(r * r - t * t, 0.0)) + r * r * math.asin(min(max(t / r, -1.0), 1.0))


@njit(cache=True, error_model="python")
def plane_area(pos, radius, select, plane_x, z0, dz, nz, y_lo, y_len, period, area):
    """Add the area of the discs cut from the spheres by the plane x = plane_x.

    This is what a camera looking through the side wall sees at a set
    distance from it. ``area`` (nz,) accumulates, per z bin, the disc area
    inside the bin (m^2): exact in z; a disc cut by an end of the y window
    counts by the fraction of its diameter inside the window.
    """
    n = pos.shape[0]
    for p in range(n):
        if select[p] == 0:
            continue
        R = radius[p]
        dxp = pos[p, 0] - plane_x
        if dxp >= R or dxp <= -R:
            continue
        r = math.sqrt(R * R - dxp * dxp)
        # y window: the fraction of the disc's area inside, approximated by
        # the fraction of its diameter (only discs cut by a window end differ).
        yy = (pos[p, 1] - y_lo) % period
        fy = 0.0
        for shift in (0.0, -period, period):
            c = yy + shift
            lo = max(c - r, 0.0)
            hi = min(c + r, y_len)
            if hi > lo:
                fy += (hi - lo) / (2.0 * r)
        if fy <= 0.0:
            continue
        zc = pos[p, 2]
        k_lo = int(math.floor((zc - r - z0) / dz))
        k_hi = int(math.floor((zc + r - z0) / dz))
        for k in range(max(k_lo, 0), min(k_hi, nz - 1) + 1):
            zl = z0 + k * dz - zc
            area[k] += fy * _strip_area(r, zl, zl + dz)


def warm_up() -> None:
    """Compile (or load from cache) every kernel once; cheap after the first call."""
    pos = np.array([[0.5, 0.5, 0.5]])
    vel = np.zeros((1, 3))
    r = np.array([0.3])
    m = np.array([1.0])
    sel = np.ones(1, dtype=np.uint8)
    st = np.zeros((1, 6))
    vol = np.zeros((2, 2))
    ms = np.zeros((2, 2))
    mom = np.zeros((2, 2, 3))
    mom2 = np.zeros((2, 2, 6))
    sts = np.zeros((2, 2, 6))
    bin_frame(pos, vel, r, m, st, sel, 0.0, 0.5, 2, 0.0, 0.5, 2, 0.0, 1.0, 1.0, False, True, True, vol, ms, mom, mom2, sts,
              np.zeros((2, 2)), True, np.zeros((2, 2)), np.zeros((2, 2, 3)), np.zeros(2, dtype=np.int64))
    plane_area(pos, r, sel, 0.5, 0.0, 0.5, 2, 0.0, 1.0, 1.0, np.zeros(2))
