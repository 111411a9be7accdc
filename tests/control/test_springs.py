"""Tracking springs (``scapula_tracking = "springs"``): the force law, the system's ports, the controller's
prediction with them, and a scenario that tracks the scapula by them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.control.springs import spring_energy, spring_forces, spring_parameters
from shoulder_drake.study.scenario import ScenarioError, load_scenarios
from shoulder_drake.systems.inverse_dynamics_controller import AddInverseDynamicsController
from shoulder_drake.systems.landmark_springs import AddLandmarkSprings, AddSpatialForceSum, LandmarkSprings
from shoulder_drake.systems.line_muscles import LineMuscle, LineMuscles

H = 1e-3


def test_spring_parameters_give_the_frequency_and_damping_ratio():
    m, n, f, zeta = 0.5016, 4, 10.0, 1.0
    k, c = spring_parameters(m, n, f, zeta)
    omega = 2 * np.pi * f
    assert np.sqrt(n * k / m) == pytest.approx(omega)
    assert n * c / (2 * np.sqrt(n * k * m)) == pytest.approx(zeta)
    assert k == pytest.approx(495.0, abs=0.1)  # the scapula's, as the module's docstring says
    for bad in [(0.0, 4, 10.0, 1.0), (0.5, 0, 10.0, 1.0), (0.5, 4, 0.0, 1.0), (0.5, 4, 10.0, -1.0)]:
        with pytest.raises(ValueError):
            spring_parameters(*bad)


def test_spring_force_is_minus_the_energy_gradient_and_the_damper_is_linear():
    rng = np.random.default_rng(3)
    p, T = rng.normal(size=(4, 3)) * 0.02, rng.normal(size=(4, 3)) * 0.02
    k = rng.uniform(100, 1000, size=4)
    f = spring_forces(p, np.zeros_like(p), T, np.zeros_like(T), k, 0.0)
    eps = 1e-7
    fd = np.zeros_like(p)
    for i in range(4):
        for j in range(3):
            dp = np.zeros_like(p)
            dp[i, j] = eps
            fd[i, j] = -(spring_energy(p + dp, T, k) - spring_energy(p - dp, T, k)) / (2 * eps)
    np.testing.assert_allclose(f, fd, rtol=1e-6, atol=1e-9)
    v, vT = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    f_d = spring_forces(p, v, p, vT, 0.0, 7.0)
    np.testing.assert_allclose(f_d, 7.0 * (vT - v))


class _Target(LeafSystem):
    """A fixed landmark target (3,) at rest."""

    def __init__(self, p):
        super().__init__()
        self.DeclareVectorOutputPort("p", 3, lambda c, out: out.SetFromVector(p))
        self.DeclareVectorOutputPort("v", 3, lambda c, out: out.SetFromVector(np.zeros(3)))


def _build(connect_to_controller: bool, stiffness=800.0, damping=5.0):
    """A 1 kg ball on a vertical slider under gravity, lifted by a line muscle, its landmark (5 cm off the
    centre) sprung to a target 2 cm above; the controller tracks the same landmark."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, H)
    plant.SetUseSampledOutputPorts(False)
    ball = plant.AddRigidBody("ball", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.05)))
    plant.AddJoint(PrismaticJoint("slider", plant.world_frame(), ball.body_frame(), [0, 1, 0]))
    frame = plant.AddFrame(FixedOffsetFrame("mark", ball.body_frame(), RigidTransform([0.05, 0.0, 0.0])))
    plant.mutable_gravity_field().set_gravity_vector([0, -9.81, 0])
    plant.Finalize()
    lift = LineMuscle("lift", plant.world_body(), (0.0, 0.5, 0.0), ball, (0.0, 0.0, 0.0), 100.0)
    lines = builder.AddSystem(LineMuscles(plant, [lift]))
    builder.Connect(plant.get_body_poses_output_port(), lines.GetInputPort("body_poses"))
    target = builder.AddSystem(_Target(np.array([0.05, 0.02, 0.0])))
    springs = AddLandmarkSprings(builder, plant, {"mark": frame}, ["mark"], stiffness=stiffness, damping=damping,
                                 target_positions_port=target.GetOutputPort("p"),
                                 target_velocities_port=target.GetOutputPort("v"))
    AddSpatialForceSum(builder, plant, [lines.GetOutputPort("spatial_forces"), springs.GetOutputPort("spatial_forces")])
    controller = AddInverseDynamicsController(
        builder, plant, {"mark": frame}, lines.segment_names,
        target_positions_port=target.GetOutputPort("p"), target_velocities_port=target.GetOutputPort("v"),
        muscle_basis_port=lines.GetOutputPort("muscle_basis"), max_isometric_forces=lines.max_isometric_forces,
        settings=ControllerSettings(body_weights={"ball": 1.0}, activation_weight=1e-6),
        applied_forces_port=springs.GetOutputPort("spatial_forces") if connect_to_controller else None)
    builder.Connect(controller.GetOutputPort("activations"), lines.GetInputPort("activations"))
    return builder.Build(), plant, controller, springs


