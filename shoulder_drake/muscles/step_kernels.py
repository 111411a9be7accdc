"""Compiled glue of the membrane step (:func:`shoulder_drake.muscles.integrator.step`) around its two big calls
(the element kernel and the banded solve): the wrap penalty's force and stiffness, the right-hand side, the
mass on the diagonal, the recheck's candidates and the position update, as loops over the pairs and nodes.

Each loop performs the floating-point operations of the numpy code in :func:`~shoulder_drake.muscles.integrator.step`
in the same order, so the two agree bit for bit (tests/muscles/test_step_kernels.py): sums of three terms
left to right as numpy's ``sum(axis=1)`` takes them, ``np.bincount`` sums per bin in index order from 0.0 and
added to the storage afterwards (``s + (w1 + w2)``), ``np.where`` masks and NaN handled as numpy does,
``fastmath`` off (no FMA contraction), IEEE division (``error_model="numpy"``). The wrap depths themselves
stay :func:`shoulder_drake.muscles.wrap.depth_normal` (called between these loops, not from inside them, so
numba's cache never holds a stale copy of another module's kernel).

Used when :data:`~shoulder_drake.muscles.kernels.AVAILABLE` and the step's element pass is compiled; the numpy
code in the integrator is the reference and the fallback.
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
def gather_rows(x, index):
    """x[index] for an (N, 3) array."""
    out = np.empty((index.shape[0], 3))
    for i in range(index.shape[0]):
        n = index[i]
        out[i, 0] = x[n, 0]
        out[i, 1] = x[n, 1]
        out[i, 2] = x[n, 2]
    return out


@_njit
def wrap_pass(points, d1, nrm, v, pair_node, pair_surface, p_WS, has_velocity, w_WS, v_WSo, pair_k, h, tau,
              stiffness_factor, n_nodes):
    """The step's wrap pairs from their depths ``d1`` and normals ``nrm`` (``depth_normal`` of ``points`` =
    x[pair_node]).

    Returns:
        on (P,) the pairs in the linearisation, d_pred (P,), the normals with NaN rows zeroed (P, 3) (a new
        array), k_on (P,) = pair_k on (1 + tau/h), and fw (n_nodes, 3) their penalty and dissipation forces
        summed per node (pairs in order from 0.0, as ``np.bincount``).
    """
    P = pair_node.shape[0]
    on = np.empty(P, np.bool_)
    d_pred = np.empty(P)
    n_out = np.empty((P, 3))
    k_on = np.empty(P)
    fw = np.zeros((n_nodes, 3))
    for i in range(P):
        n0 = nrm[i, 0]
        n1 = nrm[i, 1]
        n2 = nrm[i, 2]
        has_normal = math.isfinite(n0) and math.isfinite(n1) and math.isfinite(n2)
        if not has_normal:  # np.where(has_normal[:, None], nrm, 0.0)
            n0 = 0.0
            n1 = 0.0
            n2 = 0.0
        n_out[i, 0] = n0
        n_out[i, 1] = n1
        n_out[i, 2] = n2
        node = pair_node[i]
        vn = (n0 * v[node, 0] + n1 * v[node, 1]) + n2 * v[node, 2]  # (nrm * v).sum(axis=1)
        if has_velocity:  # v_o + w x (x - p), as surface_point_velocity
            j = pair_surface[i]
            r0 = points[i, 0] - p_WS[j, 0]
            r1 = points[i, 1] - p_WS[j, 1]
            r2 = points[i, 2] - p_WS[j, 2]
            w0 = w_WS[j, 0]
            w1 = w_WS[j, 1]
            w2 = w_WS[j, 2]
            s0 = v_WSo[j, 0] + (w1 * r2 - w2 * r1)
            s1 = v_WSo[j, 1] + (w2 * r0 - w0 * r2)
            s2 = v_WSo[j, 2] + (w0 * r1 - w1 * r0)
        else:
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
        vs_n = (n0 * s0 + n1 * s1) + n2 * s2
        d = d1[i]
        dp = d - h * vn
        ds = d - h * vs_n
        o = math.isfinite(d) and (d > 0.0 or dp > 0.0 or ds > 0.0) and has_normal
        on[i] = o
        d_pred[i] = dp
        k = pair_k[i]
        fs = k * dp if o else 0.0
        f0 = fs * n0
        f1 = fs * n1
        f2 = fs * n2
        if tau > 0:
            ts = k * tau * (vn - vs_n) if o else 0.0
            f0 = f0 - ts * n0
            f1 = f1 - ts * n1
            f2 = f2 - ts * n2
        fw[node, 0] += f0
        fw[node, 1] += f1
        fw[node, 2] += f2
        k_on[i] = (k * (1.0 if o else 0.0)) * stiffness_factor  # pair_k * on * (1 + tau/h)
    return on, d_pred, n_out, k_on, fw


@_njit
def interior_rhs(f, Ky, v, v_car, mass, interior, alpha, gravity, fw, with_wraps, h):
    """b = h [(f − K y)_I − α m (v_I − v_c) + m g (+ f_w)], flattened (3 Ni,)."""
    Ni = interior.shape[0]
    b = np.empty(3 * Ni)
    for j in range(Ni):
        n = interior[j]
        mn = mass[n]
        am = alpha * mn
        for c in range(3):
            t = (f[n, c] - Ky[n, c]) - am * (v[n, c] - v_car[j, c])
            t = t + mn * gravity[c]
            if with_wraps:
                t = t + fw[n, c]
            b[3 * j + c] = h * t
    return b


@_njit
def add_wraps_and_mass(storage, k_on, nrm, entry_pair, entry_row, entry_col, group_ptr, group_target,
                       pair_group_ptr, pair_group, h2, diag, mass, interior, mass_factor):
    """storage += h² k_on n nᵀ of the wrap pairs, then the diagonal m (1 + h α).

    The wrap entries come grouped by storage target (:func:`wrap_groups`): each group is summed from 0.0 in
    the order of ``np.bincount``'s weights, then added to the storage. A pair with k_on = 0 (out of contact;
    its normal is finite) adds ±0.0, which changes neither a sum started at +0.0 nor a storage entry (the
    element pass accumulates from +0.0, so none is -0.0): only the groups of the pairs with k_on != 0 are
    visited, and in them only those pairs' entries are summed."""
    n_groups = group_target.shape[0]
    mark = np.zeros(n_groups, np.bool_)
    dirty = np.empty(n_groups, np.int64)
    n_dirty = 0
    for i in range(k_on.shape[0]):
        if k_on[i] != 0.0:  # NaN included
            for r in range(pair_group_ptr[i], pair_group_ptr[i + 1]):
                g = pair_group[r]
                if not mark[g]:
                    mark[g] = True
                    dirty[n_dirty] = g
                    n_dirty += 1
    for d in range(n_dirty):
        g = dirty[d]
        s = 0.0
        for e in range(group_ptr[g], group_ptr[g + 1]):
            i = entry_pair[e]
            k = k_on[i]
            if k != 0.0:
                s += (k * (nrm[i, entry_row[e]] * nrm[i, entry_col[e]])) * h2
        t = group_target[g]
        storage[t] = storage[t] + s
    for j in range(interior.shape[0]):  # np.repeat(m[I] * (1 + h alpha), 3) onto diag (3 Ni,)
        val = mass[interior[j]] * mass_factor
        for c in range(3):
            t = diag[3 * j + c]
            storage[t] = storage[t] + val


