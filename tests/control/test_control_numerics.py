"""Numerics of the tracking controller: the step prediction, the objective's terms, the tracking law, the cone."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.control import objective
from shoulder_drake.control.plant_step import velocity_prediction
from shoulder_drake.control.qp import ActivationQP
from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.control.stability import glenoid_cone_normals, inset_hull
from shoulder_drake.control.tracking import chase_targets, pd_targets, velocity_targets
from shoulder_drake.skeleton.glenoid import ray_cast_on_glenoid

rng = np.random.default_rng(7)


def random_spd(n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_velocity_prediction_is_the_implicit_step():
    nv, S, C = 5, 3, 2
    M, v, h = random_spd(nv), rng.normal(size=nv), 1e-3
    tau, B = rng.normal(size=nv), rng.normal(size=(nv, S))
    D = np.abs(rng.normal(size=nv))
    G = rng.normal(size=(C, nv))
    k, d = np.array([1e6, 5e5]), np.array([1e3, 0.0])
    gains = h * h * k + h * d
    v0, P = velocity_prediction(M, v, h, tau, B, damping=D, constraint_rows=G, constraint_gains=gains)
    a = rng.uniform(size=S)
    v_next = v0 + P @ a
    # M (v+ - v) = h (tau + B a - D v+ - G^T (h k + d) G v+)
    residual = M @ (v_next - v) - h * (tau + B @ a - D * v_next - G.T @ ((h * k + d) * (G @ v_next)))
    np.testing.assert_allclose(residual, 0, atol=1e-10 * np.abs(M @ v).max())
    # without constraints it reduces to explicit forces with implicit damping only
    v0b, Pb = velocity_prediction(M, v, h, tau, B)
    np.testing.assert_allclose(M @ (v0b + Pb @ a - v), h * (tau + B @ a), atol=1e-12)


def _fd_gradient(cost, a, eps=1e-6):
    return np.array([(cost(a + eps * e) - cost(a - eps * e)) / (2 * eps) for e in np.eye(len(a))])


def test_each_objective_term_is_its_quadratic():
    """Every term's (H, g) is the exact gradient of its cost (finite differences), and the total sums them."""
    S, nv = 4, 6
    JP = [rng.normal(size=(3, S)) for _ in range(3)]
    r = [rng.normal(size=3) for _ in range(3)]
    w = [1.0, 0.3, 0.0]
    wa, wd, wv, a_prev = 0.01, 0.1, 0.2, rng.uniform(size=S)
    P, v0, v = rng.normal(size=(nv, S)), rng.normal(size=nv), rng.normal(size=nv)
    costs = {
        "tracking": lambda a: 0.5 * sum(wk * np.sum((J @ a + rk) ** 2) for wk, J, rk in zip(w, JP, r)),
        "effort": lambda a: 0.5 * wa * np.sum(scale * a ** 2),
        "smoothness": lambda a: 0.5 * wd * np.sum(scale * (a - a_prev) ** 2),
        "velocity": lambda a: 0.5 * wv * np.sum((v0 + P @ a - v) ** 2),
    }
    settings = ControllerSettings(activation_weight=wa, damping_weight=wd, velocity_weight=wv)
    scale = settings.effort_scale(rng.uniform(200.0, 2000.0, size=S))
    terms = objective.objective_terms(settings, a_prev, JP, r, w, P, v0, v, scale)
    assert [q.name for q in terms] == ["effort", "smoothness", "tracking", "velocity"]
    a = rng.uniform(size=S)
    for q in terms:
        np.testing.assert_allclose(q.H @ a + q.g, _fd_gradient(costs[q.name], a), rtol=1e-6, atol=1e-9,
                                   err_msg=q.name)
    H, g = objective.total(terms)
    np.testing.assert_allclose(H @ a + g, _fd_gradient(lambda b: sum(c(b) for c in costs.values()), a),
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(H, H.T)
    assert np.all(np.linalg.eigvalsh(H) > 0)
    # a zero velocity weight leaves its term out
    assert "velocity" not in [q.name for q in objective.objective_terms(
        ControllerSettings(velocity_weight=0.0), a_prev, JP, r, w, P, v0, v)]


def test_landmark_velocity_targets():
    p_t, v_t, p = np.array([[0.1, 0, 0]]), np.array([[0, 0.2, 0]]), np.zeros((1, 3))
    np.testing.assert_allclose(chase_targets(p_t, v_t, p, 0.01), [[10.0, 0.2, 0]])
    with pytest.raises(ValueError):
        chase_targets(p_t, v_t, p, 0.0)
    np.testing.assert_allclose(velocity_targets(ControllerSettings(tracking="chase", chase_time=0.01), 1e-3,
                                                p_t, v_t, np.zeros((1, 3)), p, np.zeros((1, 3))), [[10.0, 0.2, 0]])


def test_pd_targets_are_a_critically_damped_error_step():
    """v* = v + h (a_t + 2 zeta w e_v + w^2 e_p), with the errors clipped in length."""
    h, f = 1e-3, 10.0
    w = 2 * np.pi * f
    p_t, v_t, a_t = np.array([[0.001, 0, 0]]), np.array([[0, 0.01, 0]]), np.array([[0, 0, 1.0]])
    p, v = np.zeros((1, 3)), np.zeros((1, 3))
    out = pd_targets(p_t, v_t, a_t, p, v, h, f, 1.0, 0.01, 0.2)
    np.testing.assert_allclose(out, h * (a_t + 2 * w * (v_t - v) + w * w * (p_t - p)))
    far = pd_targets(np.array([[1.0, 0, 0]]), v_t, a_t, p, v, h, f, 1.0, 0.01, 0.2)  # 1 m off: clipped to 1 cm
    np.testing.assert_allclose(far[0, 0], h * w * w * 0.01)


def test_cone_agrees_with_the_ray_cast():
    """A force passes the cone test exactly when its ray from H hits inside the (convex) outline."""
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    outline = np.column_stack([0.016 * np.cos(angles), 0.012 * np.sin(angles)])  # convex, 32 x 24 mm
    H = np.array([0.03, 0.004, -0.002])
    N = glenoid_cone_normals(outline, H)
    F = rng.normal(size=(2000, 3)) * [1.0, 0.4, 0.4] - [1.0, 0, 0]
    inside_cone = np.all(F @ N.T >= 0, axis=1)
    stable = ray_cast_on_glenoid(F, H, outline).stable
    assert 0.2 < inside_cone.mean() < 0.9  # both kinds present
    np.testing.assert_array_equal(inside_cone, stable)
    with pytest.raises(ValueError):
        glenoid_cone_normals(outline, [-0.01, 0, 0])


def test_inset_hull_moves_every_edge_inwards():
    square = np.array([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02], [0.01, 0.005]])  # one point inside
    np.testing.assert_allclose(inset_hull(square, 0.0), square[:4])
    inset = inset_hull(square, 0.001)
    np.testing.assert_allclose(np.sort(inset, axis=0), np.sort(square[:4] * 0.9 + 0.001, axis=0), atol=1e-15)
    with pytest.raises(ValueError, match="no glenoid area"):
        inset_hull(square, 0.011)
    with pytest.raises(ValueError):
        inset_hull(square, -1e-3)
    # the cone through the inset admits a ray exactly when it hits the inset polygon
    H = np.array([0.03, 0.01, 0.01])
    N = glenoid_cone_normals(square, H, margin=0.001)
    F = rng.normal(size=(2000, 3)) * [1.0, 0.4, 0.4] - [1.0, 0, 0]
    np.testing.assert_array_equal(np.all(F @ N.T >= 0, axis=1), ray_cast_on_glenoid(F, H, inset).stable)


