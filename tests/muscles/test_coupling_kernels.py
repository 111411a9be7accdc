"""The compiled parts of the coupling lines (shoulder_drake.muscles.coupling_kernels) against their numpy
references in shoulder_drake.muscles.coupling: the lumping (_halves and _lump) bit for bit, on random patches
(with empty, single-point and zero-stiffness groups) and on the lines of the skeleton's membranes; the
positive parts and the lines per bone (_positive_part_numpy, _per_body_numpy) to rounding, compared by what
the plant feels of them: each bone's spatial stiffness and known force."""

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


def _per_bone(lines):
    """{bone: (6 x 6 spatial stiffness about the world origin, 6 known generalized force)} of lines."""
    out = {}
    for b in np.unique(lines.body):
        s = lines.body == b
        wrench = np.concatenate([np.cross(lines.p_WP[s], lines.e_W[s]), lines.e_W[s]], axis=1)  # (moment, force)
        k = lines.stiffness[s]
        out[int(b)] = ((k[:, None, None] * wrench[:, :, None] * wrench[:, None, :]).sum(axis=0),
                       ((k * (lines.e_W[s] * lines.v_WP[s]).sum(axis=1))[:, None] * wrench).sum(axis=0))
    return out


def _assert_same_per_bone(a, b, rtol):
    A, B = _per_bone(a), _per_bone(b)
    assert A.keys() == B.keys()
    for bone in A:
        (Ka, fa), (Kb, fb) = A[bone], B[bone]
        assert np.abs(Ka - Kb).max() <= rtol * np.abs(Ka).max(), bone
        assert np.abs(fa - fb).max() <= rtol * max(np.abs(fa).max(), 1e-300), bone


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_lines_per_bone_carry_the_references_stiffness(seed):
    rng = np.random.default_rng(seed)
    n = 80
    body = rng.integers(1, 6, size=n)
    p = rng.normal(scale=0.05, size=(n, 3))
    v = rng.normal(scale=0.1, size=(n, 3))
    A = rng.normal(size=(n, 3, 3)) * 10.0 ** rng.uniform(2, 5, size=(n, 1, 1))
    K = A @ A.transpose(0, 2, 1)
    K[rng.integers(0, n, size=5)] = 0.0  # blocks without stiffness are left out
    reference = coupling._per_body_numpy(body, p, v, K)
    compiled = coupling._per_body(body, p, v, K)
    assert len(compiled) == len(reference) == 6 * len(np.unique(body))
    np.testing.assert_array_equal(compiled.body, reference.body)
    for name in ("p_WP", "e_W", "stiffness", "v_WP"):  # distinct modes: the same lines
        np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name), rtol=1e-9, atol=1e-12)
    _assert_same_per_bone(compiled, reference, 1e-12)


def test_the_compiled_lines_per_bone_of_rank_deficient_bones():
    """One block per bone (rank 3) and single directions (rank 1): fewer lines, the same stiffness."""
    rng = np.random.default_rng(7)
    e = rng.normal(size=(6, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    K = 1e4 * e[:, :, None] * e[:, None, :]
    K[:2] = 1e4 * np.eye(3)
    body = np.array([1, 2, 3, 3, 3, 3])
    p, v = rng.normal(scale=0.05, size=(6, 3)), rng.normal(scale=0.1, size=(6, 3))
    reference = coupling._per_body_numpy(body, p, v, K)
    compiled = coupling._per_body(body, p, v, K)
    assert len(compiled) == len(reference)
    _assert_same_per_bone(compiled, reference, 1e-9)
    assert len(coupling._per_body(body, p, v, np.zeros_like(K))) == 0


def test_the_compiled_positive_part_is_the_references():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(200, 3, 3))
    K = 1e3 * (A + A.transpose(0, 2, 1))  # indefinite: the negative and tiny modes are dropped
    reference = coupling._positive_part_numpy(K, 1e-3, 1e-4)
    compiled = coupling._positive_part(K, 1e-3, 1e-4)
    assert np.abs(compiled - reference).max() <= 1e-13 * np.abs(reference).max()
    assert np.all(np.linalg.eigvalsh(compiled) >= -1e-9 * np.abs(reference).max())


def test_the_skeletons_lines_per_bone_carry_the_references_stiffness(monkeypatch):
    skeleton = build_skeleton(DiagramBuilder())
    muscles = assemble_muscles(skeleton, resolution=(3, 5))
    model = muscles.membranes
    poses = body_poses(skeleton.plant)
    R, p = muscles.surface_poses(poses)
    x = rest_state(model).x.copy()
    x[model.attached] = muscles.attached_positions(poses)
    v = np.random.default_rng(4).normal(scale=0.01, size=x.shape)
    a = np.linspace(0.0, 0.8, model.n_segments)
    cm = coupling.CouplingModel(model, muscles.attached_body, muscles.surface_body,
                                skip_bodies=(int(skeleton.plant.GetBodyByName("thorax").index()),), per_body=True)
    compiled = cm.lines(x, v, a, 1e-3, surfaces=(R, p))
    monkeypatch.setattr(coupling, "_per_body", coupling._per_body_numpy)
    monkeypatch.setattr(coupling, "_positive_part", coupling._positive_part_numpy)
    reference = cm.lines(x, v, a, 1e-3, surfaces=(R, p))
    assert len(compiled) == len(reference) > 0
    _assert_same_per_bone(compiled, reference, 1e-10)
