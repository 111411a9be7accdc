"""Synthetic anterior flexion and the scapulohumeral rhythm table
(shoulder_drake.motion.synthetic, shoulder_drake.motion.rhythm)."""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from shoulder_drake.motion.rhythm import (
    LUDEWIG_2009_FLEXION,
    RhythmTable,
    from_clinical_degrees,
)
from shoulder_drake.motion.synthetic import (
    CHAIN_ANGLES,
    FlexionSpec,
    RestSkeleton,
    chain_angles,
    chain_pose,
    minimum_jerk,
    synthetic_flexion,
)
from shoulder_drake.motion.trc import load_landmarks
from shoulder_drake.skeleton.isb import euler_yxz, isb_angles, relative_rotation
from shoulder_drake.skeleton.landmarks import BODY_LANDMARKS, example_rest_landmarks, from_seth_markers

DEG = np.pi / 180


def _wrapped(a):
    return np.angle(np.exp(1j * np.asarray(a)))


@pytest.fixture(scope="module")
def example_rest() -> RestSkeleton:
    lm = example_rest_landmarks()
    # joint centres a few mm off the landmarks, as in a real model (AC joint ≠ AC landmark)
    return RestSkeleton(lm, lm["SC"], lm["AC"] + [-0.002, 0.001, 0.003], lm["GH"])


@pytest.fixture(scope="module")
def seth_rest(reference) -> RestSkeleton:
    pts = json.loads((reference / "derived/seth2019_default_pose.json").read_text())["points"]
    return RestSkeleton(from_seth_markers(pts), np.array(pts["SC"]), np.array(pts["AC_clav"]),
                        np.array(pts["GH"]))


@pytest.fixture(params=["example", pytest.param("seth", marks=pytest.mark.reference)])
def rest(request) -> RestSkeleton:
    return request.getfixturevalue(f"{request.param}_rest")


# --- minimum jerk --------------------------------------------------------------------------------

def test_minimum_jerk_profile_and_derivatives():
    t0, T, q0, q1 = 0.3, 2.5, 0.2, 2.6
    t = np.linspace(-0.5, 3.5, 4001)
    q, qd, qdd = minimum_jerk(t, t0, T, q0, q1)
    assert q[0] == q0 and q[-1] == q1
    mid = minimum_jerk(t0 + T / 2, t0, T, q0, q1)
    assert mid[0] == pytest.approx((q0 + q1) / 2)
    assert mid[1] == pytest.approx(1.875 * (q1 - q0) / T)  # peak velocity of minimum jerk
    for ends in (t0, t0 + T):
        _, v, a = minimum_jerk(np.array([ends]), t0, T, q0, q1)
        assert v[0] == pytest.approx(0.0, abs=1e-15) and a[0] == pytest.approx(0.0, abs=1e-12)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, h)[1:-1], qd[1:-1], atol=2e-5)
    np.testing.assert_allclose(np.gradient(qd, h)[1:-1], qdd[1:-1], atol=2e-3 * (q1 - q0))
    with pytest.raises(ValueError, match="duration"):
        minimum_jerk(t, 0.0, 0.0, q0, q1)


# --- rhythm table --------------------------------------------------------------------------------

def test_ludewig_table_values_and_signs():
    tab = LUDEWIG_2009_FLEXION
    up = -np.degrees(tab(np.radians([30, 60, 90, 120]))["st_medial_rotation"])
    np.testing.assert_allclose(up, [15.1, 24.4, 33.0, 43.3])  # ≈ 15/24/33/43° (Ludewig 2009)
    tilt = np.degrees(tab(np.radians([30, 120]))["st_posterior_tilt"])
    np.testing.assert_allclose(tilt, [-10.5, 5.4])  # from ≈ −10° to +5°
    assert set(tab.angles) == {"sc_protraction", "sc_depression", "sc_posterior_rotation",
                               "st_protraction", "st_medial_rotation", "st_posterior_tilt"}
    assert "Ludewig" in tab.citation
    df = tab.to_frame()
    np.testing.assert_allclose(df["elevation_deg"], [15.0, 30.0, 60.0, 90.0, 120.0])


