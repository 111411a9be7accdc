"""The bones' side of the membrane-bone coupling, made implicit in the plant's step.

The membranes and the bones are advanced in turn, a staggered step
(:mod:`shoulder_drake.systems.membrane_muscles`): the plant steps the bones under the membrane forces
of the current state, then the membranes step with their attached nodes and wrap surfaces at the bones'
new poses. Held fixed during the plant's step, the membranes would act on the bones explicitly: a bone
whose velocity changes by Δv over the step moves its attached nodes h Δv further than the free nodes
next to them, and the force it feels changes by K h Δv only one step later. With short, stiff elements
at the attachments (a mesh refined along the fibres) against light bones that lag is unstable
(measured at 9 x 17 nodes per segment: every joint velocity flips sign each step and grows ~4x per step).

So the plant gets that stiffness implicitly. At each attached node P and each wrap contact,

    F_P(step) = F_P(now) − K_P h (v_P⁺ − v_P)

with v_P the velocity of the bone point P now and v_P⁺ at the end of the step. ``K_P`` is the
stiffness of the membrane force on P against a rigid translation of P's bone with the free nodes held
(:func:`attachment_stiffness`); for a wrap contact it is the penalty k n nᵀ along the surface normal.
It acts on the velocity *change* only: the free nodes are taken to keep moving with the bone's current
velocity, as they do in smooth motion, so a steady motion feels no drag from it, and the forces of
quiet equilibria are untouched. The stiffness includes the fibre damping folded in as the membranes'
own step does (``K + (beta/h) K_ax``), since that damping too acts on the attached nodes explicitly.

The blocks K_P are lumped per half of each attachment and contact patch (:meth:`CouplingModel.lines`),
and each lumped block (its symmetric PSD part) is split into its eigen-directions e with stiffness k, one
*line* each (:class:`CouplingLines`); the plant carries a line as a compliant SAP distance constraint
(:mod:`shoulder_drake.systems.membrane_coupling`). :class:`CouplingModel` keeps the index maps; the
functions below build one per call.

>>> import numpy as np
>>> from shoulder_drake.muscles.mesh import loft_segment
>>> from shoulder_drake.muscles.membranes import SegmentSpec, build_model, rest_state
>>> from shoulder_drake.muscles.wrap import WrapSet
>>> mesh = loft_segment([[0, 0, 0], [0, 0, 0.02]], [[0.1, 0, 0], [0.1, 0, 0.02]], 3, 6)
>>> model = build_model([SegmentSpec("strip", mesh, thickness=0.01)], WrapSet.from_surfaces([]))
>>> x = rest_state(model).x * np.array([1.05, 1.0, 1.0])  # stretched 5 % along the fibres (x)
>>> body = np.where(model.attached_end == 0, 1, 2)  # origin row on body 1, insertion row on body 2
>>> K = attachment_stiffness(model, x, np.array([1.0]), 1e-3, body)
>>> K.shape, bool(np.all(np.linalg.eigvalsh(K)[:, -1] > 0))
((6, 3, 3), True)
>>> lines = coupling_lines(model, x, np.zeros_like(x), np.array([1.0]), 1e-3, body, lump=False)
>>> len(lines) <= 3 * 6, sorted(set(lines.body.tolist()))
(True, [1, 2])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles import coupling_kernels, kernels
from shoulder_drake.skeleton.vectors import cross3
from shoulder_drake.muscles.element_forces import evaluate
from shoulder_drake.muscles.elements import line_stretch
from shoulder_drake.muscles.integrator import contact_stiffness_factor
from shoulder_drake.muscles.membranes import MembraneModel
from shoulder_drake.muscles.wrap import depth_normal

#: Lines whose h² k is below this (kg) are left out: an added inertia of 1 mg against bones of 0.1-2 kg.
MIN_LINE_MASS = 1e-6


@dataclass(frozen=True)
class CouplingLines:
    """Implicit stiffness lines on the bones: at point P of body ``body``, stiffness ``stiffness``
    along the unit direction ``e_W``.

    Attributes:
        body: (L,) plant body index of each line's bone.
        p_WP: (L, 3) the point P, world [m].
        e_W: (L, 3) unit direction, world.
        stiffness: (L,) k [N/m].
        v_WP: (L, 3) velocity of the bone point P now, world [m/s].
        p_BP: (L, 3) P in its body's frame [m], or None (filled in by the system that knows the poses).
    """

    body: NDArray[np.int64]
    p_WP: NDArray[np.float64]
    e_W: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    v_WP: NDArray[np.float64]
    p_BP: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return len(self.body)

    @staticmethod
    def empty() -> "CouplingLines":
        z = np.zeros((0, 3))
        return CouplingLines(np.zeros(0, dtype=np.int64), z, z, np.zeros(0), z, z)

    def force(self, v_WP_next: ArrayLike, h: float) -> NDArray[np.float64]:
        """(L, 3) force of each line on its bone point over a step that ends with P at ``v_WP_next``:
        −k h (e·(v⁺ − v)) e [N]."""
        dv = np.einsum("lk,lk->l", self.e_W, np.asarray(v_WP_next, dtype=float) - self.v_WP)
        return -(self.stiffness * h * dv)[:, None] * self.e_W


class CouplingModel:
    """The static part of a membrane model's coupling lines (index maps, built once), and the lines.

    Args:
        model: the membranes.
        attached_body: (Na,) plant body index of each attached node.
        surface_body: (S,) plant body index carrying each wrap surface (None: no contact lines).
        skip_bodies: bodies to leave out (welded to the world: nothing to make implicit).
        lump: lump per attachment and per contact patch (see :meth:`lines`).
        min_line_mass: lines with h² k below this [kg] are left out.
        per_body: give the lines of each bone as at most six lines of the same spatial stiffness
            (:func:`per_body_lines`: the same coupling exactly, far fewer constraints for the plant).
    """

    def __init__(self, model: MembraneModel, attached_body: ArrayLike, surface_body: ArrayLike | None = None, *,
                 skip_bodies: tuple[int, ...] = (), lump: bool = True, min_line_mass: float = MIN_LINE_MASS,
                 per_body: bool = False):
        self.model = model
        self.attached_body = np.asarray(attached_body, dtype=np.int64)
        self.surface_body = None if surface_body is None else np.asarray(surface_body, dtype=np.int64)
        self.skip = np.asarray(skip_bodies, dtype=np.int64)
        self.lump = lump
        self.per_body = bool(per_body)
        self.min_line_mass = float(min_line_mass)
        # K_P as one gather from the elements' (9, 9, E) stiffness and one bincount: the (i, j) node pairs
        # of each element that are attached to the same body, rows of node i, columns of node j.
        el = model._att_elements
        E, Na = el.n_elements, len(model.attached)
        att_index = -np.ones(model.n_nodes, dtype=np.int64)
        att_index[model.attached] = np.arange(Na)
        _, label = np.unique(self.attached_body, return_inverse=True)
        node_body = np.full(model.n_nodes, -1, dtype=np.int64)
        node_body[model.attached] = label
        tb = node_body[el.tris]
        gather, target = [], []
        rc = np.arange(9)
        r, c = rc // 3, rc % 3
        for i in range(3):
            for j in range(3):
                e = np.flatnonzero((tb[:, i] >= 0) & (tb[:, j] == tb[:, i]))
                gather.append((((3 * i + r[:, None]) * 9 + (3 * j + c[:, None])) * E + e).ravel())
                target.append((att_index[el.tris[e, i]] * 9 + rc[:, None]).ravel())
        self._gather, self._target, self._Na = np.concatenate(gather), np.concatenate(target), Na
        # attachments (segment, end, body) not on skipped bodies, and their groups
        self._att_use = np.flatnonzero(~np.isin(self.attached_body, self.skip))
        keys = np.stack([model.attached_segment, model.attached_end, self.attached_body], axis=1)[self._att_use]
        _, self._att_first, self._att_group = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        self._att_group = self._att_group.ravel()
        # the wrap pairs whose surface is not on a skipped body
        self._pair_use = (None if self.surface_body is None
                          else ~np.isin(self.surface_body[model.pair_surface], self.skip))

    def attachment_stiffness(self, x: ArrayLike, activation: ArrayLike, h: float, *, stiffness: str = "psd",
                             symmetric: bool = True, line_stretch_: ArrayLike | None = None) -> NDArray[np.float64]:
        """(Na, 3, 3) stiffness K_P = −∂f_P/∂t of the elastic force f_P on each attached node P against a
        rigid translation t of all the attached nodes of P's body (the free nodes held), with the fibre
        damping folded in (``K + (beta/h) K_ax``, the PSD stiffness of the membranes' step), symmetrised.

        Args:
            x: (N, 3) node positions, world [m].
            activation: (n_segments,) activations in [0, 1].
            h: the step [s] (for the folded damping).
            stiffness: "psd" (the membranes' step's) or "exact" (the Hessian; for checks).
            symmetric: return the symmetric part (the lines need it).
            line_stretch_: the (E,) line-mean fibre stretch of all the elements at ``x``
                (:func:`~shoulder_drake.muscles.elements.line_stretch`; computed when None).
        """
        m = self.model
        x = np.asarray(x, dtype=float)
        # the elements at the attachments are a subset of their fibre lines: their line-mean stretch comes
        # from the whole lines (as in membrane_loads)
        lam_bar = None
        if m.elements.line is not None:
            lam_line = line_stretch(m.elements, x) if line_stretch_ is None else np.asarray(line_stretch_, float)
            lam_bar = lam_line[m._att_index]
        ev = evaluate(m._att_elements, x, activation, stiffness=stiffness, energy=False, axial_extra=m.beta / h,
                      line_stretch_=lam_bar)
        K = np.bincount(self._target, ev.stiffness_soa.reshape(-1)[self._gather], minlength=9 * self._Na)
        K = K.reshape(-1, 3, 3)
        return 0.5 * (K + K.transpose(0, 2, 1)) if symmetric else K

    def lines(self, x: ArrayLike, v: ArrayLike, activation: ArrayLike, h: float, *,
              surfaces: tuple[ArrayLike, ArrayLike] | None = None, surface_velocity=None,
              contacts: tuple[ArrayLike, ArrayLike] | None = None,
              line_stretch_: ArrayLike | None = None) -> CouplingLines:
        """The implicit stiffness lines of the membranes at state (x, v): from each attached node's
        :meth:`attachment_stiffness` and from each active wrap contact's penalty k (1 + tau/h) n nᵀ (on the surface's
        bone).

        With ``lump`` (default) each attachment (segment, end, bone) and each segment's contacts with one
        surface are split in two halves along the patch's longest spread, and the blocks of each half are
        summed into one block at its stiffness-weighted centroid; each block becomes its (up to three)
        positive eigen-directions. That keeps the translational stiffness of every patch exact and a
        rotational stiffness about its centre; since the correction acts on the velocity change over a
        step only, what lumping changes is an inertia of order h² K r² (r the patch size). It cuts the
        lines from ~520 to ~190 at the 6 x 6 mesh (each costs the plant's solver time). One block per
        patch was not enough: at 6 x 17 with frozen activations the bones then rang at 0.6 rad/s per
        step, 0.1-0.16 with halves or without lumping (measured). Without ``lump``, every attached node
        gives up to three lines and every contact one. With ``per_body`` the lines of each bone are then
        given as at most six lines of exactly the same stiffness and known force (:func:`per_body_lines`).

        Args:
            x, v: (N, 3) node positions [m] and velocities [m/s], world; the attached nodes' velocities
                are their bones' point velocities.
            activation: (n_segments,) activations.
            h: the step [s].
            surfaces: (R_WS (S, 3, 3), p_WS (S, 3)) wrap-surface poses, for the contact lines.
            surface_velocity: callable (surface indices (C,), points (C, 3)) -> (C, 3) velocity of the
                surfaces' bone points [m/s] (zero if None).
            contacts: (pairs (C,), normals (C, 3)) of the wrap pairs in contact at this state (depth > 0,
                with a normal), e.g. ``membrane_loads``' ``contact_pair`` and ``contact_normal``; found from
                ``surfaces`` when None.
            line_stretch_: the (E,) line-mean fibre stretch at ``x`` (computed when None).
        """
        m = self.model
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        use = self._att_use
        nodes = m.attached[use]
        K = self.attachment_stiffness(x, activation, h, line_stretch_=line_stretch_)[use]
        groups = [(self.attached_body[use], x[nodes], v[nodes], K, (self._att_first, self._att_group))]
        if surfaces is not None and self.surface_body is not None and len(m.pair_node):
            if contacts is None:
                R_WS, p_WS = (np.asarray(q, dtype=float) for q in surfaces)
                depth, nrm = depth_normal(x[m.pair_node], m.pair_surface, m.surfaces, R_WS, p_WS)
                pairs = np.flatnonzero(np.isfinite(depth) & (depth > 0) & np.isfinite(nrm).all(axis=1))
                nrm = nrm[pairs]
            else:
                pairs, nrm = np.asarray(contacts[0], dtype=np.int64), np.asarray(contacts[1], dtype=float)
            keep = self._pair_use[pairs]
            on, n = pairs[keep], nrm[keep]
            s = m.pair_surface[on]
            pts = x[m.pair_node[on]]
            vel = surface_velocity(s, pts) if surface_velocity is not None else np.zeros_like(pts)
            # the contacts' dissipation k tau n.(v - v_S) acts on the bone's velocity change like a stiffness
            # k tau / h (MembraneSettings.contact_dissipation_time)
            Kc = (m.pair_k[on] * contact_stiffness_factor(m, h))[:, None, None] * (n[:, :, None] * n[:, None, :])
            key = s * m.n_segments + m.node_segment[m.pair_node[on]]
            _, first, group = np.unique(key, return_index=True, return_inverse=True)
            groups.append((self.surface_body[s], pts, vel, Kc, (first, group.ravel())))
        parts = []
        for b, pts, vel, Kb, (first, group) in groups:
            if not len(b):
                continue
            if self.lump and kernels.AVAILABLE:  # the same operations compiled (coupling_kernels)
                first, pts, vel, Kb = coupling_kernels.halve_and_lump(group, len(first), pts, vel, Kb)
                b = b[first]
            elif self.lump:
                first, group = _halves(group, len(first), pts, Kb)
                pts, vel, Kb = _lump(group, len(first), pts, vel, Kb)
                b = b[first]
            if self.per_body:  # the blocks' positive parts, as the lines below would carry them
                parts.append((b, pts, vel, _positive_part(Kb, h, self.min_line_mass)))
                continue
            block, e, k = _eigen_lines(Kb, h, self.min_line_mass)
            parts.append((b[block], pts[block], e, k, vel[block]))
        if not parts:
            return CouplingLines.empty()
        if self.per_body:
            return _per_body(*(np.concatenate(z) for z in zip(*parts)))
        b, p, e, k, vp = (np.concatenate(z) for z in zip(*parts))
        return CouplingLines(b, p.reshape(-1, 3), e.reshape(-1, 3), k, vp.reshape(-1, 3))


#: Most lines a bone needs with :func:`per_body_lines`: the rank of a 6 x 6 spatial stiffness.
LINES_PER_BODY = 6


def per_body_lines(lines: CouplingLines, rel_floor: float = 1e-12) -> CouplingLines:
    """The same coupling as ``lines``, exactly, with at most six lines per bone.

    On one bone the lines act together as the spatial stiffness K = Σ k l lᵀ and the known generalized
    force b = Σ k l (e·v_P), with l = ((P − C) × e, e) the unit line wrench of each line about a point C of
    the bone (moment, force): the plant step feels −h (K V⁺ − b) for the bone's twist V⁺ at the step's end,
    and nothing else of the lines. Any K that is a sum of line springs has a zero-trace coupling block
    (tr[(P − C)×] eeᵀ = 0), and such a K of rank r is again a sum of exactly r line springs (Huang & Schimmels
    1998, "The bounds and realization of spatial stiffnesses achieved with simple springs connected in
    parallel", IEEE Trans. Robot. Autom. 14(3)): with K = W Wᵀ (W of rank r), a wrench w = (m, f) is a line's
    (zero pitch) when m·f = 0, i.e. wᵀ Δ w = 0 with Δ = [[0, I], [I, 0]]; the symmetric r x r matrix
    C = Wᵀ Δ W has zero trace, so r − 1 plane rotations Q make its diagonal zero, and the columns of W Q are
    r line wrenches whose springs sum to K. Each new line's point velocity is that of the twist K⁺ b at its
    point, so the new lines give the same b (it is the bone's point velocity along the line, and all of it
    where K has full rank).

    The lines of each bone are written about their stiffness-weighted centroid C with the lengths scaled by
    their stiffness-weighted radius about it (a well-conditioned W); modes of K below ``rel_floor`` times
    its largest are left out (their share of K is below that). The point of each new line is its point
    nearest C. Fewer, stiffer constraints are what the plant's solver and the parameter writes cost
    (~210 lines at the default mesh -> at most 6 per bone).
    """
    if not len(lines):
        return lines
    k, e = lines.stiffness, lines.e_W
    return _per_body(lines.body, lines.p_WP, lines.v_WP, k[:, None, None] * e[:, :, None] * e[:, None, :], rel_floor)


def _per_body(body: NDArray, p: NDArray, v: NDArray, K: NDArray, rel_floor: float = 1e-12) -> CouplingLines:
    """:func:`per_body_lines` of translational stiffness blocks: the PSD (G, 3, 3) blocks ``K`` at points ``p``
    (G, 3) of bones ``body``, whose points move at ``v`` (G, 3), as at most six lines per bone."""
    w = np.trace(K, axis1=1, axis2=2)
    use = w > 0.0
    if not use.all():
        body, p, v, K, w = body[use], p[use], v[use], K[use], w[use]
    if not len(body):
        return CouplingLines.empty()
    bodies, inv = np.unique(body, return_inverse=True)
    inv = inv.ravel()
    B = len(bodies)
    wsum = np.bincount(inv, w, minlength=B)
    c = np.stack([np.bincount(inv, w * p[:, i], minlength=B) for i in range(3)], axis=1) / wsum[:, None]
    r = p - c[inv]
    L = np.maximum(np.sqrt(np.bincount(inv, w * (r * r).sum(axis=1), minlength=B) / wsum), 1e-6)
    # each block as a 6 x 6 spatial stiffness about its bone's C in scaled wrench coordinates (moment / L, force):
    # T K Tᵀ with T = [[r/L]×; I], and its known force T K v
    rs = r / L[inv, None]
    S = np.zeros((len(r), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -rs[:, 2], rs[:, 1], -rs[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = rs[:, 2], -rs[:, 1], rs[:, 0]
    SK = S @ K
    K6 = np.empty((len(r), 6, 6))
    K6[:, :3, :3] = SK @ S.transpose(0, 2, 1)
    K6[:, :3, 3:] = SK
    K6[:, 3:, :3] = SK.transpose(0, 2, 1)
    K6[:, 3:, 3:] = K
    Kv = np.einsum("gij,gj->gi", K, v)
    f6 = np.concatenate([np.einsum("gij,gj->gi", S, Kv), Kv], axis=1)
    K_all = np.bincount((36 * inv[:, None] + np.arange(36)).ravel(), K6.reshape(-1), minlength=36 * B).reshape(B, 6, 6)
    bias = np.bincount((6 * inv[:, None] + np.arange(6)).ravel(), f6.reshape(-1), minlength=6 * B).reshape(B, 6)
    lam_all, V_all = np.linalg.eigh(K_all)
    parts = []
    for j, b in enumerate(bodies):
        keep = lam_all[j] > rel_floor * max(lam_all[j, -1], 0.0)
        lam, V = lam_all[j, keep], V_all[j][:, keep]
        if not len(lam):
            continue
        W = V * np.sqrt(lam)  # K = W Wᵀ on its range
        C = W[:3].T @ W[3:]
        Wq = W @ _zero_diagonal_basis(C + C.T)  # columns: line wrenches (m / L, f) with m·f = 0
        m, f = Wq[:3].T * L[j], Wq[3:].T
        fn = np.sqrt((f * f).sum(axis=1))
        if np.any(fn <= 1e-300):
            raise FloatingPointError(f"body {b}: a coupling mode without force (a pure couple): cannot be a line")
        e_new = f / fn[:, None]
        m_perp = m - (m * e_new).sum(axis=1)[:, None] * e_new
        p_new = c[j] + cross3(e_new, m_perp) / fn[:, None]
        # the twist that gives b: K V = b on K's range, V = V_r Λ⁻¹ V_rᵀ b (scaled: (ω L, v_C))
        twist = V @ ((V.T @ bias[j]) / lam)
        v_new = twist[3:] + cross3(twist[:3] / L[j], p_new - c[j])
        parts.append((np.full(len(fn), b, dtype=np.int64), p_new, e_new, fn * fn, v_new))
    if not parts:
        return CouplingLines.empty()
    body, p, e, k, v = (np.concatenate(z) for z in zip(*parts))
    return CouplingLines(body, p, e, k, v)


def _zero_diagonal_basis_loop(C: NDArray) -> NDArray:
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


_zero_diagonal_basis = (kernels.numba.njit(cache=True)(_zero_diagonal_basis_loop) if kernels.numba is not None
                        else _zero_diagonal_basis_loop)


def _positive_part(K: NDArray, h: float, min_line_mass: float) -> NDArray:
    """(n, 3, 3) the part of each symmetric block that :func:`_eigen_lines` turns into lines: its
    eigen-directions with h² k above ``min_line_mass``."""
    w, V = np.linalg.eigh(K)
    w = np.where(w * h * h > min_line_mass, w, 0.0)
    return (V * w[:, None, :]) @ V.transpose(0, 2, 1)


def attachment_stiffness(model: MembraneModel, x: ArrayLike, activation: ArrayLike, h: float,
                         attached_body: ArrayLike) -> NDArray[np.float64]:
    """:meth:`CouplingModel.attachment_stiffness` of ``model`` with its attached nodes on ``attached_body``
    (any labels; equal labels move together)."""
    return CouplingModel(model, attached_body).attachment_stiffness(x, activation, h)


def _eigen_lines(K: NDArray, h: float, min_line_mass: float):
    """(block, direction (3,), k) of the positive eigen-directions of each 3x3 block above the floor."""
    w, V = np.linalg.eigh(K)  # (n, 3), (n, 3, 3) columns are eigenvectors
    keep = w * h * h > min_line_mass
    block, which = np.nonzero(keep)
    return block, V[block, :, which], w[block, which]


def _group_blocks(group: NDArray, G: int, blocks: NDArray) -> NDArray:
    """(G, 3, 3) sums of the (n, 3, 3) blocks per group."""
    return np.bincount(np.repeat(9 * group, 9) + np.tile(np.arange(9), len(group)), blocks.reshape(-1),
                       minlength=9 * G).reshape(G, 3, 3)


def _group_weights(group: NDArray, G: int, blocks: NDArray) -> NDArray:
    """Each point's weight in its group's centroid: the trace of its (PSD part of the) block, or 1 in a
    group whose blocks are all zero (the plain mean)."""
    w = np.maximum(np.trace(blocks, axis1=1, axis2=2), 0.0)
    empty = np.bincount(group, w, minlength=G) <= 0.0
    return np.where(empty[group], 1.0, w)


def _group_means(group: NDArray, G: int, w: NDArray, *arrays: NDArray) -> list[NDArray]:
    """(G, 3) weighted means per group of each (n, 3) array."""
    wsum = np.bincount(group, w, minlength=G)
    return [np.stack([np.bincount(group, w * q[:, k], minlength=G) for k in range(3)], axis=1) / wsum[:, None]
            for q in arrays]


def _halves(group: NDArray, G: int, points: NDArray, blocks: NDArray):
    """Split each group of points in two across its stiffness-weighted centroid, along the group's
    principal axis (its longest spread), so a lumped patch keeps a rotational stiffness about its centre.

    Returns (first index of each new group, new group of each point)."""
    w = _group_weights(group, G, blocks)
    d = points - _group_means(group, G, w, points)[0][group]
    C = _group_blocks(group, G, w[:, None, None] * d[:, :, None] * d[:, None, :])
    axis = np.linalg.eigh(C)[1][:, :, -1]
    side = np.einsum("nk,nk->n", d, axis[group]) > 0.0
    _, first, new = np.unique(2 * group + side, return_index=True, return_inverse=True)
    return first, new.ravel()


def _lump(group: NDArray, G: int, points: NDArray, velocities: NDArray, blocks: NDArray):
    """Sum the 3x3 stiffness blocks of each group of points into one block at their stiffness-weighted
    centroid, with that centroid's velocity (exact for points of one rigid body).

    Returns (centroids (G, 3), velocities (G, 3), blocks (G, 3, 3))."""
    centroid, velocity = _group_means(group, G, _group_weights(group, G, blocks), points, velocities)
    return centroid, velocity, _group_blocks(group, G, blocks)


def coupling_lines(model: MembraneModel, x: ArrayLike, v: ArrayLike, activation: ArrayLike, h: float,
                   attached_body: ArrayLike, *, surfaces: tuple[ArrayLike, ArrayLike] | None = None,
                   surface_body: ArrayLike | None = None, surface_velocity=None,
                   skip_bodies: tuple[int, ...] = (), lump: bool = True,
                   min_line_mass: float = MIN_LINE_MASS, per_body: bool = False) -> CouplingLines:
    """:meth:`CouplingModel.lines` in one call (builds the index maps each time; a system keeps a
    :class:`CouplingModel`)."""
    return CouplingModel(model, attached_body, surface_body, skip_bodies=skip_bodies, lump=lump,
                         min_line_mass=min_line_mass, per_body=per_body).lines(x, v, activation, h, surfaces=surfaces,
                                                            surface_velocity=surface_velocity)
