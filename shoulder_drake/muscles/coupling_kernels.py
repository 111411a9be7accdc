"""Compiled parts of the coupling lines (:meth:`shoulder_drake.muscles.coupling.CouplingModel.lines`): the
halving of each attachment and contact patch along its longest spread and the sums of each half into one
block, as loops over the points; the blocks' positive parts and their sum per bone as at most six lines
(:func:`positive_part`, :func:`per_body`).

The numpy functions in :mod:`shoulder_drake.muscles.coupling` (``_group_weights``, ``_group_means``,
``_halves``, ``_lump``) are the reference: these loops perform their floating-point operations in the same
order, so the two agree bit for bit (``tests/muscles/test_coupling_kernels.py``): ``np.bincount`` sums per
bin in index order from 0.0, ``np.trace`` of a 3 x 3 block is ``(b00 + b11) + b22``, ``np.maximum`` keeps a
NaN, the weighted moment of a point is ``(w d_i) d_j``. The principal axis of each patch (a batched
``numpy.linalg.eigh``) is computed between the two kernels, by numpy, as in the reference. Each call of the
reference costs tens of microseconds of numpy overhead on arrays of a few hundred points; the loops cost a
few microseconds.

:func:`positive_part` and :func:`per_body` do what ``coupling._positive_part`` and ``coupling._per_body_numpy``
do, with the same formulas, but their small matrix products and eigen-decompositions are loops and LAPACK
calls of their own, so they agree with the reference to rounding (~1e-15 relative), not bit for bit; the
lines of a bone with repeated stiffness modes may differ, their spatial stiffness and force do not.
"""

from __future__ import annotations

import math

import numpy as np

from shoulder_drake.muscles import kernels


def _njit(f):
    # error_model="numpy": IEEE division (inf/NaN, as numpy) instead of ZeroDivisionError.
    return kernels.numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(f) \
        if kernels.numba is not None else f


@_njit
def _weights(group, G, blocks):
    """``_group_weights``: max(trace, 0) of each block, or 1 in a group whose traces sum to <= 0."""
    n = group.shape[0]
    w = np.empty(n)
    for i in range(n):
        t = (blocks[i, 0, 0] + blocks[i, 1, 1]) + blocks[i, 2, 2]
        w[i] = t if (t != t or t > 0.0) else 0.0  # np.maximum(t, 0.0): NaN stays NaN
    total = np.zeros(G)
    for i in range(n):
        total[group[i]] += w[i]
    for i in range(n):
        if total[group[i]] <= 0.0:
            w[i] = 1.0
    return w


@_njit
def _means(group, G, w, points):
    """``_group_means`` of one (n, 3) array: Σ w q / Σ w per group."""
    n = group.shape[0]
    wsum = np.zeros(G)
    s = np.zeros((G, 3))
    for i in range(n):
        wsum[group[i]] += w[i]
    for k in range(3):
        for i in range(n):
            s[group[i], k] += w[i] * points[i, k]
    for g in range(G):
        for k in range(3):
            s[g, k] = s[g, k] / wsum[g]
    return s


@_njit
def halves_moments(group, G, points, blocks):
    """The first half of ``_halves``: each point's offset d from its group's weighted centroid, and each
    group's second moment Σ w d dᵀ (G, 3, 3), whose principal axis splits the group."""
    n = group.shape[0]
    w = _weights(group, G, blocks)
    mean = _means(group, G, w, points)
    d = np.empty((n, 3))
    for i in range(n):
        g = group[i]
        for k in range(3):
            d[i, k] = points[i, k] - mean[g, k]
    C = np.zeros((G, 3, 3))
    for i in range(n):
        g = group[i]
        for a in range(3):
            wa = w[i] * d[i, a]
            for b in range(3):
                C[g, a, b] += wa * d[i, b]
    return d, C


@_njit
def split_lump(group, G, points, velocities, blocks, d, axis):
    """The rest of ``_halves`` and ``_lump``: the side of each point along its group's ``axis`` (G, 3),
    the new groups ``2 group + side`` numbered in increasing order (``np.unique``), and each new group's
    weighted centroid, its velocity and the sum of its blocks.

    Returns (first point of each new group, new group of each point, centroids, velocities, blocks)."""
    n = group.shape[0]
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        a = axis[group[i]]
        s = (d[i, 0] * a[0] + d[i, 1] * a[1]) + d[i, 2] * a[2]
        key[i] = 2 * group[i] + (1 if s > 0.0 else 0)
    rank = -np.ones(2 * G, dtype=np.int64)
    for i in range(n):
        rank[key[i]] = 0
    G2 = 0
    for k in range(2 * G):
        if rank[k] >= 0:
            rank[k] = G2
            G2 += 1
    first = -np.ones(G2, dtype=np.int64)
    new = np.empty(n, dtype=np.int64)
    for i in range(n):
        g = rank[key[i]]
        new[i] = g
        if first[g] < 0:
            first[g] = i
    w = _weights(new, G2, blocks)
    centroid = _means(new, G2, w, points)
    velocity = _means(new, G2, w, velocities)
    K = np.zeros((G2, 3, 3))
    for i in range(n):
        g = new[i]
        for a in range(3):
            for b in range(3):
                K[g, a, b] += blocks[i, a, b]
    return first, new, centroid, velocity, K