@pytest.mark.parametrize("method", ["spline", "pchip", "linear"])
def test_rhythm_interpolation_and_linear_extrapolation(method):
    tab = from_clinical_degrees([15, 30, 60, 90, 120], scapula_upward_rotation=[11.7, 15.1, 24.4, 33.0, 43.3],
                                citation="test", method=method)
    el = tab.elevation
    f = lambda th: tab(th)["st_medial_rotation"]  # noqa: E731
    np.testing.assert_allclose(f(el), -np.radians([11.7, 15.1, 24.4, 33.0, 43.3]), atol=1e-15)
    h = 1e-5
    ends = ((el[-1], 1.0, (el[-2], el[-1])), (el[0], -1.0, (el[0], el[1])))
    for end, outward, (a, b) in ends:
        inner = (f(end) - f(end - outward * h)) / (outward * h)  # slope just inside the table
        # beyond the end: a straight line ...
        th = end + outward * np.radians([5.0, 30.0, 55.0])
        slope = (f(th[1]) - f(th[0])) / (th[1] - th[0])
        np.testing.assert_allclose(f(th), f(end) + slope * (th - end), atol=1e-14)
        if method == "linear":  # ... continuing the end interval
            assert slope == pytest.approx((f(b) - f(a)) / (b - a), rel=1e-12)
        else:  # ... leaving the interpolant with a continuous slope (C1)
            assert slope == pytest.approx(inner, rel=1e-3)
    if method == "spline":  # C2: the curvature vanishes at the ends, like the straight line
        d2 = (f(el[-1]) - 2 * f(el[-1] - h) + f(el[-1] - 2 * h)) / h**2
        assert abs(d2) < 1e-3 * abs(slope) / np.radians(30.0)
    fine = f(np.linspace(el[0], el[-1], 500))
    assert np.all(np.diff(fine) < 0)  # monotone data stay monotone (upward rotation grows)


def test_rhythm_table_validation():
    with pytest.raises(ValueError, match="unknown angle"):
        RhythmTable(np.array([0.1, 0.2]), {"gh_elevation": np.zeros(2)}, "x")
    with pytest.raises(ValueError, match="increasing"):
        RhythmTable(np.array([0.2, 0.1]), {}, "x")


# --- the chain -----------------------------------------------------------------------------------

def test_motion_starts_at_rest_and_holds(rest):
    t = np.array([-1.0, 0.0, 2.5, 4.0])
    motion = synthetic_flexion(t, rest)
    for name, p in rest.landmarks.items():
        if name in motion.landmarks:
            np.testing.assert_allclose(motion.landmarks[name][:2], np.tile(p, (2, 1)), atol=1e-14)
            np.testing.assert_allclose(motion.landmarks[name][2], motion.landmarks[name][3], atol=1e-15)
    assert motion.elevation[0] == pytest.approx(rest.rest_elevation)
    assert motion.elevation[-1] == pytest.approx(150 * DEG)
    for k in CHAIN_ANGLES:
        assert motion.angles[k][0] == pytest.approx(rest.rest_angles()[k], abs=1e-14), k


def test_chain_landmarks_give_back_the_prescribed_angles(rest):
    t = np.linspace(0.0, 2.5, 101)
    motion = synthetic_flexion(t, rest)
    back = isb_angles(motion.landmarks)
    for k in ("sc_protraction", "sc_depression", "st_protraction", "st_medial_rotation",
              "st_posterior_tilt", "ht_plane_of_elevation", "ht_elevation_isb", "ht_axial_rotation"):
        np.testing.assert_allclose(_wrapped(back[k] - motion.angles[k]), 0.0, atol=1e-10, err_msg=k)
    np.testing.assert_allclose(back["humerothoracic_elevation"], motion.elevation, atol=1e-10)
    # the clavicle's axial rotation is in the body rotation, not in its landmarks
    R_WC = motion.rotations["clavicle"] @ rest.R_WC0
    a, b, g = euler_yxz(relative_rotation(rest.R_WT, R_WC))
    np.testing.assert_allclose(g, motion.angles["sc_posterior_rotation"], atol=1e-10)
    assert np.degrees(motion.angles["sc_posterior_rotation"][-1]) > 20  # it does rotate
    # flexion plane reached once the arm is 30° above rest, and held
    above = motion.elevation > rest.rest_elevation + 30 * DEG
    np.testing.assert_allclose(motion.angles["ht_plane_of_elevation"][above], 90 * DEG, atol=1e-12)


