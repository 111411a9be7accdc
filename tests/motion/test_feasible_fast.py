"""The fast path of the feasible-path IK gives the reference path's results bit for bit.

Two switches: the compiled scapulothoracic ellipsoid distance
(:func:`shoulder_drake.skeleton.scapulothoracic.ellipsoid_distance`, numba, on with
:data:`shoulder_drake.muscles.kernels.AVAILABLE`) and the residual evaluation of
:func:`shoulder_drake.motion.feasible.feasible_paths` (``feasible._FAST``: residuals with the fixed lookups
done once, each point evaluated once). With both off, ``feasible_paths`` runs the code as it was before.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.motion import feasible
from shoulder_drake.motion.synthetic import FlexionSpec, synthetic_flexion
from shoulder_drake.motion.targets import SYNTHETIC_IK_WEIGHTS, rest_skeleton
from shoulder_drake.muscles import kernels
from shoulder_drake.skeleton import scapulothoracic as st
from shoulder_drake.skeleton.model import build_model

needs_numba = pytest.mark.skipif(kernels.numba is None, reason="numba is not installed")


def _same_bits(a, b) -> bool:
    """Equal shape, dtype and bytes (NaN payloads and signed zeros included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _both(p, radii, iterations=60):
    with np.errstate(all="ignore"):  # the centre's normal is 0/0 in numpy
        ref = st._ellipsoid_distance_numpy(p, radii, iterations)
    fast = st._ellipsoid_distance_kernel(np.ascontiguousarray(np.atleast_2d(np.asarray(p, dtype=float))),
                                         np.asarray(radii, dtype=float), iterations)
    return ref, fast


def _points(rng, radii, n):
    """Points on, just inside/outside, deep inside, far outside the ellipsoid, on its axes, at its centre."""
    u = rng.normal(size=(n, 3))
    u[rng.random(n) < 0.2, rng.integers(0, 3)] = 0.0  # in a coordinate plane
    axis = rng.random(n) < 0.1
    u[axis] = np.eye(3)[rng.integers(0, 3, axis.sum())] * rng.choice([-1.0, 1.0], (axis.sum(), 1))
    surface = u / np.linalg.norm(u / radii, axis=1, keepdims=True)  # on the surface, up to rounding
    scale = rng.choice([0.0, 1e-9, 0.2, 0.7, 0.99, 1.0 - 1e-12, 1.0, 1.0 + 1e-12, 1.01, 1.5, 4.0, 1e3], (n, 1))
    return surface * scale


@needs_numba
def test_compiled_ellipsoid_distance_is_bit_identical_to_numpy():
    rng = np.random.default_rng(20240611)
    checked = 0
    for trial in range(400):
        radii = rng.uniform(0.02, 0.3, 3)
        if trial % 5 == 0:
            radii[:] = radii[0]  # a sphere
        elif trial % 5 == 1:
            radii[rng.integers(0, 3)] = radii[rng.integers(0, 3)]  # a spheroid
        p = _points(rng, radii, int(rng.integers(1, 20)))
        (d0, n0), (d1, n1) = _both(p, radii)
        assert _same_bits(d0, d1) and _same_bits(n0, n1), (radii, p)
        checked += len(p)
    # the study's thorax ellipsoid, with the scapula spheres' range of positions
    radii = np.array([0.075, 0.15, 0.1])
    p = rng.normal(scale=0.12, size=(3000, 3))
    (d0, n0), (d1, n1) = _both(p, radii)
    assert _same_bits(d0, d1) and _same_bits(n0, n1)
    assert checked > 2000


@needs_numba
def test_compiled_ellipsoid_distance_edge_cases():
    radii = np.array([0.1, 0.2, 0.15])
    cases = [
        np.zeros((1, 3)),  # the centre, degenerate in the reference (d = -0.0, normal 0/0 = NaN): reproduced
        -np.zeros((1, 3)),
        np.diag(radii),  # on the surface, on each axis
        -np.diag(radii),
        np.diag(radii) * (1 + 1e-15),
        np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.25, 0.0], [1e-300, 0.0, 0.0], [1e5, -1e5, 3.0]]),
        np.array([0.05, 0.1, 0.2]),  # a single point (1-D)
    ]
    for p in cases:
        for iterations in (0, 1, 7, 60, 100):
            (d0, n0), (d1, n1) = _both(p, radii, iterations)
            assert _same_bits(d0, d1) and _same_bits(n0, n1), (p, iterations)
    # non-finite input: the same values and NaN places (a NaN's sign bit is not specified by LLVM)
    for p, r in [(np.array([[np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0], [0.0, -np.inf, 1.0], [0.05, 0.0, 0.0]]), radii),
                 (np.ones((2, 3)) * 0.1, np.array([0.1, np.nan, 0.2])),
                 (np.ones((2, 3)) * 0.1, np.array([0.1, np.inf, 0.2]))]:
        (d0, n0), (d1, n1) = _both(p, r)
        assert d0.shape == d1.shape and n0.shape == n1.shape
        assert np.array_equal(d0, d1, equal_nan=True) and np.array_equal(n0, n1, equal_nan=True), (p, r)
    (d0, n0), (d1, n1) = _both(np.empty((0, 3)), radii)  # no points
    assert d1.shape == (0,) and n1.shape == (0, 3) and _same_bits(d0, d1) and _same_bits(n0, n1)