def halve_and_lump(group: np.ndarray, G: int, points: np.ndarray, velocities: np.ndarray, blocks: np.ndarray):
    """``_halves`` then ``_lump`` (:mod:`shoulder_drake.muscles.coupling`), compiled.

    Returns (first point of each half, centroids (H, 3), velocities (H, 3), summed blocks (H, 3, 3))."""
    group = np.ascontiguousarray(group, dtype=np.int64)
    points = np.ascontiguousarray(points, dtype=float)
    velocities = np.ascontiguousarray(velocities, dtype=float)
    blocks = np.ascontiguousarray(blocks, dtype=float)
    d, C = halves_moments(group, G, points, blocks)
    axis = np.ascontiguousarray(np.linalg.eigh(C)[1][:, :, -1])
    first, _, centroid, velocity, K = split_lump(group, G, points, velocities, blocks, d, axis)
    return first, centroid, velocity, K


def zero_diagonal_basis_loop(C):
    """An orthogonal Q with Qᵀ C Q of zero diagonal, for a symmetric C of (near) zero trace: plane rotations,
    each zeroing one diagonal entry against one of the other sign (the last entry is then the trace).
    Compiled (numba) where available: C is at most 6 x 6, where numpy's per-call overhead is the whole cost."""
    n = C.shape[0]
    A = C.copy()
    Q = np.eye(n)
    done = np.zeros(n, dtype=np.bool_)
    scale = 0.0
    for r in range(n):
        for c in range(n):
            scale = max(scale, abs(C[r, c]))
    for _ in range(n - 1):
        i = j = -1
        for t in range(n):
            if not done[t]:
                if i < 0 or A[t, t] > A[i, i]:
                    i = t
                if j < 0 or A[t, t] < A[j, j]:
                    j = t
        a, dd, bb = A[i, i], A[j, j], A[i, j]
        if a <= 1e-15 * scale or dd >= -1e-15 * scale:
            break  # what is left is zero (to rounding)
        # new A_ii = a cos² + 2 bb cos sin + dd sin² = 0: t = tan θ solves a + 2 bb t + dd t² = 0 (a dd < 0)
        disc = math.sqrt(bb * bb - a * dd)
        t1, t2 = (-bb + disc) / dd, (-bb - disc) / dd
        tt = t1 if abs(t1) <= abs(t2) else t2
        co = 1.0 / math.sqrt(1.0 + tt * tt)
        si = tt * co
        # basis vector i -> co e_i + si e_j, j -> -si e_i + co e_j: the columns of A and Q, then A's rows
        for r in range(n):
            ci, cj = A[r, i], A[r, j]
            A[r, i], A[r, j] = co * ci + si * cj, co * cj - si * ci
            ci, cj = Q[r, i], Q[r, j]
            Q[r, i], Q[r, j] = co * ci + si * cj, co * cj - si * ci
        for c in range(n):
            ri, rj = A[i, c], A[j, c]
            A[i, c], A[j, c] = co * ri + si * rj, co * rj - si * ri
        done[i] = True
    return Q


zero_diagonal_basis = _njit(zero_diagonal_basis_loop)


@_njit
def positive_part(K, h, min_line_mass):
    """``coupling._positive_part``: (n, 3, 3) each symmetric block's eigen-directions with h² k above
    ``min_line_mass``, V diag(w) Vᵀ."""
    n = K.shape[0]
    out = np.zeros((n, 3, 3))
    hh = h * h
    for i in range(n):
        w, V = np.linalg.eigh(K[i])
        for q in range(3):
            wq = w[q] if w[q] * hh > min_line_mass else 0.0
            if wq == 0.0:
                continue
            for a in range(3):
                va = V[a, q] * wq
                for b in range(3):
                    out[i, a, b] += va * V[b, q]
    return out