def test_chain_is_rigid_and_jointed(rest):
    motion = synthetic_flexion(np.linspace(0.0, 2.5, 26), rest)
    for body, names in BODY_LANDMARKS.items():
        have = [n for n in names if n in motion.landmarks]
        for a, b in combinations(have, 2):
            d = np.linalg.norm(motion.landmarks[a] - motion.landmarks[b], axis=1)
            np.testing.assert_allclose(d, np.linalg.norm(rest.landmarks[a] - rest.landmarks[b]), atol=1e-12)
    jc = motion.joint_centres
    np.testing.assert_allclose(jc["SC"], np.tile(rest.sc, (26, 1)))
    np.testing.assert_allclose(np.linalg.norm(jc["AC"] - jc["SC"], axis=1), np.linalg.norm(rest.ac - rest.sc), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(jc["GH"] - jc["AC"], axis=1), np.linalg.norm(rest.gh - rest.ac), atol=1e-12)
    # the joint centres ride on the bodies that carry them
    for body, joint in (("clavicle", "AC"), ("scapula", "GH")):
        p = motion.transform_points(body, getattr(rest, joint.lower())[None, :])[:, 0]
        np.testing.assert_allclose(p, jc[joint], atol=1e-12)
    p = motion.transform_points("humerus", rest.gh[None, :])[:, 0]
    np.testing.assert_allclose(p, jc["GH"], atol=1e-12)  # the humerus turns about GH


def test_landmark_velocities_are_time_derivatives(rest):
    t = np.linspace(-0.1, 2.6, 2701)
    motion = synthetic_flexion(t, rest)
    h = t[1] - t[0]
    for name, p in motion.landmarks.items():
        v = motion.landmark_velocities[name]
        # central differences (O(h²) truncation, ≲ 1e-4 m/s at h = 1 ms where the jerk is high; speeds reach ~1 m/s)
        np.testing.assert_allclose(np.gradient(p, h, axis=0)[1:-1], v[1:-1], atol=1e-4, err_msg=name)
        # the trapezoidal integral of the velocity gives back the displacement
        disp = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * h * (v[1:] + v[:-1]), axis=0)])
        np.testing.assert_allclose(disp, p - p[0], atol=2e-6, err_msg=name)
    speeds = np.array([np.linalg.norm(v, axis=1) for v in motion.landmark_velocities.values()])
    assert speeds[:, t <= 0.0].max() == 0.0 and speeds[:, t >= 2.5].max() == 0.0
    assert speeds.max() > 0.3  # the elbow moves at a few tenths of a m/s


def test_upward_rotation_follows_the_rhythm_table(rest):
    tab = LUDEWIG_2009_FLEXION
    th0 = rest.rest_elevation
    th = np.radians([30.0, 60.0, 90.0, 120.0, 150.0])  # table points, and one extrapolated
    pose = chain_pose(chain_angles(th, rest), rest)
    up = isb_angles(pose.landmarks)["scapular_upward_rotation"]
    up_rest = isb_angles(rest.landmarks)["scapular_upward_rotation"]
    table = -tab(th)["st_medial_rotation"]
    table_rest = -tab(np.array(th0))["st_medial_rotation"]
    np.testing.assert_allclose(up - up_rest, table - table_rest, atol=1e-10)
    # explicitly the published increments between table points: 15.1 -> 24.4 -> 33.0 -> 43.3°
    np.testing.assert_allclose(np.degrees(np.diff(up[:4])), [9.3, 8.6, 10.3], atol=1e-8)
    # beyond the table (120° -> 150°) the increase continues along a straight line
    mid = chain_pose(chain_angles(np.radians([135.0]), rest), rest)
    up_mid = isb_angles(mid.landmarks)["scapular_upward_rotation"][0]
    assert up[4] - up_mid == pytest.approx(up_mid - up[3], abs=1e-10)
    assert np.degrees(up[4] - up[3]) == pytest.approx(10.9, abs=0.1)


