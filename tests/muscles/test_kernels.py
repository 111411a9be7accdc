"""The compiled element kernel equals the numpy reference (to 1e-12 relative), on random elements and on a
settled default membrane, with and without fibre lines and stiffness."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial.transform import Rotation

from shoulder_drake.muscles import kernels
from shoulder_drake.muscles.assembly import assemble_muscles, body_poses
from shoulder_drake.muscles.blemker import Blemker2005
from shoulder_drake.muscles.element_forces import Workspace, evaluate
from shoulder_drake.muscles.elements import make_elements
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.skeleton.model import build_model

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed (or SHOULDER_DRAKE_NUMBA=0)")

FIELDS = ("force_soa", "force_passive", "force_active", "stiffness_soa", "axial", "axial_dir", "stretch")


def _assert_same(ev_c, ev_n, rtol=1e-12):
    """Every array within ``rtol`` of its largest value (forces: of the largest element force, since the
    passive part may be a near-cancellation of fibre and matrix forces, exact only to their rounding)."""
    force_scale = max(np.abs(ev_n.force_soa).max(), np.abs(ev_n.force_active).max())
    for name in FIELDS:
        c, n = getattr(ev_c, name), getattr(ev_n, name)
        if n is None:
            assert c is None, name
            continue
        scale = max(np.abs(n).max(), force_scale if name.startswith("force") else 0.0, 1e-300)
        np.testing.assert_allclose(c, n, rtol=0, atol=rtol * scale, err_msg=name)


def _random_membrane(seed, lines):
    """A lofted strip with random per-element λ_ofl (both sides of λ* = 1.4), deformed by a random affine map."""
    rng = np.random.default_rng(seed)
    mesh = loft_segment([[0, 0, 0], [0, 0, 0.03]], [[0.1, 0, 0], [0.1, 0.01, 0.03]], 4, 9)
    E = len(mesh.triangles)
    law = Blemker2005.of(lambda_ofl=rng.choice([1.05, 2.0, 1.2], size=E), sigma_max=rng.uniform(3e5, 7e5, E))
    kw = dict(line=mesh.element_line, line_length0=mesh.element_edge_length) if lines else {}
    el = make_elements(mesh.nodes, mesh.triangles, mesh.fibre_2d, thickness=rng.uniform(0.005, 0.02, E),
                       fibre_law=law, segment=rng.integers(0, 2, E), n_segments=2, **kw)
    A = np.diag([rng.uniform(0.8, 1.9), 1.0, 1.0]) + 0.08 * rng.normal(size=(3, 3))
    x = mesh.nodes @ (Rotation.random(random_state=seed).as_matrix() @ A).T + rng.normal(scale=1e-3, size=mesh.nodes.shape)
    return el, x, rng.uniform(0, 1, 2)


@pytest.mark.parametrize("lines", [False, True], ids=["elements", "fibre-lines"])
@pytest.mark.parametrize("stiffness", [None, "psd"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_kernel_equals_numpy_on_random_elements(seed, stiffness, lines):
    el, x, a = _random_membrane(seed, lines)
    kw = dict(stiffness=stiffness, energy=False, axial_extra=0.3)
    _assert_same(evaluate(el, x, a, compiled=True, **kw), evaluate(el, x, a, compiled=False, **kw))


def test_compiled_kernel_equals_numpy_on_the_settled_default_membranes():
    """All 19 segments at the test mesh, settled passive at rest, then activated: the step's own call."""
    model = build_model(DiagramBuilder())
    muscles = assemble_muscles(model, resolution=(3, 5))
    state = muscles.initial_state(body_poses(model.plant, np.zeros(model.plant.num_positions())), h=1e-3)
    el = muscles.membranes.elements
    a = np.full(muscles.membranes.n_segments, 0.3)
    kw = dict(stiffness="psd", energy=False, axial_extra=1.0)
    ev_c = evaluate(el, state.x, a, compiled=True, workspace=Workspace(el.n_elements), **kw)
    _assert_same(ev_c, evaluate(el, state.x, a, compiled=False, **kw))
    assert np.abs(ev_c.force_active).max() > 1e-3  # the membranes are under load: a real comparison


def test_the_membrane_step_with_the_compiled_kernel_follows_the_numpy_one():
    """``MembraneSettings(kernel="numba")``: 30 implicit steps of all 19 segments, activated from rest, end where
    the numpy steps end, to rounding (the step's forces, stiffness and band assembly in one compiled pass)."""
    from shoulder_drake.muscles.integrator import step
    from shoulder_drake.muscles.settings import MembraneSettings

    model = build_model(DiagramBuilder())
    poses = body_poses(model.plant, np.zeros(model.plant.num_positions()))
    states = {}
    for kernel in ("numpy", "numba"):
        muscles = assemble_muscles(model, resolution=(3, 5), settings=MembraneSettings(kernel=kernel))
        m = muscles.membranes
        assert m.elements.compiled == (kernel == "numba")
        st = muscles.initial_state(poses, h=1e-3)
        R, p = muscles.surface_poses(poses)
        x_att = st.x[m.attached]
        a = np.full(m.n_segments, 0.5)
        for _ in range(30):
            st = step(m, st, x_att, np.zeros_like(x_att), R, p, a)
        states[kernel] = st
    v_scale = np.abs(states["numpy"].v).max()
    assert v_scale > 1e-3  # the membranes move: contracting onto their wraps
    np.testing.assert_allclose(states["numba"].v, states["numpy"].v, rtol=0, atol=1e-9 * v_scale)
    np.testing.assert_allclose(states["numba"].x, states["numpy"].x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("lines", [False, True], ids=["elements", "fibre-lines"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_fibre_and_line_stretch_are_numpys_bit_for_bit(seed, lines):
    from shoulder_drake.muscles import elements

    el, x, _ = _random_membrane(seed, lines)
    assert np.array_equal(elements.fibre_stretch(el, x), elements.fibre_stretch_numpy(el, x))
    assert np.array_equal(elements.line_stretch(el, x), elements.line_stretch_numpy(el, x))
    one = elements.subset_elements(el, np.array([3]))  # a single element, as the kernels' smallest call
    assert np.array_equal(elements.fibre_stretch(one, x), elements.fibre_stretch_numpy(one, x))
    assert np.array_equal(elements.line_stretch(one, x), elements.line_stretch_numpy(one, x))


def test_the_compiled_line_stretch_of_the_default_membranes_is_numpys_bit_for_bit():
    """All 19 segments at the default mesh, at rest and perturbed: the arrays the step and the loads use."""
    from shoulder_drake.muscles import elements, loads
    from shoulder_drake.muscles.membranes import rest_state

    model = build_model(DiagramBuilder())
    muscles = assemble_muscles(model)
    el = muscles.membranes.elements
    x0 = rest_state(muscles.membranes).x
    rng = np.random.default_rng(11)
    for scale in (0.0, 1e-3, 1e-2):
        x = x0 + rng.normal(scale=scale, size=x0.shape)
        assert np.array_equal(elements.line_stretch(el, x), elements.line_stretch_numpy(el, x))
        assert np.array_equal(elements.fibre_stretch(el, x), elements.fibre_stretch_numpy(el, x))
        for a, b in zip(loads._fibre_stretches(el, x), loads._fibre_stretches_numpy(el, x)):  # the loads' pass
            assert a.shape == b.shape and np.array_equal(a, b)
