"""Inverse-dynamics tracking controller: one QP per control step for the muscle activations.

A shell of ports over the numerics of :mod:`shoulder_drake.control`: each control step it predicts the next
generalized velocities as an affine function of the activations (:mod:`~shoulder_drake.control.plant_step`,
consistent with the plant's implicit SAP step), asks the tracked landmarks for the velocities of the
tracking law (:mod:`~shoulder_drake.control.tracking`), sums the objective's terms
(:mod:`~shoulder_drake.control.objective`) and solves the QP (:mod:`~shoulder_drake.control.qp`), optionally
with the glenoid stability cone (:mod:`~shoulder_drake.control.stability`).

The activations are computed from the inputs at the current time (direct feedthrough), so the plant step at
time t uses the activations computed from the state at t, which is what the prediction assumes; a periodic
discrete update at the control period stores them (the damping term's a_prev, the fallback when a solve
fails, the failure count). With a control period longer than the plant step they are held in between.

Ports:
    inputs  ``plant_state`` (nq + nv), ``target_positions`` (3L, m), ``target_velocities`` (3L, m/s),
            ``target_accelerations`` (3L, m/s², optional feedforward of the PD law),
            ``muscle_basis`` (:class:`~shoulder_drake.muscles.basis.ActivationBasis`),
            ``contact_results`` (``ContactResults`` of the last step; optional),
            ``membrane_coupling`` (:class:`~shoulder_drake.muscles.coupling.CouplingLines` the plant carries as
            implicit constraints in the coming step; optional),
            ``applied_spatial_forces`` (``ExternallyAppliedSpatialForce`` list: other known forces the plant
            gets in the coming step, e.g. :mod:`~shoulder_drake.systems.landmark_springs`; optional).
    outputs ``activations`` (S), ``failures`` (1, count), ``tracking_error`` (L, m), ``solve_time`` (1, s),
            ``solver_status`` (1: 0 solved, 1 failed and kept the last), ``stability_infeasible`` (1: 1 where
            the stability constraint is on and no activation met it, so the step was solved without it),
            ``predicted_jrf_G`` (3, N: the
            predicted GH reaction on the glenoid in the glenoid frame, with the stability constraint; NaN
            without), ``predicted_velocities`` (nv: the v⁺ the QP's solution predicts; NaN between control
            instants and after the initial static solve).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import Context, LeafSystem, ValueProducer
from pydrake.systems.primitives import ZeroOrderHold

from shoulder_drake.control import objective
from shoulder_drake.control.plant_step import LandmarkKinematics, PlantStepModel
from shoulder_drake.control.qp import ActivationQP
from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.control.stability import GlenoidStability, JointReactionPrediction
from shoulder_drake.control.tracking import velocity_targets
from shoulder_drake.muscles.basis import ActivationBasis
from shoulder_drake.muscles.coupling import CouplingLines


@dataclass
class ControlResult:
    """One control step's outcome."""

    activations: np.ndarray
    failed: bool = False
    solve_time: float = 0.0
    tracking_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    jrf_G: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    time: float = -np.inf
    predicted_v: np.ndarray | None = None  # the predicted next generalized velocities (diagnostics)
    cone_infeasible: bool = False  # no activation met the stability cone: solved without it


@dataclass(frozen=True)
class OneStepPrediction:
    """The controller's model of one plant step (SI units, world frame): v⁺ = v0 + P a.

    Attributes:
        v, v0: (nv,) the current velocities and the next ones with all activations zero.
        P: (nv, S) the next velocities' change per unit activation.
        landmark_jacobians: tracked landmark name -> (3, nv) translational Jacobian J (ṗ = J v).
        landmark_velocity_targets: tracked landmark name -> (3,) the velocity the QP asks of it [m/s].
    """

    v: np.ndarray
    v0: np.ndarray
    P: np.ndarray
    landmark_jacobians: dict[str, np.ndarray]
    landmark_velocity_targets: dict[str, np.ndarray]