def test_custom_spec_and_errors(example_rest):
    spec = FlexionSpec(peak_elevation=100 * DEG, duration=1.0, start_time=0.5,
                       plane_of_elevation=60 * DEG, rhythm=from_clinical_degrees(
                           [0, 180], scapula_upward_rotation=[0, 60], citation="1/3 ratio"))
    motion = synthetic_flexion(np.array([0.0, 1.5]), example_rest, spec)
    assert np.degrees(motion.elevation[-1]) == pytest.approx(100.0)
    assert np.degrees(motion.angles["ht_plane_of_elevation"][-1]) == pytest.approx(60.0)
    d_up = -(motion.angles["st_medial_rotation"][-1] - motion.angles["st_medial_rotation"][0])
    assert d_up == pytest.approx((motion.elevation[-1] - motion.elevation[0]) / 3)
    # angles the table does not give stay at rest
    assert motion.angles["sc_protraction"][-1] == pytest.approx(motion.angles["sc_protraction"][0])
    with pytest.raises(ValueError, match="not above the start elevation"):
        synthetic_flexion(np.zeros(1), example_rest, FlexionSpec(peak_elevation=5 * DEG))
    with pytest.raises(ValueError, match="duration"):
        FlexionSpec(duration=-1.0)
    with pytest.raises(ValueError, match="missing rest landmark"):
        RestSkeleton.from_landmarks({k: v for k, v in example_rest_landmarks().items() if k != "EM"})


def test_to_trajectory(example_rest):
    traj = synthetic_flexion(np.linspace(0, 2.5, 11), example_rest).to_trajectory()
    assert traj.positions.shape == (11, len(traj.names), 3)
    assert "EM" in traj.names and traj.to_frame().shape[0] == 11 * len(traj.names)


# --- the FLX01 raise that sets the default duration -------------------------------------------------

@pytest.mark.reference
def test_flx01_raise_duration_quoted_in_the_docs(reference):
    lm = load_landmarks(reference / Path("seth2019/motion/FLX01.trc"))
    elev = np.degrees(isb_angles(lm.as_dict())["humerothoracic_elevation"])
    peak = int(np.argmax(elev))
    rest = np.median(elev[:50])
    rise = (elev[: peak + 1] - rest) / (elev[peak] - rest)
    start = lm.time[np.argmax(rise >= 0.02)]
    assert rest == pytest.approx(8.3, abs=0.1) and elev[peak] == pytest.approx(152.5, abs=0.1)
    assert start == pytest.approx(0.87, abs=0.01) and lm.time[peak] == pytest.approx(3.31, abs=0.01)
    assert lm.time[peak] - start == pytest.approx(FlexionSpec().duration, abs=0.1)


def test_a_relaxed_start_below_the_rest_pose():
    """``start_elevation`` starts (and holds) the motion there, below the model's rest elevation; the raise
    then ends at the peak as before, and the plane of elevation blends from the start."""
    from shoulder_drake.skeleton.isb import isb_angles
    from shoulder_drake.skeleton.landmarks import example_rest_landmarks

    rest = RestSkeleton.from_landmarks(example_rest_landmarks())
    start = np.radians(8.3)
    assert start < rest.rest_elevation
    spec = FlexionSpec(start_elevation=start, start_time=0.2)
    motion = synthetic_flexion(np.array([0.0, 0.1, 0.2, 1.45, 2.7]), rest, spec)
    elevation = isb_angles(motion.landmarks)["humerothoracic_elevation"]
    np.testing.assert_allclose(elevation[:3], start, atol=1e-9)
    np.testing.assert_allclose(elevation[-1], np.radians(150.0), atol=1e-9)
    assert np.all(np.diff(elevation[2:]) > 0)
    # the rhythm's increments from rest, continued below its first point: the scapula rotates down from rest
    up_rest = -chain_angles(np.array(rest.rest_elevation), rest, spec)["st_medial_rotation"]
    up_start = -chain_angles(np.array(start), rest, spec)["st_medial_rotation"]
    assert up_start < up_rest
    with pytest.raises(ValueError, match="start_elevation"):
        FlexionSpec(start_elevation=np.radians(160.0))
