"""Wrap surfaces: depths and normals by hand, penalty stiffness by finite differences,
projection out of the surfaces."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from shoulder_drake.muscles.wrap import (
    WRAP_STIFFNESS,
    WrapSet,
    WrapSurface,
    penalty,
    penetration,
    project_outside,
)

SURFACES = WrapSet.from_surfaces([
    WrapSurface("sphere", (0.03,), "s"),
    WrapSurface("cylinder", (0.02, 0.05), "c"),
    WrapSurface("ellipsoid", (0.03, 0.05, 0.04), "e"),
])


def _poses(seed=2):
    R = Rotation.random(3, random_state=seed).as_matrix()
    p = np.random.default_rng(seed).normal(scale=0.1, size=(3, 3))
    return R, p


def _points_inside(seed, frac=(0.9, 0.99), n_per=20):
    """Points inside each surface near its boundary (world), with their surface index."""
    rng = np.random.default_rng(seed)
    R, p = _poses()
    surf = np.repeat(np.arange(3), n_per)
    dirs = rng.normal(size=(len(surf), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    loc = dirs * SURFACES.radii[surf] * rng.uniform(*frac, size=(len(surf), 1))
    cyl = surf == 1
    loc[cyl] = np.column_stack([dirs[cyl, :2] / np.linalg.norm(dirs[cyl, :2], axis=1, keepdims=True)
                                * 0.02 * rng.uniform(*frac, size=(cyl.sum(), 1)),
                                rng.uniform(-0.045, 0.045, cyl.sum())])
    pts = np.einsum("pij,pj->pi", R[surf], loc) + p[surf]
    return pts, surf, R, p


def test_depth_and_normal_by_hand():
    I = np.stack([np.eye(3)] * 3)
    O = np.zeros((3, 3))
    pts = np.array([
        [0.0, 0.025, 0.0],    # sphere r 0.03: depth 0.005, n = +y
        [0.0, 0.0, -0.035],   # sphere: depth 0.03 - 0.035 = -0.005 (outside), n = -z
        [0.015, 0.0, 0.04],   # cylinder r 0.02: depth 0.005 radial, n = +x, |z| 0.04 <= 0.05
        [0.015, 0.0, 0.06],   # beyond the cylinder's half-length: no contact
        [0.027, 0.0, 0.0],    # ellipsoid a 0.03 on its x axis: s = 0.9, |grad s| = 1/a -> 0.003 exact
        [0.0, 0.0, -0.036],   # ellipsoid c 0.04 on -z: s = 0.9, depth 0.004, n = -z
    ])
    surf = np.array([0, 0, 1, 1, 2, 2])
    d, n = penetration(pts, surf, SURFACES, I, O)
    np.testing.assert_allclose(d[[0, 1, 2, 4, 5]], [0.005, -0.005, 0.005, 0.003, 0.004], atol=1e-15)
    assert d[3] == -np.inf
    np.testing.assert_allclose(n[[0, 1, 2, 4, 5]], [[0, 1, 0], [0, 0, -1], [1, 0, 0], [1, 0, 0], [0, 0, -1]],
                               atol=1e-15)
    c = penalty(pts, surf, SURFACES, I, O)
    np.testing.assert_allclose(c.force[0], [0, WRAP_STIFFNESS * 0.005, 0], atol=1e-10)
    assert np.all(c.force[[1, 3]] == 0.0) and np.all(c.stiffness[[1, 3]] == 0.0)


def test_world_pose_is_applied():
    R = Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix()[None]  # S's x axis = world y
    p = np.array([[1.0, 2.0, 3.0]])
    ws = WrapSet.from_surfaces([WrapSurface("ellipsoid", (0.03, 0.05, 0.04))])
    d, n = penetration(np.array([[1.0, 2.027, 3.0]]), np.array([0]), ws, R, p)
    assert d[0] == pytest.approx(0.003, abs=1e-14)
    np.testing.assert_allclose(n[0], [0, 1, 0], atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1])
def test_penalty_stiffness_matches_finite_differences(seed):
    pts, surf, R, p = _points_inside(seed)
    c = penalty(pts, surf, SURFACES, R, p)
    assert np.all(c.depth > 0)
    h = 1e-8
    K_fd = np.zeros_like(c.stiffness)
    for d in range(3):
        e = np.zeros(3)
        e[d] = h
        fp = penalty(pts + e, surf, SURFACES, R, p, stiffness=None).force
        fm = penalty(pts - e, surf, SURFACES, R, p, stiffness=None).force
        K_fd[:, :, d] = -(fp - fm) / (2 * h)
    err = np.abs(K_fd - c.stiffness).max(axis=(1, 2)) / np.abs(c.stiffness).max(axis=(1, 2))
    assert err.max() < 1e-5
    # The force is k * depth * n.
    np.testing.assert_allclose(c.force, WRAP_STIFFNESS * c.depth[:, None] * c.normal, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c.normal, axis=1), 1.0, rtol=1e-12)


def test_psd_stiffness_is_k_n_nT():
    pts, surf, R, p = _points_inside(3)
    c = penalty(pts, surf, SURFACES, R, p, stiffness="psd")
    expected = WRAP_STIFFNESS * c.normal[:, :, None] * c.normal[:, None, :]
    np.testing.assert_allclose(c.stiffness, expected, atol=1e-9)
    # symmetric PSD; the exact one differs only by the curvature term (relative size ~ depth/r)
    ex = penalty(pts, surf, SURFACES, R, p, stiffness="exact").stiffness
    assert np.abs(ex - c.stiffness).max() < 0.2 * WRAP_STIFFNESS


def test_normals_point_outward():
    pts, surf, R, p = _points_inside(4)
    d, n = penetration(pts, surf, SURFACES, R, p)
    d2, _ = penetration(pts + 1e-4 * n, surf, SURFACES, R, p)
    assert np.all(d2 < d)


@pytest.mark.parametrize("clearance", [0.0, 1e-4])
def test_projection_leaves_no_point_inside(clearance):
    pts, surf, R, p = _points_inside(5, frac=(0.05, 0.99), n_per=200)
    q = project_outside(pts, surf, SURFACES, R, p, clearance)
    d, _ = penetration(q, surf, SURFACES, R, p)
    assert np.all(d <= 1e-15)
    if clearance:
        assert np.all(d < -0.5 * clearance)
    # sphere and cylinder: exact distance -> exactly the clearance
    sc = surf < 2
    np.testing.assert_allclose(d[sc], -clearance, atol=1e-15)
    # points outside stay where they are
    out = pts + 0.2
    np.testing.assert_array_equal(project_outside(out, surf, SURFACES, R, p, clearance), out)


def test_bad_input():
    with pytest.raises(ValueError, match="kind"):
        WrapSurface("torus", (1.0,), "t")
    with pytest.raises(ValueError, match="dims"):
        WrapSurface("cylinder", (0.01,), "c")
    with pytest.raises(ValueError, match="one pose per surface"):
        penetration(np.zeros((1, 3)), np.array([0]), SURFACES, np.eye(3)[None], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="stiffness"):
        penalty(np.zeros((1, 3)), np.array([0]), SURFACES, np.stack([np.eye(3)] * 3), np.zeros((3, 3)),
                stiffness="full")


def test_fast_path_matches_penetration():
    from shoulder_drake.muscles.wrap import depth_normal
    pts, surf, R, p = _points_inside(6, frac=(0.3, 1.3), n_per=50)
    pts[::7] += 0.2  # some far outside, and (cylinder) beyond the ends
    d_ref, n_ref = penetration(pts, surf, SURFACES, R, p)
    d, n = depth_normal(pts, surf, SURFACES, R, p)
    np.testing.assert_array_equal(np.isfinite(d), np.isfinite(d_ref))
    fin = np.isfinite(d_ref)
    np.testing.assert_allclose(d[fin], d_ref[fin], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(n, n_ref, rtol=1e-12, atol=1e-14)


def _random_pairs(seed, n_per=200):
    """Random spheres, ellipsoids and cylinders in random poses, and points against them: inside,
    near the surface, outside, beyond cylinder ends, on a cylinder's axis, exactly at a surface's
    origin, and a few non-finite ones."""
    rng = np.random.default_rng(seed)
    surfaces = WrapSet.from_surfaces(
        [WrapSurface("sphere", (rng.uniform(0.005, 0.05),)) for _ in range(2)]
        + [WrapSurface("ellipsoid", tuple(rng.uniform(0.005, 0.05, 3))) for _ in range(3)]
        + [WrapSurface("cylinder", tuple(rng.uniform(0.005, 0.05, 2))) for _ in range(3)])
    S = len(surfaces)
    R = Rotation.random(S, random_state=seed).as_matrix()
    p = rng.normal(scale=0.1, size=(S, 3))
    surf = rng.integers(0, S, S * n_per)
    dirs = rng.normal(size=(len(surf), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # radial scale from deep inside to well outside; cylinders: |z_S| up to twice the half-length
    loc = dirs * surfaces.radii[surf] * rng.uniform(0.0, 2.0, size=(len(surf), 1))
    cyl = surfaces.kind[surf] == 1
    loc[cyl, 2] = surfaces.radii[surf[cyl], 2] * rng.uniform(-2.0, 2.0, cyl.sum())
    loc[::11] *= 1.0 + 1e-12  # some next to the surface
    loc[cyl & (np.arange(len(surf)) % 5 == 0), :2] = 0.0  # on a cylinder's axis
    pts = np.einsum("pij,pj->pi", R[surf], loc) + p[surf]
    pts[::13] = p[surf[::13]]  # exactly at the surface's origin: s = 0
    pts[7] = np.nan
    pts[8, 1] = np.inf
    return pts, surf, surfaces, R, p


def _assert_bit_equal(a, b):
    assert a.shape == b.shape and a.dtype == b.dtype
    nan = np.isnan(a)
    np.testing.assert_array_equal(nan, np.isnan(b))
    # bits, not values: signed zeros must match too
    np.testing.assert_array_equal(a[~nan].view(np.uint64), b[~nan].view(np.uint64))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_depth_normal_is_bit_identical_to_numpy(seed, monkeypatch):
    from shoulder_drake.muscles import kernels, wrap
    pts, surf, surfaces, R, p = _random_pairs(seed)
    with np.errstate(invalid="ignore"):  # the NaN / inf points
        d_np, n_np = wrap._depth_normal_numpy(pts, surf, surfaces, R, p)
    # the cases asked for are present
    assert np.any(d_np > 0) and np.any(d_np < 0) and np.any(d_np == -np.inf)
    assert np.any(d_np == 1.0 / 1e-12) and np.any(np.isnan(d_np))  # origin: zero gradient
    d_c, n_c = wrap._depth_normal_kernel(pts, surf, surfaces.kind, surfaces.radii, R, p)
    _assert_bit_equal(d_c, d_np)
    _assert_bit_equal(n_c, n_np)
    # depth_normal dispatches on kernels.AVAILABLE; either way the same bits
    for available in (True, False):
        monkeypatch.setattr(kernels, "AVAILABLE", available)
        with np.errstate(invalid="ignore"):
            d, n = wrap.depth_normal(pts, surf, surfaces, R, p)
        _assert_bit_equal(d, d_np)
        _assert_bit_equal(n, n_np)
    # no pairs
    d0, n0 = wrap._depth_normal_kernel(pts[:0], surf[:0], surfaces.kind, surfaces.radii, R, p)
    assert d0.shape == (0,) and n0.shape == (0, 3)


def test_membrane_steps_with_compiled_and_numpy_depth_normal_are_bit_identical(monkeypatch):
    from shoulder_drake.muscles import wrap
    from shoulder_drake.muscles.integrator import step
    from shoulder_drake.muscles.membranes import SegmentSpec, build_model, rest_state
    from shoulder_drake.muscles.mesh import loft_segment
    surf = WrapSet.from_surfaces([WrapSurface("ellipsoid", (0.05, 0.035, 0.04), "egg"),
                                  WrapSurface("cylinder", (0.03, 0.05), "drum")])
    R = np.stack([Rotation.from_rotvec([0.2, 0.1, 0.3]).as_matrix(),
                  Rotation.from_rotvec([0.0, 0.3, 0.0]).as_matrix()])
    p = np.array([[0.01, 0.0, 0.0], [0.0, 0.2, 0.0]])
    specs = []
    for k, (y0, sid) in enumerate([(0.03, 0), (0.22, 1)]):
        mesh = loft_segment([[-0.1, y0, -0.01], [-0.1, y0 - 0.005, 0.01]],
                            [[0.09, y0, -0.008], [0.1, y0 + 0.004, 0.012]], 4, 16,
                            surfaces=surf, surface_ids=[sid], R_WS=R, p_WS=p)
        specs.append(SegmentSpec(f"seg{k}", mesh, thickness=0.004, wrap_surfaces=(sid,)))
    model = build_model(specs, surf)
    a = np.array([1.0, 0.6])

    def run():
        st = rest_state(model)
        xa = st.x[model.attached]
        for _ in range(40):
            st = step(model, st, xa, np.zeros_like(xa), R, p, a, h=1e-3)
        return st

    compiled = run()
    monkeypatch.setattr(wrap, "_depth_normal_kernel",
                        lambda x, s, kind, radii, R_WS, p_WS: wrap._depth_normal_numpy(x, s, surf, R_WS, p_WS))
    reference = run()
    depth, _ = wrap._depth_normal_numpy(compiled.x[model.pair_node], model.pair_surface, surf, R, p)
    assert np.any(depth > 0)  # in contact
    _assert_bit_equal(compiled.x, reference.x)
    _assert_bit_equal(compiled.v, reference.v)
