"""The compiled bicubic splines behind :class:`~slcli.scenario.terrain.surfaces.HeightMapTerrain`
and :class:`~slcli.scenario.terrain.surfaces.MappedTerrain`: value, gradient and Hessian of a
spline (FITPACK's knots and coefficients) at many points, and of a terrain composed with a
coordinate map by the chain rule. Rows of the outputs: (h, h_x, h_y, h_xx, h_xy, h_yy)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _cubic_basis(t: np.ndarray, x: float, ders: np.ndarray, work: np.ndarray) -> int:
    """The 4 cubic B-splines of knots ``t`` that are non-zero at x, and their first and second
    derivatives, into ``ders`` (3, 4); returns the knot span (The NURBS Book, algorithms A2.1 and
    A2.3). ``x`` must lie in [t[3], t[n]], n the number of coefficients; ``work`` is scratch
    space (4, 4), (2, 4), (2, 4) stacked as (8, 4)."""
    n = t.size - 4
    if x >= t[n]:
        span = n - 1
    else:
        lo, hi = 3, n
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if x < t[mid]:
                hi = mid
            else:
                lo = mid
        span = lo
    ndu, a = work[:4], work[4:6]
    left, right = work[6], work[7]
    ndu[0, 0] = 1.0
    for j in range(1, 4):
        left[j] = x - t[span + 1 - j]
        right[j] = t[span + j] - x
        saved = 0.0
        for r in range(j):
            ndu[j, r] = right[r + 1] + left[j - r]
            temp = ndu[r, j - 1] / ndu[j, r]
            ndu[r, j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j, j] = saved
    for j in range(4):
        ders[0, j] = ndu[j, 3]
    for r in range(4):
        s1, s2 = 0, 1
        a[0, 0] = 1.0
        for k in range(1, 3):
            d = 0.0
            rk, pk = r - k, 3 - k
            if r >= k:
                a[s2, 0] = a[s1, 0] / ndu[pk + 1, rk]
                d = a[s2, 0] * ndu[rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else 3 - r
            for j in range(j1, j2 + 1):
                a[s2, j] = (a[s1, j] - a[s1, j - 1]) / ndu[pk + 1, rk + j]
                d += a[s2, j] * ndu[rk + j, pk]
            if r <= pk:
                a[s2, k] = -a[s1, k - 1] / ndu[pk + 1, r]
                d += a[s2, k] * ndu[r, pk]
            ders[k, r] = d
            s1, s2 = s2, s1
    for j in range(4):
        ders[1, j] *= 3.0
        ders[2, j] *= 6.0
    return span


@njit(cache=True)
def _bicubic(
    tx: np.ndarray, ty: np.ndarray, c: np.ndarray, x: float, y: float, work: np.ndarray,
    out: np.ndarray,
) -> None:  # fmt: skip
    """Bicubic spline (knots tx, ty; coefficients c, x-major) at (x, y), clamped to the knots'
    range (derivatives across a clamped edge are zero): out = h, h_x, h_y, h_xx, h_xy, h_yy.
    ``work`` is scratch space (14, 4)."""
    nx, ny = tx.size - 4, ty.size - 4
    inside_x = tx[3] <= x <= tx[nx]
    inside_y = ty[3] <= y <= ty[ny]
    bx, by = work[:3], work[3:6]
    i = _cubic_basis(tx, min(max(x, tx[3]), tx[nx]), bx, work[6:])
    j = _cubic_basis(ty, min(max(y, ty[3]), ty[ny]), by, work[6:])
    for k in range(6):
        out[k] = 0.0
    for a in range(4):
        row = (i - 3 + a) * ny + j - 3
        for b in range(4):
            coef = c[row + b]
            out[0] += bx[0, a] * by[0, b] * coef
            out[1] += bx[1, a] * by[0, b] * coef
            out[2] += bx[0, a] * by[1, b] * coef
            out[3] += bx[2, a] * by[0, b] * coef
            out[4] += bx[1, a] * by[1, b] * coef
            out[5] += bx[0, a] * by[2, b] * coef
    if not inside_x:
        out[1], out[3], out[4] = 0.0, 0.0, 0.0
    if not inside_y:
        out[2], out[5], out[4] = 0.0, 0.0, 0.0


@njit(cache=True)
def spline_eval(
    tx: np.ndarray, ty: np.ndarray, c: np.ndarray, px: np.ndarray, py: np.ndarray, out: np.ndarray
) -> None:
    """HeightMapTerrain at points (px, py): rows of out = h, h_x, h_y, h_xx, h_xy, h_yy (compiled:
    the allocation evaluates the terrain under each quadrotor in every SQP iteration)."""
    work = np.empty((14, 4))
    for n in range(px.size):
        _bicubic(tx, ty, c, px[n], py[n], work, out[n])


@njit(cache=True)
def mapped_eval(
    base_tx: np.ndarray, base_ty: np.ndarray, base_c: np.ndarray,
    u_tx: np.ndarray, u_ty: np.ndarray, u_c: np.ndarray,
    v_tx: np.ndarray, v_ty: np.ndarray, v_c: np.ndarray,
    px: np.ndarray, py: np.ndarray, order: int, out: np.ndarray,
) -> None:  # fmt: skip
    """MappedTerrain at points (px, py), the chain rule of its docstring; rows as spline_eval."""
    work = np.empty((14, 4))
    fu = np.empty(6)
    fv = np.empty(6)
    fb = np.empty(6)
    for n in range(px.size):
        _bicubic(u_tx, u_ty, u_c, px[n], py[n], work, fu)
        _bicubic(v_tx, v_ty, v_c, px[n], py[n], work, fv)
        _bicubic(base_tx, base_ty, base_c, fu[0], fv[0], work, fb)
        row = out[n]
        row[0] = fb[0]
        if order >= 1:  # grad h = J^T grad b, J = [[u_x, u_y], [v_x, v_y]]
            row[1] = fu[1] * fb[1] + fv[1] * fb[2]
            row[2] = fu[2] * fb[1] + fv[2] * fb[2]
        if order >= 2:  # J^T H_b J + b_u H_u + b_v H_v
            ux, uy, vx, vy = fu[1], fu[2], fv[1], fv[2]
            buu, buv, bvv = fb[3], fb[4], fb[5]
            row[3] = ux * (buu * ux + buv * vx) + vx * (buv * ux + bvv * vx)
            row[3] += fb[1] * fu[3] + fb[2] * fv[3]
            row[4] = ux * (buu * uy + buv * vy) + vx * (buv * uy + bvv * vy)
            row[4] += fb[1] * fu[4] + fb[2] * fv[4]
            row[5] = uy * (buu * uy + buv * vy) + vy * (buv * uy + bvv * vy)
            row[5] += fb[1] * fu[5] + fb[2] * fv[5]