@_njit
def _cross_into(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_njit
def per_body(body, p, v, K, rel_floor):
    """``coupling._per_body_numpy``: the PSD blocks ``K`` (n, 3, 3) at points ``p`` (n, 3) of bones ``body``,
    moving at ``v``, as at most six lines per bone. Returns (body, p, e, k, v) of the lines and -1, or the
    first bone with a mode without force (a pure couple, which no line can carry) and empty arrays."""
    n = body.shape[0]
    w = np.empty(n)
    for i in range(n):
        w[i] = (K[i, 0, 0] + K[i, 1, 1]) + K[i, 2, 2]
    use = np.flatnonzero(w > 0.0)
    bodies = np.unique(body[use])
    B = bodies.shape[0]
    inv = np.searchsorted(bodies, body[use])
    wsum = np.zeros(B)
    c = np.zeros((B, 3))
    for t in range(use.shape[0]):
        i, b = use[t], inv[t]
        wsum[b] += w[i]
        for k in range(3):
            c[b, k] += w[i] * p[i, k]
    for b in range(B):
        for k in range(3):
            c[b, k] /= wsum[b]
    r2 = np.zeros(B)
    r = np.empty((use.shape[0], 3))
    for t in range(use.shape[0]):
        i, b = use[t], inv[t]
        for k in range(3):
            r[t, k] = p[i, k] - c[b, k]
        r2[b] += w[i] * (r[t, 0] * r[t, 0] + r[t, 1] * r[t, 1] + r[t, 2] * r[t, 2])
    L = np.empty(B)
    for b in range(B):
        L[b] = max(math.sqrt(r2[b] / wsum[b]), 1e-6)
    # each block as a 6 x 6 spatial stiffness about its bone's C in scaled wrench coordinates (moment / L, force):
    # T K Tᵀ with T = [[r/L]×; I], and its known force T K v
    K_all = np.zeros((B, 6, 6))
    bias = np.zeros((B, 6))
    S = np.zeros((3, 3))
    SK = np.empty((3, 3))
    for t in range(use.shape[0]):
        i, b = use[t], inv[t]
        x, y, z = r[t, 0] / L[b], r[t, 1] / L[b], r[t, 2] / L[b]
        S[0, 1], S[0, 2], S[1, 2] = -z, y, -x
        S[1, 0], S[2, 0], S[2, 1] = z, -y, x
        for a in range(3):
            for q in range(3):
                SK[a, q] = S[a, 0] * K[i, 0, q] + S[a, 1] * K[i, 1, q] + S[a, 2] * K[i, 2, q]
        for a in range(3):
            for q in range(3):
                K_all[b, a, q] += SK[a, 0] * S[q, 0] + SK[a, 1] * S[q, 1] + SK[a, 2] * S[q, 2]
                K_all[b, a, 3 + q] += SK[a, q]
                K_all[b, 3 + q, a] += SK[a, q]
                K_all[b, 3 + a, 3 + q] += K[i, a, q]
        Kv = np.empty(3)
        for a in range(3):
            Kv[a] = K[i, a, 0] * v[i, 0] + K[i, a, 1] * v[i, 1] + K[i, a, 2] * v[i, 2]
        for a in range(3):
            bias[b, a] += S[a, 0] * Kv[0] + S[a, 1] * Kv[1] + S[a, 2] * Kv[2]
            bias[b, 3 + a] += Kv[a]
    cap = 6 * B
    ob, op, oe, ok, ov = (np.empty(cap, dtype=np.int64), np.empty((cap, 3)), np.empty((cap, 3)), np.empty(cap),
                          np.empty((cap, 3)))
    m_lines = 0
    for j in range(B):
        lam_all, V_all = np.linalg.eigh(K_all[j])
        floor = rel_floor * max(lam_all[5], 0.0)
        keep = np.flatnonzero(lam_all > floor)
        rk = keep.shape[0]
        if rk == 0:
            continue
        lam = lam_all[keep]
        V = np.ascontiguousarray(V_all[:, keep])
        W = V * np.sqrt(lam)  # K = W Wᵀ on its range
        C = np.ascontiguousarray(W[:3].T) @ np.ascontiguousarray(W[3:])
        Wq = W @ zero_diagonal_basis(C + C.T)  # columns: line wrenches (m / L, f) with m·f = 0
        proj = V.T @ bias[j]
        twist = V @ (proj / lam)  # the twist that gives b (scaled: (ω L, v_C))
        for q in range(rk):
            m0, m1, m2 = Wq[0, q] * L[j], Wq[1, q] * L[j], Wq[2, q] * L[j]
            f0, f1, f2 = Wq[3, q], Wq[4, q], Wq[5, q]
            fn = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
            if fn <= 1e-300:
                return ob[:0], op[:0], oe[:0], ok[:0], ov[:0], bodies[j]
            e0, e1, e2 = f0 / fn, f1 / fn, f2 / fn
            me = m0 * e0 + m1 * e1 + m2 * e2
            c0, c1, c2 = _cross_into(e0, e1, e2, m0 - me * e0, m1 - me * e1, m2 - me * e2)
            px, py, pz = c[j, 0] + c0 / fn, c[j, 1] + c1 / fn, c[j, 2] + c2 / fn
            u0, u1, u2 = _cross_into(twist[0] / L[j], twist[1] / L[j], twist[2] / L[j],
                                     px - c[j, 0], py - c[j, 1], pz - c[j, 2])
            ob[m_lines] = bodies[j]
            op[m_lines, 0], op[m_lines, 1], op[m_lines, 2] = px, py, pz
            oe[m_lines, 0], oe[m_lines, 1], oe[m_lines, 2] = e0, e1, e2
            ok[m_lines] = fn * fn
            ov[m_lines, 0], ov[m_lines, 1], ov[m_lines, 2] = twist[3] + u0, twist[4] + u1, twist[5] + u2
            m_lines += 1
    return ob[:m_lines], op[:m_lines], oe[:m_lines], ok[:m_lines], ov[:m_lines], -1
