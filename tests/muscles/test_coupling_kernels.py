"""The compiled lumping of the coupling lines (shoulder_drake.muscles.coupling_kernels) against its numpy
reference (shoulder_drake.muscles.coupling._halves and _lump): bit for bit, on random patches (with
single-point and zero-stiffness groups) and on the lines of the skeleton's membranes."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.muscles import coupling, coupling_kernels, kernels
from shoulder_drake.muscles.assembly import assemble_muscles, body_poses
from shoulder_drake.muscles.membranes import rest_state
from shoulder_drake.skeleton.model import build_model as build_skeleton

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba absent or disabled: nothing compiled to compare")


def _reference(group, G, points, velocities, blocks):
    first, new = coupling._halves(group, G, points, blocks)
    centroid, velocity, K = coupling._lump(new, len(first), points, velocities, blocks)
    return first, centroid, velocity, K


def _assert_same(a, b):
    for u, v in zip(a, b):
        assert u.shape == v.shape and u.dtype == v.dtype
        assert np.array_equal(u, v), "the compiled lumping differs from numpy's"


def _random_patches(rng, n, G):
    group = np.sort(rng.integers(0, G, size=n))
    group = np.unique(group, return_inverse=True)[1].ravel()  # every group present, numbered 0..G'-1
    points = rng.normal(scale=0.02, size=(n, 3)) + rng.normal(size=(group.max() + 1, 3))[group]
    velocities = rng.normal(scale=0.1, size=(n, 3))
    A = rng.normal(size=(n, 3, 3))
    blocks = 1e3 * (A @ A.transpose(0, 2, 1))  # PSD
    return group, group.max() + 1, points, velocities, blocks


@pytest.mark.parametrize("seed", range(5))
def test_the_compiled_lumping_is_bit_identical_on_random_patches(seed):
    rng = np.random.default_rng(seed)
    group, G, points, velocities, blocks = _random_patches(rng, 400, 60)
    # a group of zero blocks (the plain mean) and an indefinite block (negative trace: weight 0)
    blocks[group == 3] = 0.0
    blocks[np.flatnonzero(group == 5)[0]] *= -1.0
    _assert_same(coupling_kernels.halve_and_lump(group, G, points, velocities, blocks),
                 _reference(group, G, points, velocities, blocks))


def test_the_compiled_lumping_of_single_point_groups_keeps_each_point():
    rng = np.random.default_rng(11)
    group = np.arange(7)
    points, velocities = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    blocks = np.repeat(np.eye(3)[None], 7, axis=0)
    first, centroid, velocity, K = coupling_kernels.halve_and_lump(group, 7, points, velocities, blocks)
    _assert_same((first, centroid, velocity, K), _reference(group, 7, points, velocities, blocks))
    assert np.array_equal(first, np.arange(7)) and np.allclose(centroid, points, rtol=1e-15, atol=0.0)


def test_the_lines_of_the_skeletons_membranes_are_the_same_with_the_compiled_lumping(monkeypatch):
    skeleton = build_skeleton(DiagramBuilder())
    muscles = assemble_muscles(skeleton, resolution=(3, 5))
    model = muscles.membranes
    poses = body_poses(skeleton.plant)
    R, p = muscles.surface_poses(poses)
    state = rest_state(model)
    x = state.x.copy()
    x[model.attached] = muscles.attached_positions(poses)
    rng = np.random.default_rng(3)
    v = rng.normal(scale=0.01, size=x.shape)
    a = np.linspace(0.0, 0.8, model.n_segments)
    cm = coupling.CouplingModel(model, muscles.attached_body, muscles.surface_body,
                                skip_bodies=(int(skeleton.plant.GetBodyByName("thorax").index()),), per_body=True)
    compiled = cm.lines(x, v, a, 1e-3, surfaces=(R, p))
    monkeypatch.setattr(coupling_kernels, "halve_and_lump", _reference)  # only the lumping on numpy
    reference = cm.lines(x, v, a, 1e-3, surfaces=(R, p))
    assert len(compiled) > 0
    for name in ("body", "p_WP", "e_W", "stiffness", "v_WP"):
        assert np.array_equal(getattr(compiled, name), getattr(reference, name)), name