class _Stored:
    """Layout of the discrete state: activations (S), failures, solve time, status, stamp, tracking error (L),
    predicted reaction (3), the stability cone's infeasibility."""

    def __init__(self, S: int, L: int) -> None:
        self.a = slice(0, S)
        self.failures, self.solve_time, self.status, self.stamp = S, S + 1, S + 2, S + 3
        self.error = slice(S + 4, S + 4 + L)
        self.jrf = slice(S + 4 + L, S + 7 + L)
        self.infeasible = S + 7 + L
        self.size = S + 8 + L

    def initial(self) -> np.ndarray:
        x = np.zeros(self.size)
        x[self.stamp] = -np.inf  # no solve yet: the first control instant solves
        return x

    def pack(self, r: ControlResult, failures: float, t: float) -> np.ndarray:
        x = np.empty(self.size)
        x[self.a] = r.activations
        x[self.failures], x[self.solve_time], x[self.status], x[self.stamp] = failures, r.solve_time, r.failed, t
        x[self.error] = r.tracking_error
        x[self.jrf] = r.jrf_G
        x[self.infeasible] = r.cone_infeasible
        return x


class InverseDynamicsController(LeafSystem):
    """The tracking QP as a discrete LeafSystem.

    Args:
        plant: the (finalized, discrete) plant being controlled; the controller makes its own context.
        landmark_frames: the tracked landmarks, in the order of the target ports, name -> frame.
        segment_names: the S muscle segments, in the order of the basis and the activation output.
        settings: :class:`~shoulder_drake.control.settings.ControllerSettings`.
        stability: :class:`~shoulder_drake.control.stability.GlenoidStability`, for the stability constraint.
        ligaments: ids of the plant's distance constraints that are ligaments (default: all; the membrane
            coupling's constraints come through the ``membrane_coupling`` input instead).
        inspector: the scene graph's inspector, to read contact parameters (needed once a contact occurs).
        max_isometric_forces: (S,) the segments' maximal isometric forces (N), for the effort weighting
            ``"max_isometric_force"`` (the default; :attr:`MuscleAssembly.max_isometric_forces`).
    """

    def __init__(self, plant: MultibodyPlant, landmark_frames: dict[str, Frame], segment_names,
                 settings: ControllerSettings | None = None, stability: GlenoidStability | None = None,
                 ligaments=None, inspector=None, max_isometric_forces=None):
        super().__init__()
        self._settings = s = settings or ControllerSettings()
        self._frames = dict(landmark_frames)
        self._segments = tuple(segment_names)
        if max_isometric_forces is None and s.effort_weighting != "uniform":
            raise ValueError(f"effort weighting '{s.effort_weighting}' needs the segments' max_isometric_forces")
        self._effort_scale = s.effort_scale(np.ones(len(self._segments)) if max_isometric_forces is None
                                            else max_isometric_forces)
        if len(self._effort_scale) != len(self._segments):
            raise ValueError(f"{len(self._effort_scale)} max_isometric_forces for {len(self._segments)} segments")
        if s.stability_constraint and stability is None:
            raise ValueError("the stability constraint needs a GlenoidStability (gh joint, glenoid frame, outline)")
        self._model = PlantStepModel(plant, ligaments, inspector)
        self._h = self._model.h
        self._period = s.control_period or self._h
        self._weights = np.array([s.landmark_weight(n, f.body().name()) for n, f in self._frames.items()])
        self._landmarks = LandmarkKinematics(plant, list(self._frames.values()))
        self._reaction = (JointReactionPrediction(self._model, stability, s.stability_margin_m)
                          if s.stability_constraint else None)
        self._qp = ActivationQP(len(self._segments), s.solver)
        self._qp_free: ActivationQP | None = None  # the same QP without the stability cone (its fallback)
        self._memo = None
        #: the ZeroOrderHold feeding ``contact_results``, set by :func:`AddInverseDynamicsController`
        self.contact_hold: ZeroOrderHold | None = None
        S, L, nv = len(self._segments), len(self._frames), plant.num_velocities()
        self._layout = _Stored(S, L)

        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._p_port = self.DeclareVectorInputPort("target_positions", 3 * L)
        self._v_port = self.DeclareVectorInputPort("target_velocities", 3 * L)
        self._a_port = self.DeclareVectorInputPort("target_accelerations", 3 * L)
        self._basis_port = self.DeclareAbstractInputPort(
            "muscle_basis", AbstractValue.Make(ActivationBasis.empty(self._segments)))
        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._coupling_port = self.DeclareAbstractInputPort("membrane_coupling",
                                                            AbstractValue.Make(CouplingLines.empty()))
        self._applied_port = self.DeclareAbstractInputPort(
            "applied_spatial_forces", AbstractValue.Make([ExternallyAppliedSpatialForce()]))
        self._state_index = self.DeclareDiscreteState(self._layout.initial())
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        # Start from the activations that hold the initial state (not from zero: with the activation
        # dynamics' rate bounds the girdle would fall for the first milliseconds).
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._result_cache = self.DeclareCacheEntry("control result", ValueProducer(
            allocate=AbstractValue.Make(ControlResult(np.zeros(S))).Clone, calc=self._calc_result))
        lay = self._layout
        self.DeclareVectorOutputPort("activations", S, lambda c, o: o.SetFromVector(self._result(c).activations))
        self.DeclareVectorOutputPort("failures", 1, lambda c, o: o.SetFromVector([self._stored(c)[lay.failures]]))
        self.DeclareVectorOutputPort("tracking_error", L, lambda c, o: o.SetFromVector(self._result(c).tracking_error))
        self.DeclareVectorOutputPort("solve_time", 1, lambda c, o: o.SetFromVector([self._result(c).solve_time]))
        self.DeclareVectorOutputPort("solver_status", 1, lambda c, o: o.SetFromVector([float(self._result(c).failed)]))
        self.DeclareVectorOutputPort("stability_infeasible", 1, lambda c, o: o.SetFromVector(
            [float(self._result(c).cone_infeasible)]))
        self.DeclareVectorOutputPort("predicted_jrf_G", 3, lambda c, o: o.SetFromVector(self._result(c).jrf_G))
        self.DeclareVectorOutputPort("predicted_velocities", nv, self._calc_predicted_velocities)

    @property
    def segment_names(self) -> tuple[str, ...]:
        return self._segments

    @property
    def landmark_names(self) -> tuple[str, ...]:
        return tuple(self._frames)

    # ------------------------------------------------------------------ events and caches
    def _stored(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _result(self, context: Context) -> ControlResult:
        return self._result_cache.Eval(context)

    def _calc_result(self, context: Context, value: AbstractValue) -> None:
        stored, lay = self._stored(context), self._layout
        a_prev = stored[lay.a].copy()
        stamp = stored[lay.stamp]
        t = context.get_time()
        if np.isfinite(stamp) and t - stamp < self._period - 1e-9 * max(1.0, abs(t)):
            # between control instants (or right after this instant's update): hold
            solved = self._memo[1] if self._memo is not None and self._memo[1].time == stamp else None
            value.set_value(ControlResult(a_prev, bool(stored[lay.status]), float(stored[lay.solve_time]),
                                          stored[lay.error].copy(), stored[lay.jrf].copy(), stamp,
                                          solved.predicted_v if solved is not None and t == stamp else None,
                                          bool(stored[lay.infeasible])))
            return
        # Drake invalidates this cache when the simulator re-sets the time between a step's publish and its
        # discrete update (same time, same state): solve once per state and time.
        key = (t, self._state_port.Eval(context).tobytes(), a_prev.tobytes())
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self._solve(context, a_prev, t))
        value.set_value(self._memo[1])

    def _calc_predicted_velocities(self, context: Context, out) -> None:
        v = self._result(context).predicted_v
        out.SetFromVector(np.full(self._model.nv, np.nan) if v is None else v)

    def _update(self, context: Context, discrete_state) -> None:
        r = self._result(context)
        failures = self._stored(context)[self._layout.failures] + float(r.failed)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            self._layout.pack(r, failures, context.get_time()))

    def _initialize(self, context: Context, discrete_state) -> None:
        """Initial activations: :meth:`static_activations` of the initial state."""
        new = self._stored(context).copy()
        new[self._layout.a] = self.static_activations(context)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(new)

    def seed_contact_results(self, root_context: Context, contact_results: ContactResults) -> None:
        """Start the contact hold wired by :func:`AddInverseDynamicsController` from ``contact_results`` (the
        plant's at the initial state) instead of none: without it the first solve, and the initial
        :meth:`static_activations`, miss the scapulothoracic contact and let the scapula fall into the thorax."""
        if self.contact_hold is None:
            raise RuntimeError("seed_contact_results needs the controller wired by AddInverseDynamicsController")
        self.contact_hold.GetMyMutableContextFromRoot(root_context).SetAbstractState(0, contact_results)

    def static_activations(self, context: Context) -> np.ndarray:
        """The activations the QP picks at the state in ``context`` with bounds [0, 1] (no activation
        dynamics), its damping term centred on its own solution (three fixed-point passes)."""
        a = np.zeros(len(self._segments))
        for _ in range(3):
            r = self._solve(context, a, context.get_time(), rate_bounds=False)
            if r.failed:
                break
            a = r.activations
        return a

    # ------------------------------------------------------------------ one control step
    def one_step_prediction(self, context: Context) -> OneStepPrediction:
        """The QP's model of the next plant step at the state in ``context`` (for analyses of what any
        activation could do, ``tools/hold_capacity.py``)."""
        basis, step = self._predict(context)
        _, _, J_all, v_star = self._landmark_targets(context, step.v)
        names = list(self._frames)
        return OneStepPrediction(step.v, step.v0, step.P, dict(zip(names, J_all)), dict(zip(names, v_star)))

    def _predict(self, context: Context):
        v = self._model.set_state(self._state_port.Eval(context))
        basis: ActivationBasis = self._basis_port.Eval(context)
        if basis.segment_names != self._segments:
            raise ValueError(f"muscle basis segments {basis.segment_names} differ from the controller's {self._segments}")
        lines = self._lines(context)
        contacts = self._contact_port.Eval(context) if self._contact_port.HasValue(context) else None
        applied = self._applied_port.Eval(context) if self._applied_port.HasValue(context) else None
        return basis, self._model.predict(v, basis, lines, contacts, applied)

    def _lines(self, context: Context) -> CouplingLines | None:
        return self._coupling_port.Eval(context) if self._coupling_port.HasValue(context) else None

    def _landmark_targets(self, context: Context, v: np.ndarray):
        """(p_target, p_now, Jacobians, v*): the landmarks' targets and positions (L, 3) [m], their (3, nv)
        Jacobians and the velocities the tracking law asks of them after the step [m/s]."""
        p_target = self._p_port.Eval(context).reshape(-1, 3)
        v_target = self._v_port.Eval(context).reshape(-1, 3)
        a_target = (self._a_port.Eval(context).reshape(-1, 3) if self._a_port.HasValue(context)
                    else np.zeros_like(p_target))
        p_now, J_all = self._landmarks.evaluate(self._model.context)
        v_now = np.array([J @ v for J in J_all])
        v_star = velocity_targets(self._settings, self._h, p_target, v_target, a_target, p_now, v_now)
        return p_target, p_now, J_all, v_star

    def _solve(self, context: Context, a_prev: np.ndarray, t: float, *, rate_bounds: bool = True) -> ControlResult:
        s, h = self._settings, self._h
        basis, step = self._predict(context)
        p_target, p_now, J_all, v_star = self._landmark_targets(context, step.v)
        tracked = np.flatnonzero(self._weights != 0)
        JP = [J_all[k] @ step.P for k in tracked]
        r = [J_all[k] @ step.v0 - v_star[k] for k in tracked]
        H, g = objective.total(objective.objective_terms(s, a_prev, JP, r, self._weights[tracked], step.P,
                                                         step.v0, step.v, self._effort_scale))
        if rate_bounds and s.rate_bounded:
            lower = np.clip(a_prev * (1.0 - h / s.deactivation_time_constant), 0.0, 1.0)
            upper = np.clip(a_prev + h * (1.0 - a_prev) / s.activation_time_constant, 0.0, 1.0)
        else:
            lower, upper = np.zeros(len(a_prev)), np.ones(len(a_prev))
        A = lb = None
        if self._reaction is not None:
            c0, C1 = self._reaction.affine(basis, step, self._lines(context))
            N = self._reaction.cone()
            A, lb = N @ C1, -N @ c0
        a, solve_time = self._qp.solve(H, g, lower, upper, A, lb)
        infeasible = A is not None and (a is None or not np.all(np.isfinite(a)))
        if infeasible:
            # no activation within the rate bounds keeps the joint stable over this step: track as the study
            # does (without the cone) and record it; the reaction then points where it must
            if self._qp_free is None:
                self._qp_free = ActivationQP(len(self._segments), s.solver)
            a, more = self._qp_free.solve(H, g, lower, upper)
            solve_time += more
        failed = a is None or not np.all(np.isfinite(a))
        a = a_prev if failed else np.clip(a, 0.0, 1.0)
        jrf = c0 + C1 @ a if self._reaction is not None else np.full(3, np.nan)
        return ControlResult(a, failed, solve_time, np.linalg.norm(p_target - p_now, axis=1), jrf, t,
                             step.v0 + step.P @ a, bool(infeasible))


