"""membrane_loads (its per-step fast path) against the plain computation it replaced
(shoulder_drake.muscles.loads._membrane_loads_reference): every field equal to rounding, on membranes pressed
onto moving wrap surfaces, with and without fibre lines, on both element kernels, through changing contact sets."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from shoulder_drake.muscles.integrator import step
from shoulder_drake.muscles.loads import (
    MembraneLoads,
    _active_node_force_reference,
    _contact_active_force,
    _fibre_stretches,
    _membrane_loads_reference,
    _static,
    membrane_loads,
)
from shoulder_drake.muscles.membranes import SegmentSpec, build_model, rest_state
from shoulder_drake.muscles.settings import MembraneSettings

from membrane_patch import NO_POSE, NO_SURF, THICK, strip_mesh, three_strips

REL = 1e-12  # relative to the largest entry of each array


def assert_loads_equal(new: MembraneLoads, ref: MembraneLoads) -> None:
    for f in fields(MembraneLoads):
        a, b = getattr(new, f.name), getattr(ref, f.name)
        if b is None:
            assert a is None, f.name
            continue
        assert a.shape == b.shape and a.dtype == b.dtype, f.name
        if b.dtype.kind in "biu":
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            scale = np.abs(b).max(initial=0.0)
            assert np.all(np.isfinite(a)), f.name
            assert np.abs(a - b).max(initial=0.0) <= REL * scale, f.name


def _model(settings: MembraneSettings):
    """Three segments, each draped over its own surface (sphere, tilted ellipsoid, cylinder)."""
    specs, surf, R, p = three_strips()
    return build_model(specs, surf, settings=settings), R, p


SETTINGS = {
    "default": MembraneSettings(),
    "no_lines": MembraneSettings(fibre_lines=False),
    "numpy_kernel": MembraneSettings(kernel="numpy"),
    "undamped": MembraneSettings(alpha=0.0, beta=0.0, contact_dissipation_time=0.0),
}


@pytest.mark.parametrize("name", list(SETTINGS))
def test_membrane_loads_equal_the_reference_through_changing_contacts(name):
    model, R, p = _model(SETTINGS[name])
    assert (model.elements.line is not None) == (name != "no_lines")
    rng = np.random.default_rng(7)
    a = np.array([0.8, 0.5, 0.3])
    st = rest_state(model)
    w = rng.normal(scale=0.5, size=(3, 3))  # the surfaces' angular and origin velocities
    v0 = rng.normal(scale=0.02, size=(3, 3))
    n_contacts = []
    for k in range(40):
        # the surfaces press into the membranes, then (k >= 30) jump away and back: contact sets that grow,
        # shrink, vanish and return (the kept touching set is reused and widened; its other cases are below)
        shift = 0.004 * min(k, 20) / 20 if k < 30 else (0.02 if k % 3 == 0 else 0.002 * (k % 3))
        p_k = p - shift * np.array([0.0, 1.0, 0.0])
        xa = st.x[model.attached] + rng.normal(scale=2e-5, size=(len(model.attached), 3))
        va = rng.normal(scale=1e-2, size=xa.shape)
        st = step(model, st, xa, va, R, p_k, a, 1e-3, w_WS=w, v_WSo=v0)
        act = None if k % 4 == 0 else rng.uniform(0.0, 1.0, size=3)
        new = membrane_loads(model, st, R, p_k, act, w_WS=w, v_WSo=v0)
        ref = _membrane_loads_reference(model, st, R, p_k, act, w_WS=w, v_WSo=v0)
        assert_loads_equal(new, ref)
        n_contacts.append(len(ref.contact_node))
    assert max(n_contacts) > 20 and min(n_contacts) < max(n_contacts)
    assert np.abs(ref.attached_damping).max() > 0 or name == "undamped"


def test_membrane_loads_equal_the_reference_without_surfaces():
    model = build_model([SegmentSpec("patch", strip_mesh(), thickness=THICK)], NO_SURF)
    st = rest_state(model)
    rng = np.random.default_rng(2)
    x = st.x * np.array([1.1, 1.0, 1.0])
    x[model.interior] += rng.normal(scale=1e-4, size=(len(model.interior), 3))
    v = rng.normal(scale=1e-2, size=x.shape)
    st = type(st)(x, v)
    new = membrane_loads(model, st, *NO_POSE, np.array([0.6]))
    ref = _membrane_loads_reference(model, st, *NO_POSE, np.array([0.6]))
    assert len(ref.contact_node) == 0 and new.surface_force.shape == (0, 3)
    assert_loads_equal(new, ref)


@pytest.mark.parametrize("fibre_lines", [True, False])
def test_contact_active_force_over_kept_element_sets(fibre_lines):
    # node sets that are kept (a subset), widened (new nodes), replaced (a much smaller set), widened again,
    # and replaced when a kept set covers them but is far larger
    model, R, p = _model(MembraneSettings(fibre_lines=fibre_lines))
    rng = np.random.default_rng(5)
    x = rest_state(model).x + rng.normal(scale=3e-4, size=(model.n_nodes, 3))
    m, lam_f, lam_line = _fibre_stretches(model.elements, x)
    static = _static(model)
    I = model.interior
    sets = [I[::2], I[::4], np.concatenate([I[::4], I[1:3]]), I[:5], I[:5][::-1], np.repeat(I[3:9], 2), I[::3],
            I[::3][:3]]
    kept = []
    for nodes in sets:
        g = _contact_active_force(model, static, m, lam_f, lam_line, nodes)
        ref = _active_node_force_reference(model, x, nodes, lam_line)
        assert g.shape == ref.shape == (len(nodes), 3)
        assert np.abs(g - ref).max() <= REL * np.abs(ref).max()
        kept.append(static.touching)
    assert kept[1] is kept[0]  # a subset: kept
    assert kept[2] is not kept[1] and kept[2].nodes[kept[1].nodes].all()  # widened
    assert not kept[3].nodes[kept[2].nodes].all()  # far fewer nodes: replaced
    assert kept[4] is kept[3] and kept[5] is not kept[4]
    assert kept[7] is not kept[6] and kept[7].n_nodes == 3  # covered, but far larger than needed: replaced
    assert _contact_active_force(model, static, m, lam_f, lam_line, I[:0]).shape == (0, 3)
