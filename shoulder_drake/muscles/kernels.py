"""Compiled element kernel: the Blemker 2005 fibre law and the co-rotated linear matrix fused into one loop
over the elements (numba), for the forces and PSD stiffness of the implicit step.

It computes what :func:`shoulder_drake.muscles.element_forces.evaluate` computes with numpy for these two laws
(``stiffness`` None or "psd", no energy), element by element, so the two agree to rounding (tested to 1e-12
relative on random elements and on a settled membrane); ``evaluate`` uses it where it applies and numpy
otherwise (other laws, the exact Hessian, the energy). The first call compiles it (a few seconds) and caches
the machine code beside this file (numba's ``cache=True``), so later processes load it in well under a second.

Without numba installed, :data:`AVAILABLE` is False and ``evaluate`` stays on numpy.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    import numba
except ImportError:  # numba is a core dependency, but the numpy path is complete without it
    numba = None

#: Whether the compiled kernel can be used (numba importable and not disabled by
#: ``SHOULDER_DRAKE_NUMBA=0``, e.g. to compare the two paths).
AVAILABLE = numba is not None and os.environ.get("SHOULDER_DRAKE_NUMBA", "1") != "0"

# Breakpoints of Blemker's active curve (shoulder_drake.muscles.blemker).
_R0, _R1, _R2, _R3 = 0.4, 0.6, 1.4, 1.6


def _njit(f):
    return numba.njit(cache=True, fastmath=False, nogil=True)(f) if numba is not None else f


def _inline(f):
    """A helper compiled into its callers (no call overhead for the many array arguments)."""
    return numba.njit(cache=True, inline="always")(f) if numba is not None else f


@_inline
def _active(r):
    """(f_a, df_a/dr) of Blemker's active curve at r."""
    if r < _R0 or r > _R3:
        return 0.0, 0.0
    if r <= _R1:
        return 9.0 * (r - _R0) ** 2, 18.0 * (r - _R0)
    if r < _R2:
        return 1.0 - 4.0 * (1.0 - r) ** 2, 8.0 * (1.0 - r)
    return 9.0 * (r - _R3) ** 2, 18.0 * (r - _R3)


@_inline
def _passive(r, p1, p2, r_star, p3, p4):
    """(f_p, df_p/dr) of Blemker's passive curve at r = λ/λ_ofl."""
    if r <= 1.0:
        return 0.0, 0.0
    if r >= r_star:
        return p3 * r + p4, p3
    e = math.exp(p2 * (min(r, r_star) - 1.0))
    return p1 * (e - 1.0), p1 * p2 * e


MODE_ARRAYS, MODE_STEP = 0, 1


