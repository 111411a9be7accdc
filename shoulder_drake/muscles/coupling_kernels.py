"""Compiled lumping of the coupling lines (:meth:`shoulder_drake.muscles.coupling.CouplingModel.lines`): the
halving of each attachment and contact patch along its longest spread and the sums of each half into one
block, as loops over the points.

The numpy functions in :mod:`shoulder_drake.muscles.coupling` (``_group_weights``, ``_group_means``,
``_halves``, ``_lump``) are the reference: these loops perform their floating-point operations in the same
order, so the two agree bit for bit (``tests/muscles/test_coupling_kernels.py``): ``np.bincount`` sums per
bin in index order from 0.0, ``np.trace`` of a 3 x 3 block is ``(b00 + b11) + b22``, ``np.maximum`` keeps a
NaN, the weighted moment of a point is ``(w d_i) d_j``. The principal axis of each patch (a batched
``numpy.linalg.eigh``) is computed between the two kernels, by numpy, as in the reference. Each call of the
reference costs tens of microseconds of numpy overhead on arrays of a few hundred points; the loops cost a
few microseconds.
"""

from __future__ import annotations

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
