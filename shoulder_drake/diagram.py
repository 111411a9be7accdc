"""One scenario's Drake diagram (DESIGN §7 data flow).

    Scenario -> model (sdf + tears + implant) -> Diagram:
        MarkerTrajectorySource -> InverseDynamicsController -> activations -> MembraneMuscles
        (bone poses in, spatial forces out) -> MultibodyPlant -> reaction forces -> JointLoadMonitor
        -> loggers

:func:`build_scenario_diagram` assembles it; :func:`prepare_motion` makes the
feasible targets for the scenario's model (the synthetic flexion by default, or
the scenario's motion-capture file).

>>> from shoulder_drake.scenario import Scenario
>>> sd = build_scenario_diagram(Scenario.from_name("ssp", resolution="test", raise_duration=0.4,
...                                                 peak_flexion_deg=30.0, hold_before=0.05))
>>> "supraspinatus" in sd.muscles.segment_names, len(sd.muscles.segment_names)
(False, 18)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from .model import ShoulderModel, build_model
from .motion import TargetMotion, marker_target_motion, synthetic_target_motion
from .muscle_assembly import MuscleAssembly, assemble_muscles
from .scenario import Scenario
from .synthetic_motion import FlexionSpec
from .systems.inverse_dynamics_controller import AddInverseDynamicsController, GlenoidStability, InverseDynamicsController
from .systems.joint_load_monitor import AddJointLoadMonitor, JointLoadMonitor
from .systems.marker_trajectory_source import MarkerTrajectorySource
from .systems.membrane_muscles import AddMembraneMuscles, MembraneMuscles


@dataclass
class ScenarioDiagram:
    """The built diagram of one scenario and its parts.

    Attributes:
        scenario: the scenario.
        model: the skeleton.
        motion: the feasible targets.
        muscles: the membrane assembly (present segments).
        diagram: the built Drake diagram.
        membranes, controller, source, monitor: the systems.
        logs: name -> VectorLogSink (logged every plant step).
        landmark_names: the tracked landmarks, in the controller's order.
    """

    scenario: Scenario
    model: ShoulderModel
    motion: TargetMotion
    muscles: MuscleAssembly
    diagram: Diagram
    membranes: MembraneMuscles
    controller: InverseDynamicsController
    source: MarkerTrajectorySource
    monitor: JointLoadMonitor
    logs: dict[str, VectorLogSink]
    landmark_names: tuple[str, ...]

    @property
    def end_time(self) -> float:
        return float(self.motion.times[-1])

    def initial_positions(self) -> np.ndarray:
        """Joint positions at the motion's first frame."""
        return self.motion.paths.q[0]

    def create_initial_context(self, *, iterations: int = 2):
        """A diagram context at the motion's first frame, the muscles in equilibrium with the activations
        that hold it.

        The membranes are built settled without activation; the controller starts from the activations
        that hold the initial state. Stepping off at once, the activated membranes would first contract
        (slack ones tighten, fibres straighten over their wrap surfaces) and the bones see forces the
        controller did not plan: measured, a 50-70 ms co-contraction transient at rest (summed
        activation 1 -> 5, GH reaction 0.5 -> 2.8 kN). So: alternate the controller's static solve and
        settling the membranes under its activations with the bones held (``iterations`` times).
        """
        from .membrane_step import settle

        context = self.diagram.CreateDefaultContext()
        plant = self.model.plant
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), self.initial_positions())
        mc = self.membranes.GetMyMutableContextFromRoot(context)
        cc = self.controller.GetMyContextFromRoot(context)
        self.controller.seed_contact_results(
            context, plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(context)))
        for _ in range(iterations):
            a = self.controller.static_activations(cc)
            state, R_WS, p_WS = self.membranes.current_state(mc)
            # 0.4 s of membrane time: 80 time constants of the membranes' 200 1/s mass damping
            settled, _ = settle(self.muscles.membranes, state, R_WS, p_WS, a, max_steps=400, v_tol=1e-5)
            self.membranes.set_membrane_state(mc, settled)
        return context


def prepare_motion(model: ShoulderModel, scenario: Scenario) -> TargetMotion:
    """The scenario's feasible targets for ``model``."""
    if scenario.motion is not None:
        return marker_target_motion(model, scenario.motion)
    spec = FlexionSpec(peak_elevation=np.radians(scenario.peak_flexion_deg), duration=scenario.raise_duration)
    return synthetic_target_motion(model, spec, hold_before=scenario.hold_before, hold_after=scenario.hold_after)


def build_scenario_diagram(scenario: Scenario, *, motion: TargetMotion | None = None) -> ScenarioDiagram:
    """Assemble the diagram of ``scenario``.

    Args:
        scenario: the scenario.
        motion: precomputed targets for this scenario's model (default: :func:`prepare_motion`).
    """
    builder = DiagramBuilder()
    model = build_model(builder, scenario, time_step=scenario.time_step, mesh_dir=scenario.mesh_dir)
    motion = motion if motion is not None else prepare_motion(model, scenario)
    muscles = assemble_muscles(model, resolution=scenario.mesh_resolution, exclude_muscles=scenario.torn_muscles)
    membranes = AddMembraneMuscles(builder, model, muscles, initial_positions=motion.paths.q[0])
    names = tuple(n for n, f in model.landmark_frames.items() if f.body().name() != "thorax")
    source = builder.AddSystem(MarkerTrajectorySource(motion.times, motion.landmarks, motion.flexion, names=names))
    source.set_name("targets")
    controller = AddInverseDynamicsController(
        builder, model.plant, {n: model.landmark_frames[n] for n in names}, muscles.segment_names,
        target_positions_port=source.GetOutputPort("target_positions"),
        target_velocities_port=source.GetOutputPort("target_velocities"),
        target_accelerations_port=source.GetOutputPort("target_accelerations"),
        muscle_basis_port=membranes.GetOutputPort("muscle_basis"),
        settings=scenario.controller,
        stability=GlenoidStability(model.joints["GH"], model.glenoid_frame, model.glenoid_outline),
    )
    builder.Connect(controller.GetOutputPort("activations"), membranes.GetInputPort("activations"))
    monitor = AddJointLoadMonitor(builder, model)
    ports = {
        "jrf_G": monitor.GetOutputPort("jrf_G"),
        "p_GoH_G": monitor.GetOutputPort("p_GoH_G"),
        "flexion": monitor.GetOutputPort("flexion"),
        "upward_rotation": monitor.GetOutputPort("scapula_upward_rotation"),
        "target_flexion": source.GetOutputPort("target_flexion"),
        "activations": controller.GetOutputPort("activations"),
        "tracking_error": controller.GetOutputPort("tracking_error"),
        "solve_time": controller.GetOutputPort("solve_time"),
        "solver_status": controller.GetOutputPort("solver_status"),
        "predicted_jrf_G": controller.GetOutputPort("predicted_jrf_G"),
    }
    logs = {name: LogVectorOutput(port, builder) for name, port in ports.items()}
    diagram = builder.Build()
    diagram.set_name(f"shoulder scenario {scenario.name}")
    return ScenarioDiagram(scenario, model, motion, muscles, diagram, membranes, controller, source, monitor,
                           logs, names)
