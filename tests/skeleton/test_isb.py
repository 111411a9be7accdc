"""ISB frames and Euler angles (shoulder_drake.skeleton.isb)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shoulder_drake.motion.trc import load_landmarks
from shoulder_drake.skeleton.isb import (
    LandmarkGeometryError,
    clavicle_angles,
    clavicle_frame,
    euler_yxy,
    euler_yxz,
    humerothoracic_angles,
    humerothoracic_elevation,
    humerus_frame,
    isb_angles,
    rot_x,
    rot_y,
    rot_z,
    rotation_yxy,
    rotation_yxz,
    scapula_frame,
    scapular_upward_rotation,
    scapulothoracic_angles,
    segment_frames,
    thorax_frame,
)
from shoulder_drake.skeleton.landmarks import example_rest_landmarks

RNG = np.random.default_rng(20240605)

# Landmarks whose ISB frames are the identity, in a frame with IJ / AA / SC / GH at the origin
# (x anterior, y up, z right; m). Rotating and moving them gives frames with known rotations.
THORAX_LOCAL = {"IJ": np.zeros(3), "C7": np.array([-0.10, 0.0, 0.0]), "PXT8": np.array([-0.05, -0.17, 0.0])}
SCAPULA_LOCAL = {"AA": np.zeros(3), "TS": np.array([0.0, 0.0, -0.10]), "AI": np.array([0.0, -0.12, -0.09])}
HUMERUS_LOCAL = {"GH": np.zeros(3), "EM": np.array([0.0, -0.29, -0.033]), "EL": np.array([0.0, -0.29, 0.033])}


def _place(local: dict, R: np.ndarray, p: np.ndarray) -> dict:
    """Landmarks of a segment posed with rotation R (..., 3, 3) and origin p (..., 3)."""
    return {k: np.einsum("...ij,j->...i", R, v) + p for k, v in local.items()}


def _random_rotations(n: int) -> np.ndarray:
    return Rotation.random(n, random_state=RNG.integers(1 << 31)).as_matrix()


def test_local_landmark_sets_give_identity_frames():
    np.testing.assert_allclose(thorax_frame(*THORAX_LOCAL.values())[0], np.eye(3), atol=1e-15)
    s = SCAPULA_LOCAL
    np.testing.assert_allclose(scapula_frame(s["AA"], s["TS"], s["AI"])[0], np.eye(3), atol=1e-15)
    h = HUMERUS_LOCAL
    np.testing.assert_allclose(humerus_frame(h["GH"], h["EM"], h["EL"])[0], np.eye(3), atol=1e-15)


def test_frames_are_proper_rotations_at_origins():
    lm = example_rest_landmarks()
    frames = segment_frames(lm)
    assert set(frames) == {"thorax", "clavicle", "scapula", "humerus"}
    for name, origin in (("thorax", "IJ"), ("clavicle", "SC"), ("scapula", "AA"), ("humerus", "GH")):
        R, o = frames[name]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(o, lm[origin])


@pytest.mark.parametrize("seq", ["YXZ", "YXY"])
def test_elementary_rotations_match_scipy(seq):
    angles = RNG.uniform(-3, 3, size=(50, 3))
    if seq == "YXZ":
        ours = rotation_yxz(*angles.T)
    else:
        ours = rotation_yxy(*angles.T)
    np.testing.assert_allclose(ours, Rotation.from_euler(seq, angles).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(rot_x(0.3) @ rot_y(0.2) @ rot_z(0.1),
                               Rotation.from_euler("XYZ", [0.3, 0.2, 0.1]).as_matrix(), atol=1e-15)


def test_euler_round_trips():
    n = 200
    a = np.stack([RNG.uniform(-np.pi, np.pi, n), RNG.uniform(-1.5, 1.5, n), RNG.uniform(-np.pi, np.pi, n)])
    np.testing.assert_allclose(np.array(euler_yxz(rotation_yxz(*a))), a, atol=1e-12)
    b = np.stack([RNG.uniform(-np.pi, np.pi, n), RNG.uniform(-3.1, -0.05, n), RNG.uniform(-np.pi, np.pi, n)])
    np.testing.assert_allclose(np.array(euler_yxy(rotation_yxy(*b))), b, atol=1e-12)


def test_yxy_gimbal_lock():
    beta, alpha, gamma = euler_yxy(rot_y(np.array([0.4, -1.0])))
    np.testing.assert_allclose(alpha, 0.0, atol=1e-8)
    np.testing.assert_allclose(beta, 0.0)
    np.testing.assert_allclose(gamma, [0.4, -1.0])
    beta, alpha, gamma = euler_yxy(rot_x(-np.pi) @ rot_y(0.7))
    assert alpha == pytest.approx(-np.pi) and beta == 0.0
    np.testing.assert_allclose(rotation_yxy(beta, alpha, gamma), rot_x(-np.pi) @ rot_y(0.7), atol=1e-12)


def test_random_rotated_landmark_sets_give_rotations_back():
    """Thorax posed randomly; scapula, clavicle and humerus posed by known ISB angles relative to it."""
    n = 100
    R_WT = _random_rotations(n)
    p_T = RNG.normal(size=(n, 3))
    lm = _place(THORAX_LOCAL, R_WT, p_T)

    st = np.stack([RNG.uniform(-1.5, 1.5, n), RNG.uniform(-1.2, 1.2, n), RNG.uniform(-1.5, 1.5, n)])
    lm |= _place(SCAPULA_LOCAL, R_WT @ rotation_yxz(*st), RNG.normal(size=(n, 3)))

    ht = np.stack([RNG.uniform(-3, 3, n), RNG.uniform(-3.0, -0.1, n), RNG.uniform(-3, 3, n)])
    lm |= _place(HUMERUS_LOCAL, R_WT @ rotation_yxy(*ht), RNG.normal(size=(n, 3)))

    sc_angles = np.stack([RNG.uniform(-1.5, 1.5, n), RNG.uniform(-1.2, 1.2, n)])
    R_TC = rotation_yxz(sc_angles[0], sc_angles[1], np.zeros(n))
    sc = RNG.normal(size=(n, 3))
    lm["SC"] = sc
    lm["AC"] = sc + 0.15 * np.einsum("nij,j->ni", R_WT @ R_TC, [0.0, 0.0, 1.0])

    out = isb_angles(lm)
    np.testing.assert_allclose([out["st_protraction"], out["st_medial_rotation"], out["st_posterior_tilt"]], st, atol=1e-10)
    np.testing.assert_allclose([out["ht_plane_of_elevation"], out["ht_elevation_isb"], out["ht_axial_rotation"]], ht, atol=1e-10)
    np.testing.assert_allclose(out["humerothoracic_elevation"], -ht[1], atol=1e-10)
    np.testing.assert_allclose([out["sc_protraction"], out["sc_depression"]], sc_angles, atol=1e-10)
    np.testing.assert_allclose(out["sc_posterior_rotation"], 0.0, atol=1e-12)  # invisible to SC, AC
    # body-fixed clavicle frames (with axial rotation) decompose correctly too
    gamma = RNG.uniform(-1, 1, n)
    a, b, g = clavicle_angles(R_WT, R_WT @ rotation_yxz(sc_angles[0], sc_angles[1], gamma))
    np.testing.assert_allclose([a, b, g], [sc_angles[0], sc_angles[1], gamma], atol=1e-10)


def test_angles_invariant_to_lab_rotation():
    lm = example_rest_landmarks()
    before = isb_angles(lm)
    Q, t = _random_rotations(1)[0], np.array([0.3, -1.0, 2.0])
    after = isb_angles({k: Q @ v + t for k, v in lm.items()})
    for k in before:
        assert after[k] == pytest.approx(before[k], abs=1e-12), k


# --- sign conventions on hand-made poses ---------------------------------------------------------

THORAX_ID = _place(THORAX_LOCAL, np.eye(3), np.zeros(3))
GH = np.array([-0.03, -0.02, 0.17])


def _arm(direction_from_gh_to_elbow, across):
    """Humerus landmarks: elbow 0.29 m from GH along a direction, epicondyles ±33 mm 'across' (EL side)."""
    d = np.asarray(direction_from_gh_to_elbow, float)
    elbow = GH + 0.29 * d / np.linalg.norm(d)
    e = np.asarray(across, float) / np.linalg.norm(across)
    return THORAX_ID | {"GH": GH, "EM": elbow - 0.033 * e, "EL": elbow + 0.033 * e}


def test_arm_signs():
    hang = isb_angles(_arm([0, -1, 0], [0, 0, 1]))
    assert hang["humerothoracic_elevation"] == pytest.approx(0.0, abs=1e-7)

    forward = isb_angles(_arm([1, 0, 0], [0, 0, 1]))  # raised forward 90°, EL lateral
    assert np.degrees(forward["humerothoracic_elevation"]) == pytest.approx(90.0)
    assert np.degrees(forward["ht_elevation_isb"]) == pytest.approx(-90.0)  # ISB: negative
    assert np.degrees(forward["ht_plane_of_elevation"]) == pytest.approx(90.0)  # flexion plane

    side = isb_angles(_arm([0, 0, 1], [0, 1, 0]))  # abducted 90° in the frontal plane
    assert np.degrees(side["humerothoracic_elevation"]) == pytest.approx(90.0)
    assert np.degrees(side["ht_plane_of_elevation"]) == pytest.approx(0.0, abs=1e-9)

    up = isb_angles(_arm([0.2, 1, 0], [0, 0, 1]))  # nearly overhead through flexion
    assert np.degrees(up["humerothoracic_elevation"]) == pytest.approx(180 - np.degrees(np.arctan(0.2)))
    assert np.degrees(up["ht_plane_of_elevation"]) == pytest.approx(90.0)

    behind = isb_angles(_arm([-1, -1, 0], [0, 0, 1]))  # extension: plane of elevation −90°
    assert np.degrees(behind["ht_plane_of_elevation"]) == pytest.approx(-90.0)


def test_humeral_axial_rotation_sign():
    """Arm abducted 90°: turning the lateral epicondyle forward is internal rotation (+)."""
    base = rotation_yxy(0.0, -np.pi / 2, 0.0)
    R_WH = base @ rot_y(np.radians(30.0))
    lm = THORAX_ID | _place(HUMERUS_LOCAL, R_WH, GH)
    out = isb_angles(lm)
    assert np.degrees(out["ht_axial_rotation"]) == pytest.approx(30.0)
    # the forearm (elbow flexed, pointing along the humerus X axis) swings downwards: internal
    assert (R_WH @ [1.0, 0.0, 0.0])[1] < 0
    # with the arm hanging, internal rotation moves EL forward
    lm = THORAX_ID | _place(HUMERUS_LOCAL, rot_y(np.radians(30.0)), GH)
    assert (lm["EL"] - lm["EM"])[0] > 0
    assert np.degrees(isb_angles(lm)["ht_axial_rotation"]) == pytest.approx(30.0)


def test_scapula_signs():
    R_WT = np.eye(3)
    base = rot_y(np.radians(35.0))  # a typical protracted rest orientation
    ref = _place(SCAPULA_LOCAL, base, np.zeros(3))
    # upward rotation: rotate about the (floating) anterior axis so that AI moves laterally
    up = _place(SCAPULA_LOCAL, base @ rot_x(np.radians(-20.0)), np.zeros(3))
    lateral = base @ [0.0, 0.0, 1.0]
    assert (up["AI"] - ref["AI"]) @ lateral > 0  # inferior angle moves laterally
    R = scapula_frame(up["AA"], up["TS"], up["AI"])[0]
    assert np.degrees(scapular_upward_rotation(R_WT, R)) == pytest.approx(20.0)
    a, b, g = scapulothoracic_angles(R_WT, R)
    assert np.degrees(a) == pytest.approx(35.0)  # protraction + (AA forward of TS)
    assert ref["AA"][0] - ref["TS"][0] > 0
    # posterior tilt: rotate about Z_s so that the inferior angle moves forward
    tilt = _place(SCAPULA_LOCAL, base @ rot_z(np.radians(10.0)), np.zeros(3))
    assert (tilt["AI"] - ref["AI"])[0] > 0
    R = scapula_frame(tilt["AA"], tilt["TS"], tilt["AI"])[0]
    assert np.degrees(scapulothoracic_angles(R_WT, R)[2]) == pytest.approx(10.0)


def test_clavicle_signs():
    R_WT = np.eye(3)
    sc = np.array([0.01, 0.0, 0.03])
    # AC up and back relative to SC: elevated (β < 0) and retracted (α < 0)
    c10, s10, c20, s20 = np.cos(np.radians(10)), np.sin(np.radians(10)), np.cos(np.radians(20)), np.sin(np.radians(20))
    ac = sc + 0.15 * np.array([-c10 * s20, s10, c10 * c20])
    assert ac[0] < sc[0] and ac[1] > sc[1]  # AC behind and above SC
    a, b, g = clavicle_angles(R_WT, clavicle_frame(sc, ac, R_WT)[0])
    assert np.degrees(a) == pytest.approx(-20.0)  # retraction
    assert np.degrees(b) == pytest.approx(-10.0)  # elevation
    assert g == pytest.approx(0.0, abs=1e-12)


def test_thorax_from_midpoints_only():
    lm = example_rest_landmarks()
    full = isb_angles(lm)
    mid = dict(lm)
    mid["IJC7"] = 0.5 * (lm["IJ"] + lm["C7"])
    mid["PXT8"] = 0.5 * (lm["PX"] + lm["T8"])
    for k in ("C7", "PX", "T8"):
        del mid[k]
    only = isb_angles(mid)
    for k in full:
        assert only[k] == pytest.approx(full[k], abs=1e-12), k



def test_vectorised_shapes_and_bad_geometry():
    lm = {k: np.tile(v, (7, 1)) for k, v in example_rest_landmarks().items()}
    out = isb_angles(lm)
    assert all(v.shape == (7,) for v in out.values())
    assert humerothoracic_angles(np.eye(3), np.eye(3))[1] == pytest.approx(0.0)
    assert humerothoracic_elevation(np.eye(3), rot_z(0.5)) == pytest.approx(0.5)
    with pytest.raises(LandmarkGeometryError):
        scapula_frame(np.zeros(3), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="thorax frame needs"):
        isb_angles({"GH": np.zeros(3)})


# --- FLX01 ---------------------------------------------------------------------------------------

@pytest.mark.reference
def test_flx01_humerothoracic_elevation(reference):
    lm = load_landmarks(reference / Path("seth2019/motion/FLX01.trc"))
    out = isb_angles(lm.as_dict())
    elev = np.degrees(out["humerothoracic_elevation"])
    assert elev[0] == pytest.approx(8.4, abs=0.5)  # README: the trial starts at 8°
    assert elev.max() >= 150.0
    peak = int(np.argmax(elev))
    assert 3.0 < lm.time[peak] < 3.6
    # raised through flexion: plane of elevation 55-90° whenever the arm is above 45°
    plane = np.degrees(out["ht_plane_of_elevation"])[elev > 45]
    assert plane.min() > 50 and plane.max() < 90
    # the scapula rotates upward as the arm rises (rest ≈ −3°, top > 50°)
    up = np.degrees(out["scapular_upward_rotation"])
    assert up[peak] - up[0] > 50
    assert "sc_protraction" not in out  # no SC, AC markers


def test_cross_and_unit_are_numpys_bit_for_bit():
    """The frames' cross product and normalisation are numpy's arithmetic without its overhead: the same bits."""
    from shoulder_drake.skeleton import isb
    from shoulder_drake.skeleton.vectors import cross3
    rng = np.random.default_rng(3)
    for shape_a, shape_b in [((3,), (3,)), ((40, 3), (40, 3)), ((4, 1, 3), (1, 5, 3))]:
        a = rng.normal(size=shape_a) * 10.0 ** rng.uniform(-4, 4, size=shape_a[:-1] + (1,))
        b = rng.normal(size=shape_b)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
        assert np.array_equal(isb._unit(a, "a"), a / np.linalg.norm(a, axis=-1, keepdims=True))
    with pytest.raises(isb.LandmarkGeometryError, match="zero-length"):
        isb._unit(np.zeros(3), "a")
    with pytest.raises(ValueError, match="3-vectors"):
        cross3(np.zeros((2, 4)), np.zeros((2, 4)))
