"""The compiled glue of the membrane step (shoulder_drake.muscles.step_kernels) gives bit for bit the states of
the numpy reference (``integrator._step(..., glue=False)``): on the coarse default assembly with moving
surfaces and attachments, activations switched on and off (pairs entering and leaving contact, the recheck's
re-solve), and on small patch models with both solvers, without contact dissipation or recheck, with
gravity, with nodes entering a cylinder past its end (-inf depths) and with NaN normals injected."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial.transform import Rotation

from shoulder_drake.muscles import integrator, kernels, step_kernels
from shoulder_drake.muscles.assembly import assemble_muscles, body_poses
from shoulder_drake.muscles.membranes import MembraneState, SegmentSpec, build_model, rest_state
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.muscles.wrap import WrapSet, WrapSurface
from shoulder_drake.skeleton.model import build_model as build_skeleton

from membrane_patch import three_strips

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed (or SHOULDER_DRAKE_NUMBA=0)")

THICK = 0.01


class _Probe:
    """Counts the compiled wrap passes, the re-solves, and the pairs entering and leaving the contact set."""

    def __init__(self, monkeypatch):
        self.passes = 0
        self.resolves = 0
        self.entered = 0
        self.left = 0
        self._on = None
        wrap_pass, resolve = step_kernels.wrap_pass, integrator._recheck_resolve

        def counting_pass(*args):
            out = wrap_pass(*args)
            self.passes += 1
            if self._on is not None:
                self.entered += int((out[0] & ~self._on).sum())
                self.left += int((self._on & ~out[0]).sum())
            self._on = out[0].copy()
            return out

        def counting_resolve(*args, **kwargs):
            self.resolves += 1
            return resolve(*args, **kwargs)

        monkeypatch.setattr(step_kernels, "wrap_pass", counting_pass)
        monkeypatch.setattr(integrator, "_recheck_resolve", counting_resolve)


def _rotation(w, t):
    return Rotation.from_rotvec(np.asarray(w) * t).as_matrix()


def _run_both(model, state, steps, inputs, h=1e-3):
    """``steps`` steps with the compiled glue and with the numpy reference from ``state``; ``inputs(k)`` gives
    step k's (x_att, v_att, R, p, activation, w_WS, v_WSo). Asserts the states equal bit for bit after every
    step; returns the last."""
    s_c = s_n = state
    for k in range(steps):
        x_att, v_att, R, p, a, w, vo = inputs(k)
        s_c = integrator._step(model, s_c, x_att, v_att, R, p, a, h, w, vo, glue=True)
        s_n = integrator._step(model, s_n, x_att, v_att, R, p, a, h, w, vo, glue=False)
        assert np.array_equal(s_c.x, s_n.x) and np.array_equal(s_c.v, s_n.v), f"step {k}: the paths differ"
    return s_c


def _moving_inputs(R0, p0, x_att0, n_segments, w, vo, u, schedule, h=1e-3, moving=lambda k: True):
    """Surfaces turning at ``w`` about their origins and translating at ``vo``, attachments translating at
    ``u``; activation ``schedule(k)``; the surfaces' velocities given on the steps where ``moving(k)``."""

    def inputs(k):
        t = (k + 1) * h
        R = np.einsum("sij,sjk->sik", np.stack([_rotation(wi, t) for wi in w]), R0)
        p = p0 + vo * t
        x_att = x_att0 + u * t
        a = np.full(n_segments, schedule(k))
        if moving(k):
            return x_att, np.broadcast_to(u, x_att.shape).copy(), R, p, a, w, vo
        return x_att, np.broadcast_to(u, x_att.shape).copy(), R, p, a, None, None

    return inputs


@pytest.fixture(scope="module")
def assembly():
    skeleton = build_skeleton(DiagramBuilder())
    muscles = assemble_muscles(skeleton, resolution=(3, 5))
    poses = body_poses(skeleton.plant)
    R, p = muscles.surface_poses(poses)
    return muscles.membranes, R, p, muscles.attached_positions(poses)


def test_the_compiled_glue_is_bit_identical_on_the_assembly(assembly, monkeypatch):
    model, R0, p0, x_att0 = assembly
    assert integrator._compiled(model) is not None and len(model.pair_node)
    rng = np.random.default_rng(7)
    S = len(R0)
    w = rng.normal(scale=2.0, size=(S, 3))  # rad/s
    vo = rng.normal(scale=0.05, size=(S, 3))  # m/s
    schedule = lambda k: 0.0 if k < 5 else (1.0 if k < 30 else 0.2)  # noqa: E731
    inputs = _moving_inputs(R0, p0, x_att0, model.n_segments, w, vo, np.array([0.0, 0.0, 0.02]), schedule,
                            moving=lambda k: k % 4 != 3)
    probe = _Probe(monkeypatch)
    _run_both(model, rest_state(model), 50, inputs)
    assert probe.passes == 50  # the compiled glue ran on every step
    assert probe.resolves >= 2  # the recheck's re-solve ran (in both paths)
    assert probe.entered > 0 and probe.left > 0  # pairs pressed onto and lifted off the surfaces


