"""Finite-element membrane muscles as a discrete Drake system.

:class:`MembraneMuscles` is a thin shell around the numerics of
:mod:`shoulder_drake.muscles.membranes` for the membranes of a
:class:`~shoulder_drake.muscles.assembly.MuscleAssembly`. It and the plant take turns (a staggered
step, DESIGN §4):

* discrete state: the positions and velocities of all membrane nodes (world) at the last update, the
  activations then, and that update's time;
* the membranes *now*: one linearly-implicit step from the stored state over the time since, with the
  attached nodes and the wrap surfaces at the bones' current poses and velocities (the bones have just
  been stepped) and the stored activations, which drove that interval; each update stores it. So the
  membranes always step with their boundary where the bones really are, not where a constant velocity
  would have put them;
* outputs, from the membranes now: the spatial forces of the attachments and of the wrap contacts on
  each bone, for the plant's ``applied_spatial_force`` port; the activation basis (passive + per unit
  activation of each segment, per body) for the controller, in which the wrap reactions follow the
  activations (``wrap_reactions_follow_activation``; measured at 5 x 9 without it: the deltoids' reaction on
  the scapula's ``deltsca`` ellipsoid, 1.3 kN, grew with their activation step after step while the
  controller took it as passive, and the co-contraction escalated, summed activation 1.1 -> 6.4 and
  |JRF| 502 %BW at 46 deg; with it 1.0 and 77 %BW); the implicit stiffness lines
  (:mod:`shoulder_drake.muscles.coupling`) that the plant carries as constraints so the bones feel the
  membranes' stiffness within their step (:mod:`shoulder_drake.systems.membrane_coupling`); and
  diagnostics per segment.

Torn muscles are simply not in the assembly: they exert nothing.

Ports:
    inputs  ``plant_state`` (with a ``plant``), or ``body_poses`` and ``body_spatial_velocities`` (the
            plant's ports, for the system on its own); ``activations`` (S, in [0, 1]).
    outputs ``spatial_forces`` (``list[ExternallyAppliedSpatialForce]``, one per body, at Bo),
            ``muscle_basis`` (:class:`~shoulder_drake.muscles.basis.ActivationBasis`),
            ``coupling_lines`` (:class:`~shoulder_drake.muscles.coupling.CouplingLines`),
            ``diagnostics`` (S x 6: |force at origin| N, |force at insertion| N, mean and max fibre
            stretch, wrap contacts, deepest wrap penetration m; row-major by segment).
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem, ValueProducer

from shoulder_drake.muscles.assembly import MuscleAssembly, body_poses
from shoulder_drake.muscles.basis import ActivationBasis, externally_applied_forces, point_force_to_spatial
from shoulder_drake.skeleton.vectors import cross3
from shoulder_drake.muscles.coupling import CouplingLines, CouplingModel
from shoulder_drake.muscles.integrator import step, surface_point_velocity
from shoulder_drake.muscles.loads import MembraneLoads, diagnostics, membrane_loads, wrap_reaction_split
from shoulder_drake.muscles.membranes import MembraneState

#: The forms of the ``coupling_lines`` output (:class:`MembraneMuscles`).
COUPLING_LINES = ("body", "patch")

#: Diagnostics per segment, in the order of the ``diagnostics`` output.
DIAGNOSTIC_FIELDS = ("origin_force_N", "insertion_force_N", "mean_stretch", "max_stretch", "wrap_contacts",
                     "max_wrap_depth_m")


class _Now(NamedTuple):
    """The membranes now (cache entry "membranes now"): the state after the staggered step, the wrap
    surfaces' poses and velocities, the loads, and the poses of the bodies the membranes act on (world)."""

    state: MembraneState
    R_WS: np.ndarray  # (S, 3, 3)
    p_WS: np.ndarray  # (S, 3)
    w_WS: np.ndarray  # (S, 3) rad/s
    v_WSo: np.ndarray  # (S, 3) m/s, of the surfaces' origins
    loads: MembraneLoads
    R_WB: np.ndarray  # (B, 3, 3)
    p_WBo: np.ndarray  # (B, 3)