def _prediction_errors(connect: bool) -> tuple[float, list]:
    diagram, plant, controller, springs = _build(connect)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetVelocities(plant_context, [0.1])
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    errors, forces = [], []
    controller_context = controller.GetMyContextFromRoot(context)
    for k in range(30):
        simulator.AdvanceTo(k * H)
        predicted = controller.GetOutputPort("predicted_velocities").Eval(controller_context).copy()
        forces.append(springs.GetOutputPort("forces").Eval(springs.GetMyContextFromRoot(context))[1])
        simulator.AdvanceTo((k + 1) * H)
        errors.append(abs(plant.GetVelocities(plant_context)[0] - predicted[0]))
    return max(errors), forces


def test_the_controller_predicts_the_step_with_the_springs():
    error, forces = _prediction_errors(connect=True)
    assert max(abs(f) for f in forces) > 1.0, "the spring must pull (N)"
    assert error < 1e-9
    # without the springs in its prediction it misses by h f / m: this test can fail
    miss, _ = _prediction_errors(connect=False)
    assert miss > 1e-4


def test_spring_ports_at_a_state():
    diagram, plant, controller, springs = _build(True, stiffness=300.0, damping=2.0)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, [-0.01])
    plant.SetVelocities(plant_context, [0.2])
    sc = springs.GetMyContextFromRoot(context)
    f = springs.GetOutputPort("forces").Eval(sc)
    np.testing.assert_allclose(f, [0.0, 300.0 * 0.03 + 2.0 * (-0.2), 0.0], atol=1e-12)
    (F,) = springs.GetOutputPort("spatial_forces").Eval(sc)
    np.testing.assert_allclose(F.p_BoBq_B, [0.05, 0.0, 0.0])
    np.testing.assert_allclose(F.F_Bq_W.translational(), f)
    np.testing.assert_allclose(F.F_Bq_W.rotational(), 0.0)
    with pytest.raises(ValueError, match="not among"):
        LandmarkSprings(plant, {"mark": plant.GetFrameByName("mark")}, ["AA"], 1.0, 1.0)


def test_settings_and_scenario_file(tmp_path):
    s = ControllerSettings(scapula_tracking="springs")
    assert s.scapula_springs and s.landmark_weight("AA", "scapula") == 0.0
    assert s.landmark_weight("GH", "humerus") == 1.0
    assert ControllerSettings().landmark_weight("AA", "scapula") == pytest.approx(0.03)
    f = tmp_path / "s.toml"
    f.write_text('[[scenario]]\nname = "x"\n[scenario.controller]\nscapula_tracking = "spring"\n')
    with pytest.raises(ScenarioError, match=r"s\.toml.*scapula_tracking"):
        load_scenarios(f)


def test_a_scenario_tracks_the_scapula_by_springs_and_logs_their_force(tmp_path):
    from shoulder_drake.study.runner import run_scenario
    from shoulder_drake.study.scenario import Scenario

    sc = Scenario.from_name("intact", resolution="test", raise_duration_s=0.3, peak_flexion_deg=35.0,
                            hold_before_s=0.05, controller=ControllerSettings(scapula_tracking="springs"))
    r = run_scenario(sc, tmp_path)
    assert r.status == "ok", r.error
    ts = pd.read_csv(r.timeseries)
    cols = ["scapula_springs_x_N", "scapula_springs_y_N", "scapula_springs_z_N", "scapula_springs_N",
            "scapula_springs_max_N"]
    assert all(c in ts.columns for c in cols)
    assert np.isfinite(ts[cols].to_numpy()).all()
    total = np.linalg.norm(ts[cols[:3]].to_numpy(), axis=1)
    np.testing.assert_allclose(total, ts["scapula_springs_N"], rtol=1e-9, atol=1e-12)
    assert ts["scapula_springs_N"].max() > 0.1  # N: the springs act
    # the scapula is free of the QP's tracking yet stays near its targets (within a few cm)
    assert ts[[f"tracking_error_{n}_mm" for n in ("AA", "TS", "AI")]].to_numpy().max() < 30.0
    # the report draws the springs' force
    from shoulder_drake.analysis.report import make_report

    written = make_report(tmp_path)
    assert written["scapula_springs"].exists() and written["scapula_springs"].stat().st_size > 10_000