def _solve_split(weighting, split):
    """The QP's activations for a fixed random problem of 4 segments, with segment 1 cut into two halves of
    half its strength and half its force per unit activation when ``split``; returns (a, P a)."""
    rng = np.random.default_rng(7)
    S, nv = 4, 6
    P = rng.normal(size=(nv, S))
    F = np.array([700.0, 2600.0, 1300.0, 900.0])
    JP = [rng.normal(size=(3, nv)) @ P for _ in range(2)]
    r = [-J @ np.array([0.5, 0.6, 0.4, 0.5]) for J in JP]  # tracking alone asks for these activations
    a_prev = np.array([0.2, 0.4, 0.1, 0.3])
    if split:
        P = np.column_stack([P[:, 0], P[:, 1] / 2, P[:, 1] / 2, P[:, 2:]])
        JP = [np.column_stack([J[:, 0], J[:, 1] / 2, J[:, 1] / 2, J[:, 2:]]) for J in JP]
        F = np.array([F[0], F[1] / 2, F[1] / 2, *F[2:]])
        a_prev = np.array([a_prev[0], a_prev[1], a_prev[1], *a_prev[2:]])
    settings = ControllerSettings(activation_weight=0.5, damping_weight=0.05, velocity_weight=0.0,
                                  effort_weighting=weighting)
    v0 = np.zeros(nv)
    H, g = objective.total(objective.objective_terms(settings, a_prev, JP, r, [1.0, 0.5], P, v0, v0,
                                                     settings.effort_scale(F)))
    a, _ = ActivationQP(len(F), "clarabel").solve(H, g, np.zeros(len(F)), np.ones(len(F)))
    return a, P @ a


def test_the_effort_does_not_depend_on_how_a_muscle_is_cut_into_segments():
    """Issue 18: with the strength-weighted effort, cutting a segment into two halves (each half as strong,
    half the force per unit activation) leaves the predicted generalized forces on the bones unchanged; with
    the uniform Σ a² it does not (the split muscle costs double)."""
    a, Pa = _solve_split("max_isometric_force", split=False)
    a2, Pa2 = _solve_split("max_isometric_force", split=True)
    assert 0.01 < a.min() and a.max() < 0.99  # interior: every term of the cost matters
    np.testing.assert_allclose(a2[1], a2[2], atol=1e-6)
    np.testing.assert_allclose(Pa2, Pa, rtol=1e-5, atol=1e-7)
    _, Pu = _solve_split("uniform", split=False)
    _, Pu2 = _solve_split("uniform", split=True)
    assert np.abs(Pu2 - Pu).max() > 1e-2 * np.abs(Pu).max()


def test_effort_weighting_settings():
    F = np.array([500.0, 2000.0])
    np.testing.assert_allclose(ControllerSettings().effort_scale(F), [0.5, 2.0])  # per kN
    np.testing.assert_allclose(ControllerSettings(effort_weighting="uniform").effort_scale(F), [1.0, 1.0])
    with pytest.raises(ValueError, match="effort_weighting"):
        ControllerSettings(effort_weighting="volume")
    with pytest.raises(ValueError, match="positive"):
        ControllerSettings().effort_scale([500.0, 0.0])