class MembraneMuscles(LeafSystem):
    """The membranes of ``muscles`` acting on the bodies of the plant.

    Args:
        muscles: the :class:`~shoulder_drake.muscles.assembly.MuscleAssembly`.
        time_step: the update period (s): the plant's time step.
        initial_state: the membrane state at the start (default: the reference).
        plant: the plant; given, the bones' poses come from its ``plant_state`` (an input that changing the
            plant's parameters, such as the coupling constraints, does not invalidate), else from the
            ``body_poses`` and ``body_spatial_velocities`` inputs.
        fixed_bodies: bodies that never move (no coupling lines on them; default with a ``plant``: the
            bodies welded to the world).
        wrap_reactions_follow_activation: in the basis (and so in the forces), each wrap contact's
            reaction on its bone has a part per unit activation of its segment: the normal part of the
            contact node's elastic force per unit activation at the current shape, which the surface
            balances in quasi-static contact, so raising a muscle's activation raises its wrap reactions
            at once (a node on two surfaces shares it between them). At the activations
            the membranes were stepped with, the reactions are exactly the membranes' penalty reactions
            (:func:`shoulder_drake.muscles.basis.wrap_reactions_per_activation`). False: the reactions are
            passive (fixed at the state), the exact split of the forces at a fixed state.
        coupling_lines: "body" (default): the ``coupling_lines`` output gives at most six lines per bone, the
            same coupling exactly (:func:`shoulder_drake.muscles.coupling.per_body_lines`); "patch": a line per
            direction of each lumped half patch (~210 at the default mesh), for comparison.
    """

    def __init__(self, muscles: MuscleAssembly, time_step: float, initial_state: MembraneState | None = None,
                 plant=None, fixed_bodies: tuple[int, ...] | None = None,
                 wrap_reactions_follow_activation: bool = True, coupling_lines: str = "body"):
        super().__init__()
        self._m = muscles
        self._model = muscles.membranes
        self._h = float(time_step)
        self._names = muscles.segment_names
        S, N = len(self._names), self._model.n_nodes
        self._N, self._S = N, S
        x0 = initial_state if initial_state is not None else MembraneState(self._model.x_ref.copy(),
                                                                           np.zeros_like(self._model.x_ref))
        # [x (3N), v (3N), activations of the interval since (S), time of the stored state]
        self._state_index = self.DeclareDiscreteState(np.concatenate([x0.x.ravel(), x0.v.ravel(), np.zeros(S), [0.0]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)

        self._plant = plant
        if plant is not None:
            self._plant_context = plant.CreateDefaultContext()
            self._plant_state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
            pose_tickets = {self._plant_state.ticket()}
            if fixed_bodies is None:
                fixed_bodies = tuple(int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body()))
        else:
            self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
            self._velocities = self.DeclareAbstractInputPort("body_spatial_velocities",
                                                             AbstractValue.Make([SpatialVelocity()]))
            pose_tickets = {self._poses.ticket(), self._velocities.ticket()}
        self._wrap_follows_activation = bool(wrap_reactions_follow_activation)
        if coupling_lines not in COUPLING_LINES:
            raise ValueError(f"coupling_lines must be one of {COUPLING_LINES}, got {coupling_lines!r}")
        self._coupling = CouplingModel(self._model, muscles.attached_body, muscles.surface_body,
                                       skip_bodies=tuple(fixed_bodies or ()), per_body=coupling_lines == "body")
        self._activations = self.DeclareVectorInputPort("activations", S)

        # Attached nodes and wrap contacts -> bodies (sums over nodes as one matrix product per step).
        bodies = list(muscles.body_indices)
        self._bodies = tuple(bodies)
        self._column = {b: k for k, b in enumerate(bodies)}
        self._column_of = np.full(max(bodies) + 1, -1, dtype=int)
        self._column_of[bodies] = np.arange(len(bodies))
        self._att_col = np.array([self._column[int(b)] for b in muscles.attached_body], dtype=int)
        self._surf_col = np.array([self._column[int(b)] for b in muscles.surface_body], dtype=int)
        self._body_index_array = [int(b) for b in bodies]

        # The membranes now (the staggered step) and everything computed from them. Not on the activation
        # input: the controller reads the basis to choose the activations.
        self._now_cache = self.DeclareCacheEntry(
            "membranes now", ValueProducer(allocate=AbstractValue.Make(object()).Clone, calc=self._calc_now),
            {self.discrete_state_ticket(self._state_index), self.time_ticket()} | pose_tickets)
        self._basis_cache = self.DeclareCacheEntry(
            "activation basis",
            ValueProducer(allocate=AbstractValue.Make(ActivationBasis.empty(self._names)).Clone,
                          calc=self._calc_basis),
            {self._now_cache.ticket()})
        self._lines_cache = self.DeclareCacheEntry(
            "coupling lines", ValueProducer(allocate=AbstractValue.Make(CouplingLines.empty()).Clone,
                                            calc=self._calc_lines),
            {self._now_cache.ticket()})
        self.DeclareAbstractOutputPort("muscle_basis", lambda: AbstractValue.Make(ActivationBasis.empty(self._names)),
                                       lambda c, out: out.set_value(self._basis_cache.Eval(c)),
                                       prerequisites_of_calc={self._basis_cache.ticket()})
        self.DeclareAbstractOutputPort("coupling_lines", lambda: AbstractValue.Make(CouplingLines.empty()),
                                       lambda c, out: out.set_value(self._lines_cache.Eval(c)),
                                       prerequisites_of_calc={self._lines_cache.ticket()})
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._calc_forces)
        self.DeclareVectorOutputPort("diagnostics", S * len(DIAGNOSTIC_FIELDS), self._calc_diagnostics)

    @property
    def segment_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def assembly(self) -> MuscleAssembly:
        return self._m

    def _stored(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def membrane_state(self, context) -> MembraneState:
        """The stored membrane node positions and velocities (world): the state at the last update (copies)."""
        z = self._stored(context)
        return MembraneState(z[: 3 * self._N].reshape(-1, 3).copy(), z[3 * self._N: 6 * self._N].reshape(-1, 3).copy())

    def set_membrane_state(self, context, state: MembraneState, activations: np.ndarray | None = None) -> None:
        """Store node positions and velocities (world) as the state at the context's time (the membranes
        now, with no step due), and optionally the activations they hold (for the coupling lines)."""
        z = self._stored(context).copy()
        z[: 6 * self._N] = np.concatenate([state.x.ravel(), state.v.ravel()])
        if activations is not None:
            z[6 * self._N: 6 * self._N + self._S] = np.clip(activations, 0.0, 1.0)
        z[-1] = context.get_time()
        context.SetDiscreteState(self._state_index, z)

    def current_state(self, context) -> tuple[MembraneState, np.ndarray, np.ndarray]:
        """The membranes now (attached nodes at the bones' current poses), and the wrap surfaces'
        orientations (S, 3, 3) and origins (S, 3) in the world."""
        now = self._now_cache.Eval(context)
        return now.state, now.R_WS, now.p_WS

    def _held_activations(self, context) -> np.ndarray:
        """The activations the membranes were last stepped with (S,)."""
        return self._stored(context)[6 * self._N: 6 * self._N + self._S]

    # --------------------------------------------------------------- per step
    def _bodies_state(self, context):
        """(R (B, 3, 3), p (B, 3), w (B, 3), v (B, 3)) of the bodies the membranes act on, world."""
        idx = self._body_index_array
        if self._plant is not None:
            plant, pc = self._plant, self._plant_context
            plant.SetPositionsAndVelocities(pc, self._plant_state.Eval(context))
            poses = [plant.EvalBodyPoseInWorld(pc, plant.get_body(BodyIndex(b))) for b in idx]
            vels = [plant.EvalBodySpatialVelocityInWorld(pc, plant.get_body(BodyIndex(b))) for b in idx]
        else:
            all_poses, all_vels = self._poses.Eval(context), self._velocities.Eval(context)
            poses, vels = [all_poses[b] for b in idx], [all_vels[b] for b in idx]
        R = np.array([X.rotation().matrix() for X in poses]).reshape(-1, 3, 3)
        p = np.array([X.translation() for X in poses]).reshape(-1, 3)
        w = np.array([V.rotational() for V in vels]).reshape(-1, 3)
        v = np.array([V.translational() for V in vels]).reshape(-1, 3)
        return R, p, w, v

    def _calc_now(self, context, value) -> None:
        R, p, w, v0 = self._bodies_state(context)
        ca, cs = self._att_col, self._surf_col
        x_att = np.einsum("nij,nj->ni", R[ca], self._m.p_BA) + p[ca]
        v_att = v0[ca] + cross3(w[ca], x_att - p[ca])
        R_WS = R[cs] @ self._m.R_BS
        p_WS = np.einsum("sij,sj->si", R[cs], self._m.p_BS) + p[cs]
        w_WS = w[cs]  # the surfaces' velocities, for the contacts' dissipation
        v_WSo = v0[cs] + cross3(w[cs], p_WS - p[cs])
        stored = self.membrane_state(context)
        elapsed = context.get_time() - self._stored(context)[-1]
        if elapsed > 1e-12:
            state = step(self._model, stored, x_att, v_att, R_WS, p_WS, self._held_activations(context), elapsed,
                         w_WS=w_WS, v_WSo=v_WSo)
        else:  # no step due (the initial state): the stored nodes, the attached ones where the bones are
            A = self._model.attached
            x, vel = stored.x.copy(), stored.v.copy()
            x[A], vel[A] = x_att, v_att
            state = MembraneState(x, vel)
        loads = membrane_loads(self._model, state, R_WS, p_WS, np.zeros(self._S), w_WS=w_WS, v_WSo=v_WSo)
        value.set_value(_Now(state, R_WS, p_WS, w_WS, v_WSo, loads, R, p))

    def _calc_basis(self, context, value) -> None:
        now = self._now_cache.Eval(context)
        loads, origin = now.loads, now.p_WBo
        B, S = len(self._bodies), len(self._names)
        r_att = loads.attached_point - origin[self._att_col]
        # sums per (segment,) body as bincounts: in index order from zero, as np.add.at adds (bit for bit)
        rows = [self._att_col]
        f_passive = [point_force_to_spatial(r_att, loads.attached_passive + loads.attached_damping)]
        cells = [loads.attached_segment * B + self._att_col]
        f_active = [point_force_to_spatial(r_att, loads.attached_active)]
        if len(loads.contact_force):
            cols = self._surf_col[loads.contact_surface]
            r_c = loads.contact_point - origin[cols]
            rows.append(cols)
            if self._wrap_follows_activation:
                # each contact's reaction follows its node's elastic force per unit activation: unchanged at
                # the activations the membranes were stepped with
                seg, f_pas, f_act = wrap_reaction_split(self._model, loads, self._held_activations(context))
                f_passive.append(point_force_to_spatial(r_c, f_pas))
                cells.append(seg * B + cols)
                f_active.append(point_force_to_spatial(r_c, f_act))
            else:
                f_passive.append(point_force_to_spatial(r_c, loads.contact_force))
        passive = _sum_rows(np.concatenate(rows), np.concatenate(f_passive), B)
        active = _sum_rows(np.concatenate(cells), np.concatenate(f_active), S * B).reshape(S, B, 6)
        value.set_value(ActivationBasis(self._names, self._bodies, passive, active))

    def _calc_lines(self, context, value) -> None:
        now = self._now_cache.Eval(context)
        loads = now.loads  # the same state: its contacts and line stretch
        lines = self._coupling.lines(
            now.state.x, now.state.v, self._held_activations(context), self._h, surfaces=(now.R_WS, now.p_WS),
            surface_velocity=lambda s, pts: surface_point_velocity(pts, s, now.p_WS, now.w_WS, now.v_WSo),
            contacts=(loads.contact_pair, loads.contact_normal), line_stretch_=loads.line_stretch)
        c = self._column_of[lines.body]
        p_BP = np.einsum("lji,lj->li", now.R_WB[c], lines.p_WP - now.p_WBo[c])  # R_WB^T (p_WP - p_WBo)
        value.set_value(replace(lines, p_BP=p_BP))

    def _calc_forces(self, context, out) -> None:
        a = np.clip(self._activations.Eval(context), 0.0, 1.0)
        out.set_value(externally_applied_forces(self._basis_cache.Eval(context), a))

    def _calc_diagnostics(self, context, out) -> None:
        now = self._now_cache.Eval(context)
        a = np.clip(self._activations.Eval(context), 0.0, 1.0)
        d = diagnostics(self._model, now.state, now.R_WS, now.p_WS, a, loads=now.loads)
        table = np.column_stack([np.linalg.norm(d.origin_force, axis=1), np.linalg.norm(d.insertion_force, axis=1),
                                 d.mean_stretch, d.max_stretch, d.n_contacts, d.max_depth])
        out.SetFromVector(table.ravel())

    def _update(self, context, discrete_state) -> None:
        state = self._now_cache.Eval(context).state
        a = np.clip(self._activations.Eval(context), 0.0, 1.0)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate([state.x.ravel(), state.v.ravel(), a, [context.get_time()]]))