@_njit
def recheck_points(on, x, v, dv, pair_node, pair_surface, interior_pos, h):
    """The pairs outside the contact set, their nodes' predicted end positions x + h (v + dv) and surfaces."""
    P = on.shape[0]
    count = 0
    for i in range(P):
        if not on[i]:
            count += 1
    off = np.empty(count, np.int64)
    pts = np.empty((count, 3))
    surf = np.empty(count, np.int64)
    k = 0
    for i in range(P):
        if not on[i]:
            n = pair_node[i]
            r = interior_pos[n]
            off[k] = i
            surf[k] = pair_surface[i]
            for c in range(3):
                pts[k, c] = x[n, c] + h * (v[n, c] + dv[r, c])
            k += 1
    return off, pts, surf


@_njit
def recheck_select(off, d_end, n_end, depth):
    """The pairs of ``off`` that end deeper than ``depth`` with a normal, and their depths and normals."""
    n_off = off.shape[0]
    sel = np.empty(n_off, np.bool_)
    count = 0
    for k in range(n_off):
        sel[k] = (d_end[k] > depth and math.isfinite(n_end[k, 0]) and math.isfinite(n_end[k, 1])
                  and math.isfinite(n_end[k, 2]))
        if sel[k]:
            count += 1
    new = np.empty(count, np.int64)
    d_new = np.empty(count)
    n_new = np.empty((count, 3))
    j = 0
    for k in range(n_off):
        if sel[k]:
            new[j] = off[k]
            d_new[j] = d_end[k]
            for c in range(3):
                n_new[j, c] = n_end[k, c]
            j += 1
    return new, d_new, n_new


@_njit
def advance(x, v, dv, interior, attached, x_att, v_att, h):
    """The new positions and velocities: interior v + dv and x + h v_new, attached as prescribed; and whether
    all are finite."""
    x_new = x.copy()
    v_new = v.copy()
    for j in range(interior.shape[0]):
        n = interior[j]
        for c in range(3):
            vn = v[n, c] + dv[j, c]
            v_new[n, c] = vn
            x_new[n, c] = x[n, c] + h * vn
    for k in range(attached.shape[0]):
        n = attached[k]
        for c in range(3):
            x_new[n, c] = x_att[k, c]
            v_new[n, c] = v_att[k, c]
    finite = True
    for n in range(x_new.shape[0]):
        for c in range(3):
            if not (math.isfinite(x_new[n, c]) and math.isfinite(v_new[n, c])):
                finite = False
    return x_new, v_new, finite


def wrap_groups(band, n_pairs: int) -> tuple[np.ndarray, ...]:
    """The band's wrap entries (``band.pair_sel``, targets ``band.all_map`` after the elements') grouped by
    target, each group in its entries' original order, for :func:`add_wraps_and_mass`: (pair, row, col) per
    entry, group pointers and targets, and each pair's groups (pointers, groups)."""
    tail = band.all_map[len(band.elem_sel):]
    order = np.argsort(tail, kind="stable")
    pair, rc = np.divmod(band.pair_sel[order], 9)
    row, col = np.divmod(rc, 3)
    tgt = tail[order]
    starts = np.flatnonzero(np.r_[True, tgt[1:] != tgt[:-1]]) if len(tgt) else np.zeros(0, np.int64)
    ptr = np.append(starts, len(tgt)).astype(np.int64)
    group = np.repeat(np.arange(len(starts)), np.diff(ptr))  # of each entry
    by_pair = np.lexsort((group, pair))
    pg_pair, pg_group = pair[by_pair], group[by_pair]
    keep = np.r_[True, (pg_pair[1:] != pg_pair[:-1]) | (pg_group[1:] != pg_group[:-1])] if len(pair) else \
        np.zeros(0, bool)
    pg_pair, pg_group = pg_pair[keep], pg_group[keep]
    pair_ptr = np.searchsorted(pg_pair, np.arange(n_pairs + 1)).astype(np.int64)
    as64 = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
    return (as64(pair), as64(row), as64(col), ptr, as64(tgt[starts]), pair_ptr, as64(pg_group))
