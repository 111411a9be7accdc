"""Draping a membrane segment's lofted mesh over its wrap surfaces at the rest pose (step 3 of
:mod:`shoulder_drake.muscles.mesh`).

Per fibre line, interior nodes are pushed out of the wrap surfaces (onto the surface plus ``clearance``) and
relaxed towards the shortest path (smoothing of the polyline with its span ends held, which minimises
sum |x_{i+1} - x_i|^2, i.e. the taut string with even spacing), by projected red-black SOR (Gauss-Seidel
once it stalls) until nodes stop moving; via points and attachment nodes stay where they are. :func:`drape`
is the numpy reference, :func:`drape_compiled` the same iteration compiled (numba), bit-identical.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles import kernels
from shoulder_drake.muscles.wrap import _TINY, CYLINDER, ELLIPSOID, WrapSet, _to_surface_frame, project_outside

#: Distance left between a draped node and the wrap surface [m]. Small against the
#: millimetre accuracy of bone geometry, large against round-off; it only guarantees that the
#: reference mesh starts out of contact.
DRAPE_CLEARANCE = 1e-4


def drape(points: ArrayLike, fixed: ArrayLike, surfaces: WrapSet, surface_ids: Sequence[int],
          R_WS: ArrayLike, p_WS: ArrayLike, clearance: float = DRAPE_CLEARANCE,
          max_iter: int = 10000, tol: float = 1e-9) -> NDArray[np.float64]:
    """Drape polylines over wrap surfaces: project out, relax towards the taut path, repeat.

    Args:
        points: (n_along, n_lines, 3) polyline nodes (lines along axis 0) [m], world.
        fixed: (n_along,) bool, rows that are held (attachment and via rows).
        surfaces: the wrap surfaces; ``surface_ids`` selects those this segment touches.
        R_WS, p_WS: surface poses at the rest pose (all surfaces of ``surfaces``).
        clearance: distance kept from the surfaces [m].
        max_iter: iteration limit of the relaxation.
        tol: stop when no node moves more than ``tol`` [m] in an iteration.

    Returns:
        (n_along, n_lines, 3) draped nodes [m].
    """
    P = np.array(points, dtype=float)
    fixed = np.asarray(fixed, dtype=bool)
    ids = list(surface_ids)
    if not ids:
        return P
    free = ~fixed
    free[0] = free[-1] = False
    n_along, n_lines = P.shape[:2]
    idx_free = np.flatnonzero(free)

    def project(Q: NDArray, rows: NDArray) -> NDArray:
        pts = Q[rows].reshape(-1, 3)
        for _ in range(2 if len(ids) > 1 else 1):  # repeat for overlapping surfaces
            for s in ids:
                pts = project_outside(pts, np.full(len(pts), s), surfaces, R_WS, p_WS, clearance)
        Q[rows] = pts.reshape(len(rows), n_lines, 3)
        return Q

    # Projected successive over-relaxation, red-black ordering (vectorised): the standard
    # iteration for obstacle problems; omega is the optimal SOR factor of the 1D Laplacian.
    omega = min(1.9, 2.0 / (1.0 + np.sin(np.pi / max(n_along - 1, 2))))
    colours = [idx_free[idx_free % 2 == 0], idx_free[idx_free % 2 == 1]]
    P = project(P, idx_free)
    best, since = np.inf, 0
    patience = max(200, int(0.2 * n_along**2))
    for it in range(max_iter):
        old = P.copy()
        for rows in colours:
            if len(rows):
                P[rows] += omega * (0.5 * (P[rows - 1] + P[rows + 1]) - P[rows])
                P = project(P, rows)
        move = np.abs(P - old).max()
        if move < tol:
            break
        # Over-relaxation can cycle against a projection that is not orthogonal (the
        # ellipsoid's), and a node at the very edge of a contact or between two overlapping
        # surfaces can keep flipping between projections (cycles of micrometres to tenths of
        # a millimetre). So: when the moves have not halved for longer than Gauss-Seidel needs
        # to halve them on this line length (~0.07 n^2 iterations), drop to plain
        # Gauss-Seidel; if that stalls too, stop and clean up below.
        if move < 0.5 * best:
            best, since = move, 0
        else:
            since += 1
            if since > patience or (omega > 1.0 and move < 1e3 * tol):
                if omega == 1.0:
                    break
                omega, best, since = 1.0, move, 0
    for _ in range(10):  # final passes: out of every surface, even where they overlap
        before = P.copy()
        P = project(P, idx_free)
        if np.array_equal(before, P):
            break
    return P


@kernels._inline
def _scaled_gradient(a0, a1, a2, i0, i1, i2):
    """(s, g (3 values), max(|g|, _TINY)) of a surface-frame point a with inverse radii i, as
    :func:`~shoulder_drake.muscles.wrap._geometry` and ``project_outside`` compute them: s = |a i|,
    g = a i i / max(s, _TINY)."""
    b0 = a0 * i0
    b1 = a1 * i1
    b2 = a2 * i2
    sq = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    sq_safe = sq if not sq < _TINY else _TINY
    g0 = b0 * i0 / sq_safe
    g1 = b1 * i1 / sq_safe
    g2 = b2 * i2 / sq_safe
    gam = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    return sq, g0, g1, g2, (gam if not gam < _TINY else _TINY)


def _project_point_loop(P, r, j, s, kind, radii, R_WS, p_WS, clearance):
    """:func:`~shoulder_drake.muscles.wrap.project_outside` of the one point ``P[r, j]`` onto surface ``s``,
    in place: the same floating-point operations in the same order (3-term sums left to right, as numpy's
    reductions over 3 components; ``max(x, _TINY)`` keeping NaN as ``np.maximum`` does), hence bit-equal."""
    x0 = P[r, j, 0]
    x1 = P[r, j, 1]
    x2 = P[r, j, 2]
    p0, p1, p2 = _to_surface_frame(x0, x1, x2, R_WS, p_WS, s)
    r0 = radii[s, 0]
    r1 = radii[s, 1]
    r2 = radii[s, 2]
    cyl = kind[s] == CYLINDER
    i0 = 1.0 / r0
    i1 = 1.0 / r1
    i2 = 0.0 if cyl else 1.0 / r2
    q0 = p0 * i0
    q1 = p1 * i1
    q2 = p2 * i2
    sn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    if not sn < 1.0:  # outside (or NaN): unchanged
        return
    if cyl and abs(p2) > r2:  # beyond a cylinder's ends
        return
    if sn < _TINY:  # at the very centre: along the surface's x axis
        p0 = r0 * _TINY
        p1 = r1 * 0.0
        p2 = r2 * 0.0
        q0 = p0 * i0
        q1 = p1 * i1
        q2 = p2 * i2
        sn = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    scale = 1.0 / (sn if not sn < _TINY else _TINY)
    o0 = p0 * scale
    o1 = p1 * scale
    o2 = p2 if cyl else p2 * scale  # (the numpy path multiplies by 1.0)
    if kind[s] == ELLIPSOID and sn > 0.5:  # Newton steps along the gradient
        a0 = p0
        a1 = p1
        a2 = p2
        for _ in range(4):
            sq, g0, g1, g2, gam = _scaled_gradient(a0, a1, a2, i0, i1, i2)
            f = (1.0 - sq) / (gam * gam)
            a0 = a0 + f * g0
            a1 = a1 + f * g1
            a2 = a2 + f * g2
        b0 = a0 * i0
        b1 = a1 * i1
        b2 = a2 * i2
        sq = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        o0 = a0 / sq
        o1 = a1 / sq
        o2 = a2 / sq
    _, g0, g1, g2, gn = _scaled_gradient(o0, o1, o2, i0, i1, i2)
    w0 = o0 + clearance * (g0 / gn)
    w1 = o1 + clearance * (g1 / gn)
    w2 = o2 + clearance * (g2 / gn)
    P[r, j, 0] = R_WS[s, 0, 0] * w0 + R_WS[s, 0, 1] * w1 + R_WS[s, 0, 2] * w2 + p_WS[s, 0]  # R new_S + p
    P[r, j, 1] = R_WS[s, 1, 0] * w0 + R_WS[s, 1, 1] * w1 + R_WS[s, 1, 2] * w2 + p_WS[s, 1]
    P[r, j, 2] = R_WS[s, 2, 0] * w0 + R_WS[s, 2, 1] * w1 + R_WS[s, 2, 2] * w2 + p_WS[s, 2]


def _drape_loop(P, idx_free, even, odd, seq, kind, radii, R_WS, p_WS, clearance, omega, patience, max_iter,
                tol):
    """The iteration of :func:`drape` on ``P`` (n_along, n_lines, 3), in place, point by point (compiled):
    each node's SOR update and projections (``seq``: the surfaces in the order :func:`drape`'s ``project``
    applies them) are those of the numpy path, in the same order; a node depends only on its neighbours of the
    other colour, so interleaving rows changes nothing. Returns P."""
    n_lines = P.shape[1]
    for r in idx_free:
        for j in range(n_lines):
            for s in seq:
                _project_point(P, r, j, s, kind, radii, R_WS, p_WS, clearance)
    old = np.empty_like(P)
    best = np.inf
    since = 0
    for _ in range(max_iter):
        old[:] = P
        for rows in (even, odd):
            for r in rows:
                for j in range(n_lines):
                    for k in range(3):
                        x = P[r, j, k]
                        P[r, j, k] = x + omega * (0.5 * (P[r - 1, j, k] + P[r + 1, j, k]) - x)
                for j in range(n_lines):
                    for s in seq:
                        _project_point(P, r, j, s, kind, radii, R_WS, p_WS, clearance)
        move = 0.0  # np.abs(P - old).max(), NaN propagated
        for i in range(P.shape[0]):
            for j in range(n_lines):
                for k in range(3):
                    d = abs(P[i, j, k] - old[i, j, k])
                    if d > move or d != d:
                        move = d
        if move < tol:
            break
        if move < 0.5 * best:
            best = move
            since = 0
        else:
            since += 1
            if since > patience or (omega > 1.0 and move < 1e3 * tol):
                if omega == 1.0:
                    break
                omega = 1.0
                best = move
                since = 0
    for _ in range(10):
        old[:] = P
        for r in idx_free:
            for j in range(n_lines):
                for s in seq:
                    _project_point(P, r, j, s, kind, radii, R_WS, p_WS, clearance)
        same = True
        for i in range(P.shape[0]):
            for j in range(n_lines):
                for k in range(3):
                    if not old[i, j, k] == P[i, j, k]:
                        same = False
        if same:
            break
    return P


def _compile(f):
    # error_model="numpy": IEEE division (inf/NaN, as numpy) instead of ZeroDivisionError.
    return (kernels.numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(f)
            if kernels.numba is not None else f)


_project_point = _compile(_project_point_loop)
_drape_kernel = _compile(_drape_loop)


def drape_compiled(points: ArrayLike, fixed: ArrayLike, surfaces: WrapSet, surface_ids: Sequence[int],
                   R_WS: ArrayLike, p_WS: ArrayLike, clearance: float = DRAPE_CLEARANCE,
                   max_iter: int = 10000, tol: float = 1e-9) -> NDArray[np.float64]:
    """:func:`drape`, compiled (numba): the same result bit for bit, some hundred times faster.

    The whole iteration runs in one compiled loop over the nodes (:func:`_drape_loop`), performing the
    floating-point operations of :func:`drape` and :func:`~shoulder_drake.muscles.wrap.project_outside` in
    the same order (no fastmath) and stopping at the same iteration. Without numba (or with
    ``SHOULDER_DRAKE_NUMBA=0``, :data:`~shoulder_drake.muscles.kernels.AVAILABLE`) it is :func:`drape`.
    The first call compiles the kernel (a few seconds), cached beside this file.

    Args and returns: as for :func:`drape`.
    """
    if not kernels.AVAILABLE:
        return drape(points, fixed, surfaces, surface_ids, R_WS, p_WS, clearance, max_iter, tol)
    P = np.array(points, dtype=float, order="C")
    fixed = np.asarray(fixed, dtype=bool)
    ids = list(surface_ids)
    if not ids:
        return P
    if clearance < 0.0:  # the checks of project_outside
        raise ValueError(f"clearance must be >= 0, got {clearance}")
    R = np.ascontiguousarray(np.asarray(R_WS, dtype=float).reshape(-1, 3, 3))
    p = np.ascontiguousarray(np.asarray(p_WS, dtype=float).reshape(-1, 3))
    if len(R) != len(surfaces) or len(p) != len(surfaces):
        raise ValueError(f"R_WS/p_WS must hold one pose per surface ({len(surfaces)}), "
                         f"got {len(R)}/{len(p)}")
    free = ~fixed
    free[0] = free[-1] = False
    n_along = P.shape[0]
    idx_free = np.flatnonzero(free).astype(np.int64)
    if not len(idx_free) or P.shape[1] == 0:
        return drape(P, fixed, surfaces, ids, R_WS, p_WS, clearance, max_iter, tol)
    if min(ids) < 0 or max(ids) >= len(surfaces):
        raise ValueError("surface index out of range")
    seq = np.array(ids * (2 if len(ids) > 1 else 1), dtype=np.int64)  # drape's project: twice if overlapping
    omega = min(1.9, 2.0 / (1.0 + np.sin(np.pi / max(n_along - 1, 2))))
    patience = max(200, int(0.2 * n_along**2))
    return _drape_kernel(P, idx_free, idx_free[idx_free % 2 == 0], idx_free[idx_free % 2 == 1], seq,
                         np.ascontiguousarray(surfaces.kind, dtype=np.int64),
                         np.ascontiguousarray(surfaces.radii, dtype=float), R, p, float(clearance),
                         float(omega), int(patience), int(max_iter), float(tol))
