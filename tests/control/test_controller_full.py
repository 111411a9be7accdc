"""The controller driving the membrane muscles of the full model (test resolution)."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.study.diagram import build_scenario_diagram
from shoulder_drake.study.runner import simulate_scenario
from shoulder_drake.study.scenario import Scenario


def run(scenario, end=None):
    sd = build_scenario_diagram(scenario)
    context, error, t, stopped = simulate_scenario(sd, end_time=end)
    logs = {name: log.FindLog(context) for name, log in sd.logs.items()}
    return sd, context, error, logs


def test_holds_rest_then_tracks_flexion_to_60_deg():
    scenario = Scenario.from_name("intact", resolution="test", hold_before_s=0.2, raise_duration_s=1.0,
                                  peak_flexion_deg=60.0)
    sd, context, error, logs = run(scenario)
    assert error is None, error
    names = list(sd.landmark_names)
    err = logs["tracking_error"].data()
    humerus = err[[names.index(n) for n in ("GH", "EM", "EL")]]
    rms = np.sqrt(np.mean(humerus**2)) * 1e3
    assert rms < 10.0, f"humerus landmark error {rms:.1f} mm RMS"
    act = logs["activations"].data()
    assert act.min() >= 0.0 and act.max() <= 1.0
    failures = sd.controller.GetOutputPort("failures").Eval(sd.controller.GetMyContextFromRoot(context))[0]
    assert failures == 0
    assert logs["solver_status"].data().max() == 0.0
    flexion = np.degrees(logs["flexion"].data()[0])
    assert flexion[-1] == pytest.approx(60.0, abs=3.0)


def test_a_tear_still_solves():
    scenario = Scenario.from_name("ssp-isp-tmi", resolution="test", hold_before_s=0.1, raise_duration_s=0.2,
                                  peak_flexion_deg=25.0)
    sd, context, error, logs = run(scenario)
    assert error is None, error
    assert len(sd.muscles.segment_names) == 16
    assert logs["activations"].data().shape[0] == 16
    assert logs["solver_status"].data().max() == 0.0  # every QP solved


def test_stability_constraint_keeps_the_plants_reaction_in_the_glenoid():
    """The cone constrains the predicted reaction; the plant's own (logged at each step, for the step the
    controller just solved) must land inside the non-convex outline too: without the cone's 1 mm inset
    (``stability_margin_m``) 10-17 % of the steps landed just outside (on the test mesh, measured)."""
    from shoulder_drake.skeleton.glenoid import ray_cast_on_glenoid

    scenario = Scenario.from_name("intact", resolution="test", hold_before_s=0.1, raise_duration_s=0.4,
                                  peak_flexion_deg=60.0, controller=ControllerSettings(stability_constraint=True))
    sd, context, error, logs = run(scenario)
    assert error is None, error
    solved = logs["solver_status"].data()[0] == 0
    assert solved.mean() > 0.9  # the constraint is feasible here
    predicted = logs["predicted_jrf_G"].data().T[solved]
    actual = logs["jrf_G"].data().T[solved]
    p = logs["p_GoH_G"].data().T[solved]
    outline = sd.model.glenoid_outline
    assert np.linalg.norm(predicted - actual, axis=1).max() < 5.0  # N, against reactions of ~1 kN
    assert ray_cast_on_glenoid(actual, p, outline).stable.all()
    # the margin is what does it: the same forces tested against the outline moved 1 mm outwards all pass,
    # and some of them are within 1 mm of the edge (the constraint is active)
    from shoulder_drake.control.stability import glenoid_cone_normals

    N0 = [glenoid_cone_normals(outline, pk) for pk in p]
    on_hull = np.array([(N @ f).min() / np.linalg.norm(f) for N, f in zip(N0, actual)])
    assert on_hull.min() > 0 and (on_hull < 0.05).any()


def test_reverse_implant_holds_its_rest_posture():
    """Regression: with the last step's contact force taken as known (its SAP dissipation counted twice),
    the QP pressed the scapula into the thorax and ``intact+rev`` lost the arm within 0.2 s at the default
    mesh of the time, 6 x 6 (EL 189 mm off, summed activation 15, |JRF| 6.5 kN, measured). That mesh is
    needed: the coarse test mesh did not show it."""
    scenario = Scenario.from_name("intact+rev", resolution=(6, 6))
    sd, context, error, logs = run(scenario, end=0.2)
    assert error is None, error
    names = list(sd.landmark_names)
    humerus = logs["tracking_error"].data()[[names.index(n) for n in ("GH", "EM", "EL")]]
    assert humerus.max() < 0.01, f"humerus landmarks up to {humerus.max() * 1e3:.1f} mm off at rest"
    assert logs["activations"].data().sum(axis=0).max() < 4.0
    assert np.linalg.norm(logs["jrf_G"].data(), axis=0).max() < 1500.0
