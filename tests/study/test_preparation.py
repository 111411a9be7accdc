"""The shared, tear-independent set-up of scenarios (shoulder_drake.study.preparation)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.muscles.assembly import assemble_muscles, body_poses, mesh_segments
from shoulder_drake.muscles.membranes import MembraneState, join_segment_states, split_segment_states
from shoulder_drake.skeleton.model import ReverseImplant, build_model
from shoulder_drake.study.diagram import build_scenario_diagram
from shoulder_drake.study.preparation import preparation_key, prepare
from shoulder_drake.study.scenario import Scenario

SHORT = dict(resolution="test", peak_flexion_deg=20.0, raise_duration_s=0.1, hold_before_s=0.0)


def test_scenarios_share_a_preparation_when_only_tears_and_controller_differ():
    intact = Scenario.from_name("intact", **SHORT)
    torn = Scenario.from_name("ssp-isp-tmi", **SHORT)
    assert preparation_key(intact) == preparation_key(torn)
    assert preparation_key(intact) == preparation_key(intact.replace(name="x", log_period_s=0.02,
                                                                      controller=intact.controller.__class__(solver="osqp")))
    for other in (Scenario.from_name("intact+rev", **SHORT), intact.replace(resolution=(5, 9)),
                  intact.replace(peak_flexion_deg=30.0), intact.replace(time_step_s=2e-3)):
        assert preparation_key(other) != preparation_key(intact)
    # exact: implants 4 nm apart (given as numpy arrays, whose repr would round them) do not share a set-up
    a = intact.replace(reverse=True, implant=ReverseImplant(np.array([-0.015, 0.0, 0.0]), np.zeros(3)))
    b = intact.replace(reverse=True, implant=ReverseImplant(np.array([-0.015000004, 0.0, 0.0]), np.zeros(3)))
    assert preparation_key(a) != preparation_key(b)
    assert preparation_key(a) == preparation_key(a.replace(implant=ReverseImplant((-0.015, 0.0, 0.0), (0.0, 0.0, 0.0))))


def test_segment_states_split_and_join_across_models_with_fewer_segments():
    model = build_model(DiagramBuilder())
    specs = mesh_segments(model, resolution=(3, 5))
    every = assemble_muscles(model, resolution=(3, 5), specs=specs).membranes
    torn = assemble_muscles(model, resolution=(3, 5), specs=specs, exclude_muscles=("supraspinatus",)).membranes
    rng = np.random.default_rng(0)
    state = MembraneState(x=rng.normal(size=(every.n_nodes, 3)), v=rng.normal(size=(every.n_nodes, 3)))
    parts = split_segment_states(every, state)
    back = join_segment_states(every, parts)
    assert np.array_equal(back.x, state.x) and np.array_equal(back.v, state.v)
    sub = join_segment_states(torn, parts)  # the same nodes, without the supraspinatus'
    keep = np.array([every.segment_names[k] != "supraspinatus" for k in every.node_segment])
    assert np.array_equal(sub.x, state.x[keep]) and np.array_equal(sub.v, state.v[keep])
    assert np.array_equal(join_segment_states(torn, split_segment_states(every, MembraneState(
        every.x_ref, np.zeros_like(every.x_ref)))).x, torn.x_ref)  # the reference meshes agree node for node
    del parts["deltoid_anterior"]
    with pytest.raises(ValueError, match="deltoid_anterior"):
        join_segment_states(torn, parts)
    with pytest.raises(ValueError, match="meshed segments"):
        assemble_muscles(model, resolution=(5, 9), specs=specs)


@pytest.fixture(scope="module")
def reverse_preparation():
    """intact+rev's preparation, pickled and back, as the study hands it to a worker."""
    return pickle.loads(pickle.dumps(prepare(Scenario.from_name("intact+rev", **SHORT))))


def test_a_shared_preparation_builds_the_same_scenario_as_its_own(reverse_preparation):
    """ssp+rev built from intact+rev's preparation starts in the same state, bit for bit, as ssp+rev preparing
    for itself, and with the same motion."""
    a = build_scenario_diagram(Scenario.from_name("ssp+rev", **SHORT), preparation=reverse_preparation)
    b = build_scenario_diagram(Scenario.from_name("ssp+rev", **SHORT))
    assert "supraspinatus" not in a.muscles.segment_names
    assert np.array_equal(a.motion.paths.q, b.motion.paths.q)
    sa, sb = (sd.membranes.membrane_state(sd.membranes.GetMyContextFromRoot(sd.diagram.CreateDefaultContext()))
              for sd in (a, b))
    assert np.array_equal(sa.x, sb.x) and np.array_equal(sa.v, sb.v)
    # the reverse implant moved the attachments: the settled state is not the native reference
    assert np.abs(sa.x - a.muscles.membranes.x_ref).max() > 1e-3
    with pytest.raises(ValueError, match="another scenario setup"):
        build_scenario_diagram(Scenario.from_name("ssp", **SHORT), preparation=reverse_preparation)


def test_the_shared_passive_settle_is_the_present_segments_settled_alone(reverse_preparation):
    """The settle runs on every segment; a torn scenario's segments come out as if settled without the torn
    ones (segments do not interact; preparation's module docstring)."""
    scenario = Scenario.from_name("ssp-ssc+rev", **SHORT)
    model = build_model(DiagramBuilder(), scenario, time_step=scenario.time_step_s)
    alone = assemble_muscles(model, resolution=scenario.mesh_resolution, exclude_muscles=scenario.torn,
                             specs=reverse_preparation.specs)
    settled = alone.initial_state(body_poses(model.plant, reverse_preparation.motion.paths.q[0]),
                                  h=model.plant.time_step())
    shared = join_segment_states(alone.membranes, reverse_preparation.initial_segments)
    assert np.abs(settled.x - alone.membranes.x_ref).max() > 1e-3  # it did settle somewhere else
    np.testing.assert_allclose(shared.x, settled.x, rtol=0, atol=1e-12)  # m: rounding at most
    np.testing.assert_allclose(shared.v, settled.v, rtol=0, atol=1e-9)  # m/s


def test_the_force_based_settle_stops_early_with_the_same_forces_on_the_bones():
    """create_initial_context(settle_force_tol=...) settles until the membranes' forces on the bones stop
    changing: fewer steps than the fixed 2 x 400, the same forces to a few mN."""
    import numpy as np

    import shoulder_drake.study.diagram as diagram_module
    from shoulder_drake.muscles.loads import bone_forces
    from shoulder_drake.study.diagram import SETTLE_FORCE_TOL, build_scenario_diagram
    from shoulder_drake.study.scenario import Scenario

    sd = build_scenario_diagram(Scenario.from_name("intact", resolution="test"))
    steps, states = {}, {}
    settle = diagram_module.settle
    for label, tol in (("fixed", None), ("force", SETTLE_FORCE_TOL)):
        counts = []

        def counting(*args, **kwargs):
            state, n = settle(*args, **kwargs)
            counts.append(n)
            return state, n

        diagram_module.settle = counting
        try:
            context = sd.create_initial_context(settle_force_tol=tol)
        finally:
            diagram_module.settle = settle
        steps[label] = counts
        mc = sd.membranes.GetMyContextFromRoot(context)
        state, R, p = sd.membranes.current_state(mc)
        states[label] = bone_forces(sd.muscles.membranes, state, R, p, sd.membranes._held_activations(mc))
    assert steps["fixed"] == [400, 400] and sum(steps["force"]) < 800, steps
    assert np.abs(states["force"] - states["fixed"]).max() < 0.01