@_njit
def element_kernel(mode, x, tris, grad, coef, volume, a_el, sigma, lofl, p1, p2, r_star, p3, p4, mu, lam,
                   lam_active, active_volume, line_weight, kappa, with_lines, stiffness, axial_extra,
                   force_pas, force_act, Ks, axial, axial_dir, stretch, dx0, y_att, beta, h2, storage_ptr,
                   storage_pq, storage_tgt, force, Ky, storage):
    """One pass over the elements: each element's passive and per-unit-activation nodal forces, its PSD
    stiffness K_s (with ``axial_extra`` times the axial fibre part), its axial stiffness and direction.

    ``mode`` MODE_ARRAYS fills the arrays of :class:`~shoulder_drake.muscles.element_forces.ElementEval`
    (``force_pas``/``force_act`` (3, 3, E), ``Ks`` (9, 9, E), ``axial`` (E,), ``axial_dir`` (9, E), ``stretch``
    (E,)). MODE_STEP does the implicit step's element work instead: node forces ``force`` (N, 3) at the
    activations; ``Ky`` (N, 3) = K_s dx0 + beta K_ax y_att (y_att the attached nodes' velocity mismatch, zero
    elsewhere); h² K_s scattered into the band ``storage``: element e's entries in the interior system are
    ``storage_pq[storage_ptr[e]:storage_ptr[e + 1]]`` (row * 9 + col), at ``storage_tgt`` of the same range. Per-element law parameters are (E,) arrays; unused outputs may be empty."""
    X = np.empty((3, 3))
    m = np.empty(3)
    u = np.empty(3)
    q9 = np.empty(9)
    D = np.empty((3, 3))
    F = np.empty((3, 2))
    GJ = np.empty((3, 2))
    R = np.empty((3, 2))
    P = np.empty((3, 2))
    fp_e = np.empty((3, 3))
    fa_e = np.empty((3, 3))
    K_e = np.empty((9, 9))
    w9 = np.empty(9)
    y = np.empty(9)
    z = np.empty(9)
    for e in range(tris.shape[0]):
        a = a_el[e]
        for i in range(3):
            n = tris[e, i]
            for k in range(3):
                X[i, k] = x[n, k]
        for k in range(3):
            m[k] = X[0, k] * coef[e, 0] + X[1, k] * coef[e, 1] + X[2, k] * coef[e, 2]
        lam_f = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
        for i in range(3):
            for j in range(3):
                D[i, j] = 0.0
                fp_e[i, j] = 0.0
                fa_e[i, j] = 0.0
        if mode == MODE_ARRAYS:
            for p in range(9):
                for q in range(9):
                    K_e[p, q] = 0.0
        c = 0.0
        cl = 0.0
        V0 = volume[e]
        lam_safe = max(lam_f, 1e-12)
        for k in range(3):
            u[k] = m[k] / lam_safe
        lo = lofl[e]
        s = sigma[e]
        fp, sp = _passive(lam_f / lo, p1[e], p2[e], r_star[e], p3[e], p4[e])
        la = lam_active[e] if with_lines else lam_f
        fa, sa = _active(la / lo)
        dw_p, d2w_p = s * fp / lo, s * sp / (lo * lo)
        dw_a, d2w_a = s * fa / lo, s * sa / (lo * lo)
        if with_lines:
            Va = active_volume[e]
            Vaw = Va * line_weight[e]
            d1_reg = kappa[e] * Va * (lam_f - la)
            d2_reg = kappa[e] * (Va - Vaw)
        else:
            Va = V0
            Vaw = V0
            d1_reg = 0.0
            d2_reg = 0.0
        cp = V0 * dw_p + d1_reg
        ca = Va * dw_a
        for i in range(3):
            for k in range(3):
                cu = coef[e, i] * u[k]
                w9[3 * i + k] = cu
                fp_e[i, k] -= cp * cu
                fa_e[i, k] -= ca * cu
        d2 = V0 * d2w_p + a * Vaw * d2w_a + d2_reg
        ax = max(d2, 0.0)
        if stiffness:
            d1 = max(V0 * dw_p + a * Va * dw_a + d1_reg, 0.0)
            t = d1 / lam_safe
            for i in range(3):
                for j in range(3):
                    D[i, j] += t * (coef[e, i] * coef[e, j])
            c = (ax - t) + axial_extra * ax
            if mode == MODE_ARRAYS:
                for p in range(9):
                    cw = c * w9[p]
                    for q in range(9):
                        K_e[p, q] = cw * w9[q]
        # the co-rotated matrix
        for k in range(3):
            for b in range(2):
                F[k, b] = X[0, k] * grad[e, 0, b] + X[1, k] * grad[e, 1, b] + X[2, k] * grad[e, 2, b]
        w0 = F[1, 0] * F[2, 1] - F[2, 0] * F[1, 1]
        w1 = F[2, 0] * F[0, 1] - F[0, 0] * F[2, 1]
        w2 = F[0, 0] * F[1, 1] - F[1, 0] * F[0, 1]
        J = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        Js = max(J, 1e-30)
        n0, n1, n2 = w0 / Js, w1 / Js, w2 / Js
        GJ[0, 0] = F[1, 1] * n2 - F[2, 1] * n1  # GJ[:, 0] = f2 x n, GJ[:, 1] = n x f1
        GJ[1, 0] = F[2, 1] * n0 - F[0, 1] * n2
        GJ[2, 0] = F[0, 1] * n1 - F[1, 1] * n0
        GJ[0, 1] = n1 * F[2, 0] - n2 * F[1, 0]
        GJ[1, 1] = n2 * F[0, 0] - n0 * F[2, 0]
        GJ[2, 1] = n0 * F[1, 0] - n1 * F[0, 0]
        I1 = 0.0
        for k in range(3):
            for b in range(2):
                I1 += F[k, b] * F[k, b]
        tau = math.sqrt(I1 + 2.0 * J)
        phi1 = -2.0 * mu[e] + lam[e] * (tau - 2.0)
        for k in range(3):
            for b in range(2):
                R[k, b] = (F[k, b] + GJ[k, b]) * (1.0 / tau)
                P[k, b] = (2.0 * mu[e]) * F[k, b] + phi1 * R[k, b]
        for i in range(3):
            for k in range(3):
                fp_e[i, k] -= V0 * (grad[e, i, 0] * P[k, 0] + grad[e, i, 1] * P[k, 1])
        if stiffness:
            iso = (2.0 * mu[e]) * V0
            for i in range(3):
                for j in range(3):
                    D[i, j] += iso * (grad[e, i, 0] * grad[e, j, 0] + grad[e, i, 1] * grad[e, j, 1])
            for i in range(3):
                for k in range(3):
                    q9[3 * i + k] = grad[e, i, 0] * R[k, 0] + grad[e, i, 1] * R[k, 1]
            cl = lam[e] * V0
            if mode == MODE_ARRAYS:
                for p in range(9):
                    cq = cl * q9[p]
                    for q in range(9):
                        K_e[p, q] += cq * q9[q]
                for i in range(3):
                    for j in range(3):
                        for k in range(3):
                            K_e[3 * i + k, 3 * j + k] += D[i, j]

        if mode == MODE_ARRAYS:
            axial[e] = ax
            stretch[e] = lam_f
            for i in range(3):
                for k in range(3):
                    force_pas[i, k, e] = fp_e[i, k]
                    force_act[i, k, e] = fa_e[i, k]
            for p in range(9):
                axial_dir[p, e] = w9[p]
                if stiffness:
                    for q in range(9):
                        Ks[p, q, e] = K_e[p, q]
        else:
            for i in range(3):
                n = tris[e, i]
                for k in range(3):
                    force[n, k] += fp_e[i, k] + a * fa_e[i, k]
                    y[3 * i + k] = dx0[n, k]
                    z[3 * i + k] = y_att[n, k]
            # K_s = c w9 w9^T + cl q9 q9^T + D (x) I3, applied and scattered without forming it
            wz = 0.0
            wy = 0.0
            qy = 0.0
            for p in range(9):
                wz += w9[p] * z[p]
                wy += w9[p] * y[p]
                qy += q9[p] * y[p]
            s_w = beta * ax * wz + c * wy
            for p in range(9):
                i, k = p // 3, p % 3
                acc = s_w * w9[p] + cl * q9[p] * qy
                for j in range(3):
                    acc += D[i, j] * y[3 * j + k]
                Ky[tris[e, i], k] += acc
            for r in range(storage_ptr[e], storage_ptr[e + 1]):
                pq = storage_pq[r]
                p, q = pq // 9, pq % 9
                val = c * w9[p] * w9[q] + cl * q9[p] * q9[q]
                if p % 3 == q % 3:
                    val += D[p // 3, q // 3]
                storage[storage_tgt[r]] += h2 * val


@_njit
def fibre_line_stretch(tris, coef, x, line, weight, n_lines):
    """``elements.fibre_stretch`` and ``elements.line_stretch`` in one loop, bit for bit: m = F a0 =
    Σ_i c_ei x_i summed over the element's nodes in order, λ_e = |m| = √((m0² + m1²) + m2²) (what numpy's einsum
    and norm, and ``loads._fibre_stretches``, do with three terms), and the lines' means summed from 0.0 in
    element order (as ``np.bincount``). ``line`` of length 0: no lines, λ̄ = λ.

    Returns (m (3, E), λ (E,), λ̄ (E,))."""
    n = tris.shape[0]
    m = np.empty((3, n))
    lam = np.empty(n)
    for e in range(n):
        a, b, c = tris[e, 0], tris[e, 1], tris[e, 2]
        for k in range(3):
            m[k, e] = (coef[e, 0] * x[a, k] + coef[e, 1] * x[b, k]) + coef[e, 2] * x[c, k]
        lam[e] = math.sqrt((m[0, e] * m[0, e] + m[1, e] * m[1, e]) + m[2, e] * m[2, e])
    if line.shape[0] == 0:
        return m, lam, lam.copy()
    mean = np.zeros(n_lines)
    for e in range(n):
        mean[line[e]] += weight[e] * lam[e]
    bar = np.empty(n)
    for e in range(n):
        bar[e] = mean[line[e]]
    return m, lam, bar
