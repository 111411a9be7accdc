"""The compiled drape (:func:`shoulder_drake.muscles.drape.drape_compiled`, used by ``mesh_segments``) gives the
meshes of the numpy reference (:func:`shoulder_drake.muscles.drape.drape`) bit for bit: on the shoulder model's
19 segments, and on synthetic cases reaching every branch of the projection (sphere, cylinder and its ends,
ellipsoid near and deep, a node at a surface's centre, overlapping surfaces, posed surfaces, via rows, the
iteration limit)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.muscles import kernels
from shoulder_drake.muscles.assembly import mesh_segments
from shoulder_drake.muscles.drape import drape, drape_compiled
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.muscles.wrap import WrapSet, WrapSurface
from shoulder_drake.skeleton.model import build_model

SURF = WrapSet.from_surfaces([
    WrapSurface("sphere", (0.03,), "ball"),
    WrapSurface("cylinder", (0.025, 0.05), "drum"),
    WrapSurface("ellipsoid", (0.04, 0.03, 0.035), "egg"),
    WrapSurface("cylinder", (0.02, 0.004), "short drum"),
])
I4 = np.stack([np.eye(3)] * 4)
ORIGINS = np.zeros((4, 3))


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


R_POSED = np.stack([_rotation([1, 2, 3], 0.7), _rotation([0, 1, 0], -0.4), _rotation([3, -1, 2], 1.1),
                    _rotation([1, 0, 0], 0.3)])
P_POSED = np.array([[0.003, -0.002, 0.001], [0.0, 0.004, -0.003], [-0.002, 0.001, 0.002], [0.001, 0.0, 0.0]])


@pytest.fixture(scope="module")
def model():
    return build_model(DiagramBuilder())


def _assert_specs_identical(a, b):
    assert [s.name for s in a] == [s.name for s in b]
    for sa, sb in zip(a, b):
        assert sa.thickness == sb.thickness, sa.name
        assert sa.wrap_surfaces == sb.wrap_surfaces, sa.name
        assert np.array_equal(sa.element_thickness, sb.element_thickness), sa.name
        for f in dataclasses.fields(sa.mesh):
            va, vb = getattr(sa.mesh, f.name), getattr(sb.mesh, f.name)
            assert (va is None) == (vb is None), (sa.name, f.name)
            if va is not None:
                assert va.dtype == vb.dtype and np.array_equal(va, vb), (sa.name, f.name)


@pytest.mark.parametrize("resolution", [(3, 5), (5, 9)])
def test_mesh_segments_compiled_drape_is_bit_identical(model, resolution):
    fast = mesh_segments(model, resolution=resolution)
    reference = mesh_segments(model, resolution=resolution, compiled_drape=False)
    assert len(fast) == 19
    _assert_specs_identical(fast, reference)


def _lines(a, b, n_across, n_along, via=None):
    """Straight lofted nodes (n_along, n_across, 3) from line a to line b (each (2, 3)), optionally through
    ``via`` at the middle row, and the held rows."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w = np.linspace(0.0, 1.0, n_across)[:, None]
    A, B = (1 - w) * a[0] + w * a[1], (1 - w) * b[0] + w * b[1]
    t = (np.arange(n_along) / (n_along - 1))[:, None, None]
    P = (1.0 - t) * A[None] + t * B[None]
    fixed = np.zeros(n_along, dtype=bool)
    fixed[[0, -1]] = True
    if via is not None:
        v = np.asarray(via, dtype=float)
        P[n_along // 2] = (1 - w) * v[0] + w * v[1]
        fixed[n_along // 2] = True
    return P, fixed


CASES = {
    # a node exactly at the sphere's centre (the middle row of a line through it), the others deep and near
    "sphere through centre": (_lines([[-0.1, 0, -0.01], [-0.1, 0, 0.01]], [[0.1, 0, -0.01], [0.1, 0, 0.01]], 3, 21),
                              [0], False),
    "cylinder, ends beyond": (_lines([[-0.1, 0.01, -0.06], [-0.1, 0.01, 0.06]], [[0.1, 0.01, -0.06], [0.1, 0.01, 0.06]],
                                     5, 17), [1], False),
    "ellipsoid near": (_lines([[-0.1, 0.025, -0.01], [-0.1, 0.025, 0.01]], [[0.1, 0.02, -0.01], [0.1, 0.03, 0.01]],
                              4, 25), [2], False),
    "ellipsoid deep": (_lines([[-0.1, 0.0, -0.005], [-0.1, 0.001, 0.005]], [[0.1, 0.002, -0.005], [0.1, 0.0, 0.005]],
                              3, 15), [2], False),
    "overlapping": (_lines([[-0.1, 0.015, -0.02], [-0.1, 0.015, 0.02]], [[0.1, 0.02, -0.02], [0.1, 0.01, 0.02]],
                           4, 19), [2, 0, 1], False),
    "posed, overlapping, via row": (_lines([[-0.1, 0.02, -0.01], [-0.1, 0.02, 0.01]], [[0.1, 0.02, -0.01],
                                           [0.1, 0.02, 0.01]], 3, 17, via=[[0.0, 0.05, -0.01], [0.0, 0.05, 0.01]]),
                                    [0, 2], True),
    "posed short cylinder and sphere": (_lines([[-0.1, 0.005, -0.008], [-0.1, 0.005, 0.008]],
                                               [[0.1, 0.005, -0.008], [0.1, 0.005, 0.008]], 5, 23), [3, 0], True),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("max_iter", [10000, 7])
def test_drape_compiled_matches_drape(case, max_iter):
    (P, fixed), ids, posed = CASES[case]
    R, p = (R_POSED, P_POSED) if posed else (I4, ORIGINS)
    ref = drape(P, fixed, SURF, ids, R, p, max_iter=max_iter)
    fast = drape_compiled(P, fixed, SURF, ids, R, p, max_iter=max_iter)
    assert not np.array_equal(ref, P)  # it did drape
    assert fast.dtype == ref.dtype and fast.shape == ref.shape
    assert np.array_equal(fast, ref)
    assert np.array_equal(P, CASES[case][0][0])  # the input is not modified


def test_loft_segment_compiled_drape_and_checks():
    origin = np.array([[-0.1, 0.02, -0.01], [-0.1, 0.02, 0.0], [-0.1, 0.02, 0.01]])
    insertion = np.array([[0.1, 0.02, -0.008], [0.1, 0.02, 0.008]])
    kw = dict(surfaces=SURF, surface_ids=[0, 2], R_WS=I4, p_WS=ORIGINS, tendon_length=0.015)
    a = loft_segment(origin, insertion, 4, 15, **kw)
    b = loft_segment(origin, insertion, 4, 15, compiled_drape=True, **kw)
    for f in dataclasses.fields(a):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
    P, fixed = _lines(origin[[0, -1]], insertion, 3, 9)
    with pytest.raises(ValueError, match="clearance"):
        drape_compiled(P, fixed, SURF, [0], I4, ORIGINS, clearance=-1.0)
    with pytest.raises(ValueError, match="one pose per surface"):
        drape_compiled(P, fixed, SURF, [0], I4[:2], ORIGINS[:2])
    with pytest.raises(ValueError, match="out of range"):
        drape_compiled(P, fixed, SURF, [4], I4, ORIGINS)
    assert np.array_equal(drape_compiled(P, fixed, SURF, [], I4, ORIGINS), P)


def test_compiled_path_is_in_use():
    # the comparisons above compare two different implementations only where numba is available
    if not kernels.AVAILABLE:
        pytest.skip("numba unavailable or disabled: drape_compiled falls back to drape")
    from shoulder_drake.muscles import drape as drape_module

    assert hasattr(drape_module._drape_kernel, "signatures")