def AddInverseDynamicsController(builder, plant: MultibodyPlant, landmark_frames: dict[str, Frame], segment_names,
                                 *, target_positions_port, target_velocities_port, muscle_basis_port,
                                 target_accelerations_port=None, settings: ControllerSettings | None = None,
                                 stability: GlenoidStability | None = None, coupling_port=None, ligaments=None,
                                 scene_graph: SceneGraph | None = None, name: str = "controller",
                                 max_isometric_forces=None, applied_forces_port=None) -> InverseDynamicsController:
    """Add the controller and wire it: plant state, targets, muscle basis, the last step's contact results
    (through a ZeroOrderHold), and the membranes' ``coupling_port`` if the plant carries them.

    Args:
        ligaments: the ids of the distance constraints that are ligaments (default: all of the plant's).
        scene_graph: the plant's scene graph (default: the builder's SceneGraph), whose proximity
            properties give the contacts' stiffness and dissipation.
        max_isometric_forces: (S,) the segments' strengths (N), for the default effort weighting.
        applied_forces_port: an ``ExternallyAppliedSpatialForce`` list output the plant also gets (besides
            the muscles'), for the prediction.

    Returns the controller; connect its ``activations`` output to the muscles.
    """
    if scene_graph is None:
        graphs = [s for s in builder.GetSystems() if isinstance(s, SceneGraph)]
        if len(graphs) > 1:
            raise ValueError("the builder holds several SceneGraphs: pass the plant's as scene_graph")
        scene_graph = graphs[0] if graphs else None
    inspector = scene_graph.model_inspector() if scene_graph is not None else None
    controller = builder.AddSystem(InverseDynamicsController(plant, landmark_frames, segment_names, settings,
                                                             stability, ligaments=ligaments, inspector=inspector,
                                                             max_isometric_forces=max_isometric_forces))
    controller.set_name(name)
    builder.Connect(plant.get_state_output_port(), controller.GetInputPort("plant_state"))
    builder.Connect(target_positions_port, controller.GetInputPort("target_positions"))
    builder.Connect(target_velocities_port, controller.GetInputPort("target_velocities"))
    if target_accelerations_port is not None:
        builder.Connect(target_accelerations_port, controller.GetInputPort("target_accelerations"))
    builder.Connect(muscle_basis_port, controller.GetInputPort("muscle_basis"))
    if coupling_port is not None:
        builder.Connect(coupling_port, controller.GetInputPort("membrane_coupling"))
    if applied_forces_port is not None:
        builder.Connect(applied_forces_port, controller.GetInputPort("applied_spatial_forces"))
    hold = builder.AddSystem(ZeroOrderHold(plant.time_step(), AbstractValue.Make(ContactResults())))
    hold.set_name(f"{name}_contact_hold")
    builder.Connect(plant.get_contact_results_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), controller.GetInputPort("contact_results"))
    controller.contact_hold = hold
    return controller