def _sum_rows(index: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
    """(n, 6) sums of the (m, 6) ``rows`` by ``index`` (m,), each sum in index order from zero."""
    flat = (6 * index[:, None] + np.arange(6)).ravel()
    return np.bincount(flat, weights=rows.ravel(), minlength=6 * n).reshape(n, 6)


def AddMembraneMuscles(builder, model, muscles: MuscleAssembly, *, name: str = "membrane_muscles",
                       settle_initial: bool = True, initial_positions: np.ndarray | None = None,
                       initial_state: MembraneState | None = None, coupling_lines: str = "body",
                       connect_forces: bool = True) -> MembraneMuscles:
    """Add :class:`MembraneMuscles` for ``model`` and wire it to the plant (the plant's state in, spatial
    forces out). Connect ``activations`` yourself (e.g. from the controller); for the implicit coupling,
    simulate with :meth:`shoulder_drake.systems.membrane_coupling.MembraneCoupling.monitor`.

    Args:
        builder: the diagram builder holding ``model``'s plant.
        model: the :class:`~shoulder_drake.skeleton.model.ShoulderModel`.
        muscles: from :func:`shoulder_drake.muscles.assembly.assemble_muscles` for this model.
        settle_initial: start from the membranes settled at the initial pose (needed for a reverse
            implant, whose humerus is displaced from where the membranes were meshed, and for a motion
            that does not start at the rest pose).
        initial_positions: the plant's joint positions at the start (default: the rest pose).
        initial_state: the membranes' state at the start, already settled there (e.g. from
            :func:`shoulder_drake.study.preparation.prepare`); replaces ``settle_initial``.
        coupling_lines: as for :class:`MembraneMuscles` (the plant's coupling slots must be counted the same
            way: :func:`shoulder_drake.systems.membrane_coupling.coupling_slot_counts`).
        connect_forces: connect ``spatial_forces`` to the plant's ``applied_spatial_force`` input (False: the
            caller sums them with other forces, e.g.
            :func:`shoulder_drake.systems.landmark_springs.AddSpatialForceSum`).
    """
    plant = model.plant
    initial = initial_state
    if initial is None and settle_initial:
        initial = muscles.initial_state(body_poses(plant, initial_positions), h=plant.time_step())
    system = builder.AddSystem(MembraneMuscles(muscles, plant.time_step(), initial, plant=plant,
                                               coupling_lines=coupling_lines))
    system.set_name(name)
    builder.Connect(plant.get_state_output_port(), system.GetInputPort("plant_state"))
    if connect_forces:
        builder.Connect(system.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    return system