def _multi_model(**kwargs):
    """Three strips over a sphere, a tilted ellipsoid and a cylinder (tests/membrane_patch.py)."""
    specs, surf, R, p = three_strips()
    return build_model(specs, surf, **kwargs), R, p


@pytest.mark.parametrize("settings, gravity", [
    (MembraneSettings(solver="band"), None),
    (MembraneSettings(solver="sparse"), None),
    (MembraneSettings(contact_dissipation_time=0.0, recheck_depth=None), [0.0, 0.0, -9.81]),
    (MembraneSettings(solver="sparse", contact_dissipation_time=3e-3), [0.0, -9.81, 0.0]),
], ids=["band", "sparse", "no-tau-no-recheck-gravity", "sparse-tau-gravity"])
def test_the_compiled_glue_is_bit_identical_on_patches(settings, gravity, monkeypatch):
    model, R0, p0 = _multi_model(settings=settings, gravity=gravity)
    assert model._band.use_band == (settings.solver != "sparse")
    rng = np.random.default_rng(11)
    w = rng.normal(scale=3.0, size=(3, 3))
    vo = rng.normal(scale=0.1, size=(3, 3))
    x_att0 = model.x_ref[model.attached]
    schedule = lambda k: [0.0, 1.0, 0.5, 0.0][(k // 12) % 4]  # noqa: E731
    inputs = _moving_inputs(R0, p0, x_att0, model.n_segments, w, vo, np.array([0.01, -0.01, 0.0]), schedule)
    probe = _Probe(monkeypatch)
    _run_both(model, rest_state(model), 50, inputs)
    assert probe.passes == 50 and probe.entered > 0 and probe.left > 0


def test_the_compiled_glue_is_bit_identical_with_infinite_depths_and_missing_normals(monkeypatch):
    # Nodes moving into a short drum past its end cap (start depth -inf, the re-solve about the end of the
    # step), and the pairs' depths and normals made NaN / -inf here and there (a pair without a normal stays
    # out of contact, its NaN out of the sums).
    r = 0.02
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (r, 0.005), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    z0 = 0.006
    mesh = loft_segment([[-0.05, 0.5 * r, z0], [-0.05, 0.5 * r, z0 + 0.004]],
                        [[0.05, 0.5 * r, z0], [0.05, 0.5 * r, z0 + 0.004]], 2, 11)
    model = build_model([SegmentSpec("s", mesh, thickness=THICK, wrap_surfaces=(0,))], surf)
    P = len(model.pair_node)
    depth_normal = integrator.depth_normal

    def spoiled(points, surface, surfaces, R_WS, p_WS):
        d, n = depth_normal(points, surface, surfaces, R_WS, p_WS)
        if len(points) == P:
            n[::4] = np.nan
            n[1::5, 1] = np.nan
            d[2::7] = np.nan
            d[3::6] = -np.inf
        return d, n

    monkeypatch.setattr(integrator, "depth_normal", spoiled)
    probe = _Probe(monkeypatch)
    st = rest_state(model)
    v = np.zeros_like(st.v)
    v[model.interior] = [0.0, 0.0, -5.0]
    xa = st.x[model.attached]
    w, vo = np.array([[0.0, 0.0, 4.0]]), np.array([[0.0, 0.01, 0.0]])
    inputs = lambda k: (xa, 0 * xa, R, p, np.array([0.3]), w, vo)  # noqa: E731
    _run_both(model, MembraneState(st.x, v), 20, inputs)
    assert probe.resolves >= 1 and probe.entered > 0


def test_wrap_groups_cover_every_wrap_entry_once():
    model, _, _ = _multi_model()
    band = model._band
    pair, row, col, ptr, target, pair_ptr, pair_group = step_kernels.wrap_groups(band, len(model.pair_node))
    tail = band.all_map[len(band.elem_sel):]
    assert np.array_equal(np.sort(9 * pair + 3 * row + col), np.sort(band.pair_sel))
    assert np.array_equal(np.repeat(target, np.diff(ptr)), np.sort(tail))
    assert len(np.unique(target)) == len(target)
    # each pair lists exactly the groups that hold its entries
    G, P = len(target), len(model.pair_node)
    held = np.unique(pair * G + np.repeat(np.arange(G), np.diff(ptr)))
    listed = np.repeat(np.arange(P), np.diff(pair_ptr)) * G + pair_group
    assert np.array_equal(np.sort(listed), held)


def test_the_compiled_glue_is_bit_identical_without_wrap_pairs():
    mesh = loft_segment([[0, 0, 0], [0, 0, 0.02]], [[0.1, 0, 0], [0.1, 0, 0.02]], 3, 6)
    model = build_model([SegmentSpec("strip", mesh, thickness=THICK)], WrapSet.from_surfaces([]),
                        gravity=[0.0, 0.0, -9.81])
    assert len(model.pair_node) == 0
    x_att0 = model.x_ref[model.attached]
    no_surf = (np.zeros((0, 3, 3)), np.zeros((0, 3)))
    inputs = lambda k: (x_att0 + [0.0, 0.01 * k * 1e-3, 0.0], np.tile([0.0, 0.01, 0.0], (len(x_att0), 1)),  # noqa: E731
                        *no_surf, np.array([1.0 if k < 20 else 0.0]), None, None)
    _run_both(model, rest_state(model), 40, inputs)