@needs_numba
def test_ellipsoid_distance_dispatch(monkeypatch):
    radii = np.array([0.1, 0.2, 0.1])
    p = [[0.0, 0.25, 0.0], [0.05, 0.0, 0.0]]  # a list, as the doctest
    fast = st.ellipsoid_distance(p, radii)
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    ref = st.ellipsoid_distance(p, radii)
    assert all(_same_bits(a, b) for a, b in zip(fast, ref))
    assert np.allclose(fast[0], [0.05, -0.05]) and np.allclose(fast[1], [[0, 1, 0], [1, 0, 0]])


@pytest.fixture(scope="module")
def model():
    return build_model(DiagramBuilder())


def _motion(model):
    """A short, coarse raise (7 frames to 150 deg: large steps, contact active near the top), with a missing
    target sample and a target the model does not have."""
    times = np.linspace(0.0, 1.2, 7)
    chain = synthetic_flexion(times, rest_skeleton(model), FlexionSpec(np.radians(150.0), duration=1.0))
    targets = {n: v.copy() for n, v in chain.landmarks.items()}
    targets["EL"][3] = np.nan
    targets["not_a_landmark"] = np.zeros((len(times), 3))
    return times, targets


def _unused(*args, **kwargs):
    raise AssertionError("called on the other path")


def _paths(model, times, targets, fast: bool, monkeypatch, **kwargs):
    with monkeypatch.context() as m:
        m.setattr(feasible, "_FAST", fast)
        m.setattr(kernels, "AVAILABLE", fast and kernels.AVAILABLE)
        if fast:  # each path really is the one named
            m.setattr(feasible, "_residuals", _unused)
        else:
            m.setattr(st, "_ellipsoid_distance_kernel", _unused)
        ik = feasible.SkeletonIK(model, weights=SYNTHETIC_IK_WEIGHTS, contact_spheres=kwargs.pop("spheres", None))
        return feasible.feasible_paths(ik, times, targets, **kwargs)


def _assert_identical(a: feasible.FeasiblePaths, b: feasible.FeasiblePaths):
    assert np.array_equal(a.q, b.q) and _same_bits(a.q, b.q)
    assert a.landmarks.keys() == b.landmarks.keys()
    for n in a.landmarks:
        assert np.array_equal(a.landmarks[n], b.landmarks[n]) and _same_bits(a.landmarks[n], b.landmarks[n]), n
    assert a.residual.keys() == b.residual.keys()
    for n in a.residual:
        assert _same_bits(a.residual[n], b.residual[n]), n
    assert _same_bits(a.ligament_strain, b.ligament_strain)
    assert _same_bits(a.gaps, b.gaps)
    assert a.notes == b.notes


@pytest.mark.parametrize("kwargs", [{}, {"spheres": ("ST",), "continuity": 1e-2}], ids=["all-spheres", "ST-only"])
def test_feasible_paths_fast_equals_reference(model, monkeypatch, kwargs):
    times, targets = _motion(model)
    fast = _paths(model, times, targets, True, monkeypatch, **dict(kwargs))
    ref = _paths(model, times, targets, False, monkeypatch, **dict(kwargs))
    _assert_identical(fast, ref)
    # the motion exercised what it should: the missing sample, the ignored name, the contact penalty
    assert np.isnan(fast.residual["EL"][3]) and np.isfinite(fast.residual["EL"]).sum() == len(times) - 1
    assert any("not_a_landmark" in note for note in fast.notes)
    if not kwargs:
        assert fast.gaps.min() < 0.0


def test_feasible_paths_from_q0_fast_equals_reference(model, monkeypatch):
    times, targets = _motion(model)
    targets = {n: v[3:] for n, v in targets.items()}
    q0 = np.linspace(-0.05, 0.05, feasible.SkeletonIK(model).nq)
    _assert_identical(_paths(model, times[3:], targets, True, monkeypatch, q0=q0),
                      _paths(model, times[3:], targets, False, monkeypatch, q0=q0))
