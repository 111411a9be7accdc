"""The membranes' forces on the bones, and diagnostics.

:func:`membrane_loads` gives the elastic forces the membranes apply to their attached nodes, split into a
passive part and a part per unit activation of each node's segment (exact: forces are affine in the
activation at a fixed state), the reactions of the wrap contacts on their surfaces (at the contact nodes,
on the normal's line of action), and the damping reactions on the attached nodes (reported apart; zero in
quiet equilibrium). :func:`wrap_reaction_split` shares each contact's reaction between the passive part and
the activations, contact by contact, for the controller's activation basis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles.basis import wrap_reactions_per_activation
from shoulder_drake.muscles.element_forces import assemble_forces, evaluate
from shoulder_drake.muscles.elements import (MembraneElements, compiled_stretch, fibre_stretch, line_stretch,
                                             subset_elements)
from shoulder_drake.muscles.integrator import axial_matvec, check_inputs, normal_speed_from_surface
from shoulder_drake.muscles.materials import FibreLaw
from shoulder_drake.muscles.membranes import MembraneModel, MembraneState
from shoulder_drake.muscles.wrap import depth_normal
from shoulder_drake.skeleton.vectors import cross3


@dataclass(frozen=True)
class MembraneLoads:
    """Forces the membranes apply on the bones at the current state (world frame).

    Attributes:
        attached_nodes: (Na,) node index of each attached node (= model.attached).
        attached_segment: (Na,) segment of each attached node.
        attached_end: (Na,) 0 origin, 1 insertion.
        attached_point: (Na, 3) node positions (application points) [m].
        attached_passive: (Na, 3) passive elastic force on each attached node [N].
        attached_active: (Na, 3) elastic force per unit activation of the node's segment [N].
        attached_damping: (Na, 3) damping reactions on attached nodes [N] (apart; zero when quiet).
        contact_node, contact_surface: (C,) active wrap contacts (depth > 0).
        contact_pair: (C,) their index among the model's wrap pairs.
        contact_point: (C, 3) application points (the contact nodes) [m].
        contact_force: (C, 3) force ON THE SURFACE [N] (activation-independent at fixed state).
        contact_normal: (C, 3) the surfaces' outward unit normals at the contact nodes, world.
        contact_active_normal: (C,) -n . g_act: the normal force per unit activation of its segment with
            which the membrane's elements press the contact node onto its surface at this shape [N]
            (g_act the node's elastic force per unit activation; negative where activation would lift
            the node off). In quasi-static contact the penalty force balances the node's elastic force,
            so this is the part of the contact reaction that follows the activation.
        surface_force: (S, 3) resultant force on each surface [N].
        surface_moment: (S, 3) its moment about the world origin [N m].
        line_stretch: (E,) line-mean fibre stretch of every element at this state
            (:func:`~shoulder_drake.muscles.elements.line_stretch`; None without fibre lines), for others that
            evaluate the same state (the coupling lines).
    """

    attached_nodes: NDArray[np.int64]
    attached_segment: NDArray[np.int64]
    attached_end: NDArray[np.int64]
    attached_point: NDArray[np.float64]
    attached_passive: NDArray[np.float64]
    attached_active: NDArray[np.float64]
    attached_damping: NDArray[np.float64]
    contact_node: NDArray[np.int64]
    contact_surface: NDArray[np.int64]
    contact_pair: NDArray[np.int64]
    contact_point: NDArray[np.float64]
    contact_force: NDArray[np.float64]
    contact_normal: NDArray[np.float64]
    contact_active_normal: NDArray[np.float64]
    surface_force: NDArray[np.float64]
    surface_moment: NDArray[np.float64]
    line_stretch: NDArray[np.float64] | None = None

    def attached_force(self, activation: ArrayLike) -> NDArray[np.float64]:
        """Elastic force on each attached node at the given activations [N], (Na, 3)."""
        a = np.asarray(activation, dtype=float)
        return self.attached_passive + a[self.attached_segment][:, None] * self.attached_active

    def attached_basis(self, n_segments: int) -> NDArray[np.float64]:
        """Dense basis (n_segments, Na, 3): force per unit activation of each segment [N]."""
        B = np.zeros((n_segments,) + self.attached_active.shape)
        B[self.attached_segment, np.arange(len(self.attached_segment))] = self.attached_active
        return B


def membrane_loads(model: MembraneModel, state: MembraneState, R_WS: ArrayLike, p_WS: ArrayLike,
                   activation: ArrayLike | None = None, w_WS: ArrayLike | None = None,
                   v_WSo: ArrayLike | None = None) -> MembraneLoads:
    """Forces on attached nodes (passive + per unit activation) and wrap reactions.

    Args:
        model: the model.
        state: current state (attached nodes at their current positions).
        R_WS, p_WS: current wrap-surface poses (world).
        activation: activations, used only for the damping reactions (the fibre damping
            depends on the fibre stiffness); the elastic forces are returned as a basis.
        w_WS, v_WSo: the surfaces' velocities, as for :func:`step` (the contacts' dissipation
            reacts on the surfaces too; the normal force on a node is never a pull).

    Returns:
        :class:`MembraneLoads`.

    Called once per simulated step, so it does only the work its outputs need: the fibre stretch of all
    elements once (for the lines' mean stretch and the contact nodes' active forces), the laws on the
    elements at the attachments, and the active fibre law on the elements touching a contact node. It
    gives the same arrays as the plain computation (:func:`_membrane_loads_reference`, kept for the tests).
    """
    R, p, activation = check_inputs(model, state, R_WS, p_WS, activation)
    static = _static(model)
    x, v = state.x, state.v
    el = model._att_elements  # exact for the attached nodes' forces, ~2/n_along of the work
    m, lam_f, lam_line = _fibre_stretches(model.elements, x)
    lam_bar = None if lam_line is None else lam_line.take(model._att_index)  # the active law needs whole lines
    ev = evaluate(el, x, activation, stiffness=None, energy=False, line_stretch_=lam_bar)
    A = model.attached
    f_pas = assemble_forces(el, ev.force_passive).take(A, axis=0)
    f_act = assemble_forces(el, ev.force_active).take(A, axis=0)
    # Damping reactions on attached nodes: -beta K_ax v (element-internal) and carrier reactions.
    damp = np.zeros((len(A), 3))
    if model.beta > 0:
        damp -= model.beta * _axial_matvec(static, el, ev, v).take(A, axis=0)
    if model.alpha > 0 and len(model.interior):
        rel = static.interior_mass * (v.take(model.interior, axis=0) - model.carrier @ v.take(A, axis=0))
        damp += model.alpha * (static.carrier_T @ rel)
    S = len(model.surfaces)
    if len(model.pair_node):
        depth, nrm = depth_normal(x.take(model.pair_node, axis=0), model.pair_surface, model.surfaces, R, p)
        finite = np.isfinite(nrm)
        pairs = np.flatnonzero((depth > 0) & finite[:, 0] & finite[:, 1] & finite[:, 2])
        k = model.pair_k.take(pairs)
        normal = nrm.take(pairs, axis=0)
        fn = k * depth.take(pairs)
        if model.contact_dissipation_time > 0 and len(pairs):
            vn_rel = normal_speed_from_surface(model, pairs, normal, x, v, p, w_WS, v_WSo)
            fn = np.maximum(fn - k * model.contact_dissipation_time * vn_rel, 0.0)
        cf = -fn[:, None] * normal  # reaction on the surface
    else:
        pairs = np.zeros(0, dtype=np.int64)
        normal = cf = np.zeros((0, 3))
    cn = model.pair_node.take(pairs)
    cs = model.pair_surface.take(pairs)
    cp = x.take(cn, axis=0)
    active_normal = -np.einsum("ci,ci->c", normal, _contact_active_force(model, static, m, lam_f, lam_line, cn))
    # per-surface sums, contact by contact in order (as np.add.at adds them)
    sdof = (3 * cs[:, None] + np.arange(3)).ravel()
    sf = np.bincount(sdof, weights=cf.ravel(), minlength=3 * S).reshape(S, 3).astype(float, copy=False)
    sm = np.bincount(sdof, weights=cross3(cp, cf).ravel(), minlength=3 * S).reshape(S, 3).astype(float, copy=False)
    return MembraneLoads(
        attached_nodes=A, attached_segment=model.attached_segment, attached_end=model.attached_end,
        attached_point=x.take(A, axis=0), attached_passive=f_pas, attached_active=f_act,
        attached_damping=damp, contact_node=cn, contact_surface=cs, contact_pair=pairs, contact_point=cp,
        contact_force=cf, contact_normal=normal, contact_active_normal=active_normal,
        surface_force=sf, surface_moment=sm, line_stretch=lam_line)


@dataclass
class _Static:
    """What :func:`membrane_loads` reuses from call to call on one model (``model.__dict__["_loads_static"]``)."""

    elements: MembraneElements  # the elements it was made for
    active_volume: NDArray[np.float64]  # (E,) the volume the active fibre law acts on (V_line w_e, else V0)
    interior_mass: NDArray[np.float64]  # (Ni, 1) the interior nodes' masses
    carrier_T: sp.csr_matrix  # (Na, Ni) model.carrier transposed (the same sums, in the same order)
    att_dof: NDArray[np.int64]  # (9 E_att,) node dof of each [element, node, xyz] of model._att_elements
    touching: _Touching | None = None  # the elements of the last call's contact forces


def _static(model: MembraneModel) -> _Static:
    cached = model.__dict__.get("_loads_static")
    if cached is None or cached.elements is not model.elements:
        el = model.elements
        tris = model._att_elements.tris
        cached = _Static(elements=el, active_volume=el.volume if el.line is None else el.active_volume,
                         interior_mass=model.mass[model.interior][:, None], carrier_T=sp.csr_matrix(model.carrier.T),
                         att_dof=(3 * tris[:, :, None] + np.arange(3)).ravel())
        model.__dict__["_loads_static"] = cached
    return cached


def _axial_matvec(static: _Static, el: MembraneElements, ev, y: NDArray) -> NDArray:
    """:func:`~shoulder_drake.muscles.integrator.axial_matvec` over ``model._att_elements`` (the same
    operations in the same order), with its scatter indices computed once."""
    yT = y.take(el.tris, axis=0).reshape(-1, 9).T  # (9, E)
    s = ev.axial * (ev.axial_dir * yT).sum(axis=0)
    f = (ev.axial_dir * s).T.reshape(-1, 3, 3)
    return np.bincount(static.att_dof, weights=f.ravel(), minlength=3 * el.n_nodes).reshape(-1, 3)


def _fibre_stretches(el: MembraneElements, x: NDArray) -> tuple[NDArray, NDArray, NDArray | None]:
    """F a0 (3, E), the fibre stretch |F a0| (E,) and the lines' mean stretch (E,) (None without lines) of
    every element: :func:`~shoulder_drake.muscles.elements.fibre_stretch` and
    :func:`~shoulder_drake.muscles.elements.line_stretch` in one pass, in ``evaluate``'s layout and arithmetic
    (compiled where numba is, :func:`~shoulder_drake.muscles.elements.compiled_stretch`: the same bits)."""
    compiled = compiled_stretch(el, x)
    if compiled is not None:
        m, lam, bar = compiled
        return m, lam, (None if el.line is None else bar)
    return _fibre_stretches_numpy(el, x)


def _fibre_stretches_numpy(el: MembraneElements, x: NDArray) -> tuple[NDArray, NDArray, NDArray | None]:
    """:func:`_fibre_stretches` in numpy."""
    X = np.take(x.T, el._tris_T, axis=1)  # X[k, i, e]
    cT = el._coef_T
    m = X[:, 0] * cT[0] + X[:, 1] * cT[1] + X[:, 2] * cT[2]
    lam = np.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    if el.line is None:
        return m, lam, None
    mean = np.bincount(el.line, weights=el.line_weight * lam, minlength=el.n_lines)
    return m, lam, mean.take(el.line)


def _contact_active_force(model: MembraneModel, static: _Static, m: NDArray, lam_f: NDArray,
                          lam_line: NDArray | None, nodes: NDArray) -> NDArray:
    """(len(nodes), 3) elastic force per unit activation of its segment on each of ``nodes`` [N]: the active
    fibre law of the elements touching them, -V_a W_a'(lambda_a) c_i u (``evaluate``'s ``force_active``, the
    same operations; lambda_a the line's mean stretch ``lam_line``, else the element's ``lam_f``; u = m / lam_f),
    from ``m`` and ``lam_f`` of :func:`_fibre_stretches`.

    The law is evaluated on a kept set of elements (:func:`_touching_elements`) that holds every element
    touching ``nodes``; the others add only to other nodes, and each node's sum has the same terms in the same
    order as over the touching elements alone, so the result is the same to the last bit."""
    if len(nodes) == 0:
        return np.zeros((0, 3))
    t = _touching_elements(model, static, nodes)
    lam_a = (lam_f if lam_line is None else lam_line).take(t.index)
    dw = t.law.active(lam_a, with_energy=False).dw
    u = m.take(t.index, axis=1) / np.maximum(lam_f.take(t.index), 1e-12)
    cu = t.coef * u[None, :, :]  # c_i u_k, [i, k, e]
    f = np.zeros(cu.shape)
    f -= (t.volume * dw) * cu
    g = np.bincount(t.dof, weights=f.ravel(), minlength=3 * model.n_nodes).reshape(-1, 3)
    return g.take(nodes, axis=0)


@dataclass(frozen=True)
class _Touching:
    """A set of elements for :func:`_contact_active_force`, and what the active law needs of them."""

    nodes: NDArray[np.bool_]  # (N,) the nodes all of whose elements are in the set
    n_nodes: int  # how many
    index: NDArray[np.int64]  # (n,) the elements touching those nodes, ascending
    law: FibreLaw  # the fibre law of these elements
    volume: NDArray[np.float64]  # (n,) their active volume
    coef: NDArray[np.float64]  # (3, 1, n) their c_i
    dof: NDArray[np.int64]  # (9 n,) node dof of each [node, xyz, element], as assemble_forces sums them


def _touching_elements(model: MembraneModel, static: _Static, nodes: NDArray) -> _Touching:
    """A set of elements that holds all those touching ``nodes``: the last call's while it does and is not
    much larger (the contact set changes little from one step to the next, and slicing the law and the
    geometry costs as much as evaluating it); otherwise the elements touching the last set's nodes and
    ``nodes`` together, while those nodes are at most about twice ``nodes``, else those touching ``nodes``."""
    kept = static.touching
    limit = 2 * len(nodes) + 32  # nodes in a set, so that it costs at most about twice the minimal one
    if kept is not None and kept.n_nodes <= limit and kept.nodes.take(nodes).all():
        return kept
    el = model.elements
    near = np.zeros(model.n_nodes, dtype=bool)
    near[nodes] = True
    if kept is not None:
        union = near | kept.nodes
        if np.count_nonzero(union) <= limit:
            near = union
    T = el._tris_T
    index = np.flatnonzero(near.take(T[0]) | near.take(T[1]) | near.take(T[2]))
    kept = _Touching(nodes=near, n_nodes=int(np.count_nonzero(near)), index=index, law=el.fibre_law.take(index),
                     volume=static.active_volume.take(index), coef=el._coef_T.take(index, axis=1)[:, None, :],
                     dof=(3 * T.take(index, axis=1)[:, None, :] + np.arange(3)[None, :, None]).ravel())
    static.touching = kept
    return kept


def bone_forces(model: MembraneModel, state: MembraneState, R_WS: ArrayLike, p_WS: ArrayLike,
                activation: ArrayLike) -> NDArray[np.float64]:
    """The forces the membranes apply to the bones at ``activation``, as one flat array [N]: each attached
    node's elastic and damping force (Na x 3), then each wrap surface's resultant reaction (S x 3); for
    watching a settle (:func:`shoulder_drake.muscles.integrator.settle`)."""
    loads = membrane_loads(model, state, R_WS, p_WS, np.zeros(model.n_segments))
    return np.concatenate([(loads.attached_force(activation) + loads.attached_damping).ravel(),
                           loads.surface_force.ravel()])


def _membrane_loads_reference(model: MembraneModel, state: MembraneState, R_WS: ArrayLike, p_WS: ArrayLike,
                              activation: ArrayLike | None = None, w_WS: ArrayLike | None = None,
                              v_WSo: ArrayLike | None = None) -> MembraneLoads:
    """:func:`membrane_loads` the plain way (the implementation it replaced), for the tests that compare them."""
    R, p, activation = check_inputs(model, state, R_WS, p_WS, activation)
    el = model._att_elements  # exact for the attached nodes' forces, ~2/n_along of the work
    lam_line = line_stretch(model.elements, state.x) if model.elements.line is not None else None
    lam_bar = None if lam_line is None else lam_line[model._att_index]  # the active law needs whole lines
    ev = evaluate(el, state.x, activation, stiffness=None, energy=False, line_stretch_=lam_bar)
    A = model.attached
    f_pas = assemble_forces(el, ev.force_passive)[A]
    f_act = assemble_forces(el, ev.force_active)[A]
    # Damping reactions on attached nodes: -beta K_ax v (element-internal) and carrier reactions.
    damp = np.zeros((len(A), 3))
    if model.beta > 0:
        damp -= model.beta * axial_matvec(el, ev, state.v)[A]
    if model.alpha > 0 and len(model.interior):
        I = model.interior
        rel = model.mass[I, None] * (state.v[I] - model.carrier @ state.v[A])
        damp += model.alpha * (model.carrier.T @ rel)
    S = len(model.surfaces)
    if len(model.pair_node):
        depth, nrm = depth_normal(state.x[model.pair_node], model.pair_surface, model.surfaces, R, p)
        on = (depth > 0) & np.isfinite(nrm).all(axis=1)
        fn = model.pair_k[on] * depth[on]
        if model.contact_dissipation_time > 0 and on.any():
            vn_rel = normal_speed_from_surface(model, np.flatnonzero(on), nrm[on], state.x, state.v, p, w_WS, v_WSo)
            fn = np.maximum(fn - model.pair_k[on] * model.contact_dissipation_time * vn_rel, 0.0)
        cf = -fn[:, None] * nrm[on]  # reaction on the surface
    else:
        on = np.zeros(0, bool)
        cf = np.zeros((0, 3))
    cn = model.pair_node[on]
    cs = model.pair_surface[on]
    cp = state.x[cn]
    normal = nrm[on] if len(model.pair_node) else np.zeros((0, 3))
    active_normal = -np.einsum("ci,ci->c", normal, _active_node_force_reference(model, state.x, cn, lam_line))
    sf = np.zeros((S, 3))
    sm = np.zeros((S, 3))
    np.add.at(sf, cs, cf)
    np.add.at(sm, cs, cross3(cp, cf))
    return MembraneLoads(
        attached_nodes=A, attached_segment=model.attached_segment, attached_end=model.attached_end,
        attached_point=state.x[A].copy(), attached_passive=f_pas, attached_active=f_act,
        attached_damping=damp, contact_node=cn, contact_surface=cs, contact_pair=np.flatnonzero(on), contact_point=cp,
        contact_force=cf, contact_normal=normal, contact_active_normal=active_normal,
        surface_force=sf, surface_moment=sm, line_stretch=lam_line)


def _active_node_force_reference(model: MembraneModel, x: NDArray, nodes: NDArray, lam_line: NDArray | None) -> NDArray:
    """(len(nodes), 3) elastic force per unit activation of its segment on each of ``nodes`` [N]: the fibre
    law over the elements touching them only (with their lines' mean stretch ``lam_line``, (E,))."""
    if len(nodes) == 0:
        return np.zeros((0, 3))
    near = np.zeros(model.n_nodes, dtype=bool)
    near[nodes] = True
    touching = near[model.elements.tris].any(axis=1)
    el = subset_elements(model.elements, touching)
    ev = evaluate(el, x, None, parts="fibre", energy=False,
                  line_stretch_=None if lam_line is None else lam_line[touching])
    return assemble_forces(el, ev.force_active)[nodes]


def wrap_reaction_split(model: MembraneModel, loads: MembraneLoads, activation: ArrayLike
                        ) -> tuple[NDArray, NDArray, NDArray]:
    """Each wrap contact's segment and its reaction on the surface split into a passive part and a part
    per unit activation (:func:`shoulder_drake.muscles.basis.wrap_reactions_per_activation`: from each
    contact node's elastic force per unit activation, bounded by the segment's end forces in ``loads``).

    Returns:
        (segment (C,), passive (C, 3) [N], active (C, 3) [N per unit activation]) per contact of
        ``loads``, with ``passive + activation[segment] active = loads.contact_force``.
    """
    seg = model.node_segment[loads.contact_node]
    t_act = np.bincount(loads.attached_segment, np.linalg.norm(loads.attached_active, axis=1),
                        minlength=model.n_segments)
    passive, active = wrap_reactions_per_activation(loads.contact_force, loads.contact_normal,
                                                    loads.contact_active_normal, seg, loads.contact_node,
                                                    activation, t_act)
    return seg, passive, active


@dataclass(frozen=True)
class SegmentDiagnostics:
    """Per-segment diagnostics at the current state.

    Attributes:
        names: segment names.
        origin_force: (S, 3) total elastic force on the origin nodes [N] (world).
        insertion_force: (S, 3) the same on the insertion nodes [N].
        mean_stretch: (S,) volume-weighted mean fibre stretch [-].
        max_stretch: (S,) largest element fibre stretch [-].
        n_contacts: (S,) number of active (node, surface) wrap contacts.
        max_depth: (S,) deepest wrap penetration [m] (0 without contact).
    """

    names: tuple[str, ...]
    origin_force: NDArray[np.float64]
    insertion_force: NDArray[np.float64]
    mean_stretch: NDArray[np.float64]
    max_stretch: NDArray[np.float64]
    n_contacts: NDArray[np.int64]
    max_depth: NDArray[np.float64]


def diagnostics(model: MembraneModel, state: MembraneState, R_WS: ArrayLike, p_WS: ArrayLike,
                activation: ArrayLike | None = None, loads: MembraneLoads | None = None
                ) -> SegmentDiagnostics:
    """Forces at origin and insertion, fibre stretch statistics and wrap contacts per segment.

    Args:
        model, state, R_WS, p_WS: as for :func:`membrane_loads`.
        activation: (n_segments,) activations (default 0).
        loads: the :func:`membrane_loads` of this state, if already computed (saves time).

    Returns:
        :class:`SegmentDiagnostics`.
    """
    R, p, a = check_inputs(model, state, R_WS, p_WS, activation)
    el = model.elements
    S = model.n_segments
    if loads is None:
        loads = membrane_loads(model, state, R, p, a)
    f = loads.attached_force(a)
    orig = np.zeros((S, 3))
    ins = np.zeros((S, 3))
    o = model.attached_end == 0
    np.add.at(orig, model.attached_segment[o], f[o])
    np.add.at(ins, model.attached_segment[~o], f[~o])
    lam = fibre_stretch(el, state.x)
    vol = np.bincount(el.segment, weights=el.volume, minlength=S)
    mean = np.bincount(el.segment, weights=el.volume * lam, minlength=S) / np.maximum(vol, 1e-300)
    mx = np.full(S, -np.inf)
    np.maximum.at(mx, el.segment, lam)
    seg_c = model.node_segment[loads.contact_node]
    nc = np.bincount(seg_c, minlength=S)
    depth = np.zeros(S)
    if len(loads.contact_node):
        np.maximum.at(depth, seg_c, np.linalg.norm(loads.contact_force, axis=1) / model.pair_k[loads.contact_pair])
    return SegmentDiagnostics(names=model.segment_names, origin_force=orig, insertion_force=ins,
                              mean_stretch=mean, max_stretch=mx, n_contacts=nc, max_depth=depth)


def kinetic_energy(model: MembraneModel, state: MembraneState) -> float:
    """Kinetic energy of the interior nodes [J]."""
    I = model.interior
    return float(0.5 * np.sum(model.mass[I, None] * state.v[I] ** 2))
