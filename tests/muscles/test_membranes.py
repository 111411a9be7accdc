"""Membrane dynamics: uniaxial patch test, wrapping against the string model, balance,
linearity in activation, stability of the implicit step, tears, solvers."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.muscles.blemker import fibre_stress
from shoulder_drake.muscles.element_forces import internal_forces
from shoulder_drake.muscles.integrator import settle, step
from shoulder_drake.muscles.loads import diagnostics, kinetic_energy, membrane_loads, wrap_reaction_split
from shoulder_drake.muscles.membranes import MembraneState, SegmentSpec, build_model, rest_state
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.muscles.wrap import WrapSet, WrapSurface, penetration

from membrane_patch import (NO_POSE, NO_SURF, THICK, assert_uniaxial_transmission, hold_and_settle, strip_mesh,
                            three_strips)


# (lambda, a): active plateau, ascending limb, mixed, passive exponential branch only,
# beyond lambda* (linear passive branch). All on stable (rising) parts of f_p + a f_a.
@pytest.mark.parametrize("lam,a", [(1.05, 1.0), (0.9, 1.0), (1.2, 0.5), (1.3, 0.0), (1.6, 0.3)])
def test_uniaxial_patch(lam, a):
    L, w = 0.08, 0.04
    model = build_model([SegmentSpec("patch", strip_mesh(L, w), thickness=THICK)], NO_SURF)
    # perturb the interior (less at the force peak lambda = lambda_ofl, a = 1, where the
    # descending limb just beyond would let a large perturbation localise the strain)
    st = hold_and_settle(model, lam, a, amp=1e-6 if lam == 1.05 else 2e-4)
    assert_uniaxial_transmission(model, st, lam, a, w)
    d = diagnostics(model, st, *NO_POSE, np.array([a]))
    assert d.mean_stretch[0] == pytest.approx(lam, rel=1e-3)


def _wrapped_strip(kind, n_across=3, n_along=41, w=0.004, Y=0.03, L=0.1, r=0.04, alpha=None):
    surf = WrapSet.from_surfaces([WrapSurface(kind, (r,) if kind == "sphere" else (r, 0.05), kind)])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-L, Y, -w / 2], [-L, Y, w / 2]], [[L, Y, -w / 2], [L, Y, w / 2]],
                        n_across, n_along, surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    settings = MembraneSettings() if alpha is None else MembraneSettings(alpha=alpha)
    model = build_model([SegmentSpec("strip", mesh, thickness=THICK, wrap_surfaces=(0,))], surf, settings=settings)
    return model, R, p


def _string_deflection(L=0.1, Y=0.03, r=0.04):
    """Deflection angle of a string from (-L, Y) over a circle of radius r to (L, Y)."""
    A = np.array([-L, Y])
    t = np.pi - np.arctan2(Y, L) - np.arccos(r / np.linalg.norm(A))  # tangent point angle
    d1 = r * np.array([np.cos(t), np.sin(t)]) - A
    d1 /= np.linalg.norm(d1)
    return float(np.arccos(d1 @ np.array([d1[0], -d1[1]])))


@pytest.mark.parametrize("kind", ["sphere", "cylinder"])
def test_wrap_resultant_matches_the_string_model(kind):
    model, R, p = _wrapped_strip(kind)
    a = np.array([1.0])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-9)
    loads = membrane_loads(model, st, R, p, a)
    f = loads.attached_force(a)
    T = 0.5 * (np.linalg.norm(f[model.attached_end == 0].sum(0))
               + np.linalg.norm(f[model.attached_end == 1].sum(0)))
    theta = _string_deflection()
    S = loads.surface_force[0]
    # 2 T sin(theta/2) along the bisector (-y, pressing the surface down), theta from geometry
    assert np.linalg.norm(S) == pytest.approx(2 * T * np.sin(theta / 2), rel=0.05)
    assert -S[1] / np.linalg.norm(S) > 0.999
    if kind == "cylinder":
        # over a cylinder the fibre lines stay parallel, so the tension is the material's at
        # the draped (reference) length: sigma_max t w f_a(1/1.05) / 1.05
        assert T == pytest.approx(fibre_stress(1.0, 1.0) * THICK * 0.004, rel=0.01)
    d = diagnostics(model, st, R, p, a)
    assert d.n_contacts[0] > 3 and 0 < d.max_depth[0] < 1e-3


def _multi_model():
    return three_strips()


def test_settle_stops_when_the_forces_on_the_bones_have_settled():
    """With ``forces``, the settle stops at the first check where no force changed by more than
    ``force_tol`` over the last ``check_every`` steps: earlier than the speed criterion, with those forces
    already within a few tolerances of where a long settle takes them."""
    from shoulder_drake.muscles.loads import bone_forces

    specs, surf, R, p = _multi_model()
    model = build_model(specs, surf)
    a = np.array([0.7, 1.0, 0.4])
    seen = []

    def forces(state):
        f = bone_forces(model, state, R, p, a)
        seen.append(f)
        return f

    st, n = settle(model, rest_state(model), R, p, a, v_tol=1e-11, max_steps=20000, forces=forces,
                   force_tol=1e-3, check_every=10)
    assert n % 10 == 0 and len(seen) == n // 10 + 1
    assert np.abs(seen[-1] - seen[-2]).max() <= 1e-3 < np.abs(seen[-2] - seen[-3]).max()
    long, m = settle(model, rest_state(model), R, p, a, v_tol=1e-11, max_steps=20000)
    assert n < m
    assert np.abs(bone_forces(model, st, R, p, a) - bone_forces(model, long, R, p, a)).max() < 5e-3  # measured 1.3e-4 N of 41 N
    np.testing.assert_array_equal(seen[-1], bone_forces(model, st, R, p, a))


def test_balance_in_quiet_equilibrium():
    specs, surf, R, p = _multi_model()
    model = build_model(specs, surf)
    a = np.array([0.7, 1.0, 0.4])
    st, n = settle(model, rest_state(model), R, p, a, v_tol=1e-11, max_steps=20000)
    assert n < 20000
    loads = membrane_loads(model, st, R, p, a)
    f_att = loads.attached_force(a)
    F = f_att.sum(0) + loads.surface_force.sum(0)
    M = np.cross(loads.attached_point, f_att).sum(0) + loads.surface_moment.sum(0)
    scale_F = np.abs(f_att).sum()
    scale_M = np.linalg.norm(np.cross(loads.attached_point, f_att), axis=1).sum()
    assert np.abs(F).max() < 1e-6 * scale_F
    assert np.abs(M).max() < 1e-6 * scale_M
    assert np.all(np.linalg.norm(loads.surface_force, axis=1) > 1.0)  # every surface pressed
    # each segment with its own surface balances too
    for s in range(3):
        on = model.attached_segment == s
        Fs = f_att[on].sum(0) + loads.surface_force[s]
        assert np.abs(Fs).max() < 1e-6 * np.abs(f_att[on]).sum()
    # damping reactions vanish when quiet
    assert np.abs(loads.attached_damping).max() < 1e-6 * np.abs(f_att).max()


def test_linearity_of_the_attached_forces():
    specs, surf, R, p = _multi_model()
    model = build_model(specs, surf)
    rng = np.random.default_rng(3)
    st = rest_state(model)
    for _ in range(30):  # some deformed state, away from the rest pose
        xa = st.x[model.attached] + rng.normal(scale=1e-4, size=(len(model.attached), 3))
        st = step(model, st, xa, np.zeros_like(xa), R, p, np.array([1.0, 0.5, 0.2]))
    loads = membrane_loads(model, st, R, p)
    B = loads.attached_basis(model.n_segments)
    for a in ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.3, 0.9, 0.5], [1.0, 1.0, 1.0]):
        a = np.array(a)
        f = internal_forces(model.elements, st.x, a)[model.attached]  # independent evaluation
        assert np.abs(f - loads.attached_force(a)).max() <= 1e-9 * np.abs(f).max()
        assert np.abs(f - (loads.attached_passive + np.tensordot(a, B, 1))).max() <= 1e-9 * np.abs(f).max()


def test_implicit_step_is_stable_and_dissipative():
    model, R, p = _wrapped_strip("sphere", n_across=4, n_along=21, w=0.02)
    m = model.mass[model.interior]
    assert 1e-4 < m.min() and m.max() < 1e-2  # gram-scale nodes against a 1e5 N/m penalty
    a = np.array([1.0])
    st = rest_state(model)
    rng = np.random.default_rng(0)
    v = np.zeros_like(st.v)
    v[model.interior] = rng.normal(scale=0.5, size=(len(model.interior), 3))
    st = MembraneState(st.x, v)
    ke0 = kinetic_energy(model, st)
    xa = st.x[model.attached]
    centre_dist_min = np.inf
    ke = []
    for k in range(1000):
        st = step(model, st, xa, np.zeros_like(xa), R, p, a, h=1e-3)
        ke.append(kinetic_energy(model, st))
        centre_dist_min = min(centre_dist_min, np.linalg.norm(st.x[model.interior], axis=1).min())
    assert np.all(np.isfinite(st.x))
    assert ke[-1] < 1e-8 * ke0
    assert max(ke[500:]) < 1e-3 * ke0
    # nothing passed through the ball: penetration stays at the penalty's sub-millimetre
    # compliance (depth = force / 1e5 N/m) and never approaches the centre
    d, _ = penetration(st.x[model.interior], np.zeros(len(model.interior), int), model.surfaces, R, p)
    assert d.max() < 1e-3
    assert centre_dist_min > 0.5 * 0.04


@pytest.mark.parametrize("alpha, lag", [(20.0, 5e-3), (200.0, 1.5e-2)])
def test_forces_follow_a_moving_bone_quasi_statically(alpha, lag):
    # Insertion pulled at 0.2 m/s over a cylinder: the forces stay within 0.5 % of the quasi-static ones at
    # the same attachment positions with a light carrier damping, within 1.5 % with the default 200 1/s
    # (the price of damping the membranes' transverse modes, MembraneSettings.alpha).
    model, R, p = _wrapped_strip("cylinder", n_across=5, n_along=16, w=0.02, alpha=alpha)
    a = np.array([1.0])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-9)
    xa0 = st.x[model.attached].copy()
    vel = np.zeros_like(xa0)
    vel[model.attached_end == 1] = [0.0, -0.2, 0.0]
    for k in range(1, 31):
        st = step(model, st, xa0 + vel * k * 1e-3, vel, R, p, a)
    q, _ = settle(model, st, R, p, a, v_tol=1e-10)
    now, qs = membrane_loads(model, st, R, p, a), membrane_loads(model, q, R, p, a)
    S, Sq = now.surface_force[0], qs.surface_force[0]
    assert np.linalg.norm(S - Sq) < lag * np.linalg.norm(Sq)
    fa, fq = now.attached_force(a), qs.attached_force(a)
    assert np.abs(fa - fq).sum() < lag * np.abs(fq).sum()


def test_rigid_translation_is_not_damped():
    # Everything (attachments and the surface) translating at 0.3 m/s: the membrane rides
    # along without drag, so the forces equal the static ones.
    model, R, p = _wrapped_strip("cylinder", n_across=3, n_along=16, w=0.01)
    a = np.array([0.8])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-10)
    static = membrane_loads(model, st, R, p, a).attached_force(a)
    u = np.array([0.1, -0.3, 0.2]) / np.linalg.norm([0.1, -0.3, 0.2]) * 0.3
    v = np.zeros_like(st.v)
    v[:] = u
    st = MembraneState(st.x, v)
    xa0 = st.x[model.attached].copy()
    for k in range(1, 101):
        t = k * 1e-3
        st = step(model, st, xa0 + u * t, np.broadcast_to(u, xa0.shape).copy(), R, p + u * t, a,
                  w_WS=np.zeros((1, 3)), v_WSo=u[None])  # the surface's own motion, for the contact dissipation
    moving = membrane_loads(model, st, R, p + u * 0.1, a)
    assert np.abs(moving.attached_force(a) - static).max() < 1e-3 * np.abs(static).max()
    assert np.abs(moving.attached_damping).max() < 1e-3 * np.abs(static).max()


def test_attached_nodes_are_prescribed_and_diagnostics():
    model = build_model([SegmentSpec("patch", strip_mesh(), volume=0.08 * 0.04 * THICK)], NO_SURF)
    assert model.elements.thickness == pytest.approx(THICK)
    st = rest_state(model)
    xa = st.x[model.attached] * np.array([1.1, 1.0, 1.0])
    va = np.full_like(xa, 0.01)
    st2 = step(model, st, xa, va, *NO_POSE, np.array([0.5]))
    np.testing.assert_array_equal(st2.x[model.attached], xa)
    np.testing.assert_array_equal(st2.v[model.attached], va)
    d = diagnostics(model, st2, *NO_POSE, np.array([0.5]))
    f = membrane_loads(model, st2, *NO_POSE).attached_force(np.array([0.5]))
    np.testing.assert_allclose(d.origin_force[0], f[model.attached_end == 0].sum(0))
    np.testing.assert_allclose(d.insertion_force[0], f[model.attached_end == 1].sum(0))
    assert d.max_stretch[0] >= d.mean_stretch[0] > 1.0
    assert d.n_contacts[0] == 0


def test_torn_segments_are_removed():
    specs, surf, R, p = _multi_model()
    full = build_model(specs, surf)
    torn = build_model(specs, surf, exclude=["m1"])
    assert torn.segment_names == ("seg0", "seg2")
    assert torn.n_nodes == full.n_nodes - len(specs[1].mesh.nodes)
    assert set(torn.pair_surface.tolist()) == {0, 2}
    with pytest.raises(ValueError, match="removed"):
        torn.segment_index("seg1")
    with pytest.raises(ValueError, match="unknown"):
        build_model(specs, surf, exclude=["deltoid"])
    # the remaining segments behave as in the full model
    a_full, a_torn = np.array([0.5, 0.0, 0.5]), np.array([0.5, 0.5])
    sf = step(full, rest_state(full), full.x_ref[full.attached], np.zeros((len(full.attached), 3)), R, p, a_full)
    stt = step(torn, rest_state(torn), torn.x_ref[torn.attached], np.zeros((len(torn.attached), 3)), R, p, a_torn)
    keep = full.node_segment != 1
    np.testing.assert_allclose(stt.x, sf.x[keep], atol=1e-14)


def test_band_and_sparse_solvers_agree():
    specs, surf, R, p = _multi_model()
    mb = build_model(specs, surf, settings=MembraneSettings(solver="band"))
    ms = build_model(specs, surf, settings=MembraneSettings(solver="sparse"))
    assert mb._band.use_band and not ms._band.use_band
    a = np.array([1.0, 0.3, 0.6])
    sb, ss = rest_state(mb), rest_state(ms)
    for _ in range(5):
        xa = sb.x[mb.attached]
        sb = step(mb, sb, xa, np.zeros_like(xa), R, p, a)
        ss = step(ms, ss, xa, np.zeros_like(xa), R, p, a)
    np.testing.assert_allclose(ss.x, sb.x, atol=1e-12)
    np.testing.assert_allclose(ss.v, sb.v, atol=1e-9)


def test_bad_inputs():
    model = build_model([SegmentSpec("patch", strip_mesh(), thickness=THICK)], NO_SURF)
    st = rest_state(model)
    xa = st.x[model.attached]
    with pytest.raises(ValueError, match="activation"):
        step(model, st, xa, 0 * xa, *NO_POSE, np.array([0.5, 0.5]))
    with pytest.raises(ValueError, match="one pose per wrap surface"):
        step(model, st, xa, 0 * xa, np.eye(3)[None], np.zeros((1, 3)), np.array([0.5]))
    with pytest.raises(ValueError, match="x_att"):
        step(model, st, xa[:-1], 0 * xa, *NO_POSE, np.array([0.5]))
    with pytest.raises(ValueError, match="wrap surface index"):
        build_model([SegmentSpec("patch", strip_mesh(), thickness=THICK, wrap_surfaces=(3,))], NO_SURF)
    with pytest.raises(ValueError, match="thickness or volume"):
        build_model([SegmentSpec("patch", strip_mesh(), thickness=THICK, volume=1e-5)], NO_SURF)


def test_optional_gravity_is_carried_by_the_attachments():
    g = np.array([0.0, -9.81, 0.0])
    model = build_model([SegmentSpec("patch", strip_mesh(), thickness=THICK)], NO_SURF, gravity=g)
    x = model.x_ref * np.array([1.02, 1.0, 1.0])
    st, n = settle(model, MembraneState(x, np.zeros_like(x)), *NO_POSE, np.array([0.3]), v_tol=1e-10)
    f = membrane_loads(model, st, *NO_POSE).attached_force(np.array([0.3]))
    weight = model.mass[model.interior].sum() * g
    # the membrane hangs on its attachments: it pulls them by its (interior) weight
    np.testing.assert_allclose(f.sum(axis=0), weight, atol=1e-6 * np.abs(f).max())
    assert st.x[model.interior, 1].mean() < 0.0  # it sags


@pytest.mark.parametrize("recheck", [None, 5e-4])
def test_contact_recheck_limits_the_onset_overshoot(recheck):
    # A thick (5 cm), strongly pulled strip (~1.1 kN) draped at 0.1 mm clearance and activated
    # at once: nodes at rest are pulled into the drum within the first step, before they are in
    # the contact set. The re-solve keeps them near the penalty's equilibrium depth.
    r = 0.04
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (r, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-0.1, 0.6 * r, -0.02], [-0.1, 0.6 * r, 0.02]],
                        [[0.1, 0.6 * r, -0.02], [0.1, 0.6 * r, 0.02]], 3, 21,
                        surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    model = build_model([SegmentSpec("s", mesh, thickness=0.05, wrap_surfaces=(0,))], surf,
                        settings=MembraneSettings(recheck_depth=recheck))
    st = rest_state(model)
    xa = st.x[model.attached]
    depth = []
    for _ in range(40):
        st = step(model, st, xa, 0 * xa, R, p, np.array([1.0]))
        depth.append(penetration(st.x[model.pair_node], model.pair_surface, surf, R, p)[0].max())
    final = depth[-1]
    assert 0.5e-3 < final < 1.5e-3  # ~ per-node force / 1e5 N/m
    if recheck is None:
        assert depth[0] > 2.5 * final  # the overshoot the re-solve is there to remove
    else:
        assert depth[0] < 1.1 * final


def test_node_entering_a_cylinder_past_its_end_stays_finite():
    # A strip beside a short drum (half length 5 mm along z), its free nodes moving along -z at 5 m/s
    # from beyond the end cap into the drum within one step: the start-of-step depth is -inf there
    # (no contact beyond a cylinder's ends), so the re-check must linearise about the predicted end
    # of the step. It once put k * (-inf) into the step (NaN nodes; measured in a reverse-implant
    # scenario). Now: finite, and the nodes that came in are in the contact set of the re-solve.
    r = 0.02
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (r, 0.005), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    z0 = 0.006  # 1 mm beyond the end cap
    mesh = loft_segment([[-0.05, 0.5 * r, z0], [-0.05, 0.5 * r, z0 + 0.004]],
                        [[0.05, 0.5 * r, z0], [0.05, 0.5 * r, z0 + 0.004]], 2, 11)
    model = build_model([SegmentSpec("s", mesh, thickness=THICK, wrap_surfaces=(0,))], surf, settings=MembraneSettings(recheck_depth=5e-4))
    st = rest_state(model)
    v = np.zeros_like(st.v)
    v[model.interior] = [0.0, 0.0, -5.0]
    xa = st.x[model.attached]
    d0, _ = penetration(st.x[model.pair_node], model.pair_surface, surf, R, p)
    assert np.isneginf(d0).any()  # some pairs start beyond the end cap
    new = step(model, MembraneState(st.x, v), xa, 0 * xa, R, p, np.array([0.0]))
    assert np.all(np.isfinite(new.x)) and np.all(np.isfinite(new.v))
    d1, _ = penetration(new.x[model.pair_node], model.pair_surface, surf, R, p)
    # without contact they would end 4 mm past the end cap, r/2 = 10 mm deep (the strip lies at y = r/2)
    assert np.isfinite(d1).any() and d1[np.isfinite(d1)].max() < 0.008


def _dissipative_strip(tau):
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (0.04, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-0.1, 0.03, -0.005], [-0.1, 0.03, 0.005]], [[0.1, 0.03, -0.005], [0.1, 0.03, 0.005]],
                        3, 16, surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    model = build_model([SegmentSpec("strip", mesh, thickness=THICK, wrap_surfaces=(0,))], surf,
                        settings=MembraneSettings(contact_dissipation_time=tau))
    return model, R, p


@pytest.mark.parametrize("tau", [0.0, 1e-3])
def test_contact_dissipation_returns_a_penetration_without_a_kick(tau):
    # Nodes of the settled strip pushed 1 mm into the drum, at rest. The stiff implicit penalty removes the
    # penetration within the step: elastically that is an outward velocity d / h = 1 m/s (the node
    # leaves the surface, the contact chatter of README); with the dissipation the exit velocity is
    # d / (h + tau), and the rest of the approach decays by h / (h + tau) per step.
    model, R, p = _dissipative_strip(tau)
    a = np.array([0.5])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-10)
    depth = penetration(st.x[model.pair_node], model.pair_surface, model.surfaces, R, p)[0]
    touching = model.pair_node[depth > 0]
    n = st.x[touching] * [1, 1, 0]
    n /= np.linalg.norm(n, axis=1)[:, None]  # outward drum normals
    x = st.x.copy()
    x[touching] -= 1e-3 * n
    st = MembraneState(x, np.zeros_like(st.v))
    xa = st.x[model.attached]
    exit_speed = []
    for _ in range(3):
        st = step(model, st, xa, 0 * xa, R, p, a)
        exit_speed.append(float((st.v[touching] * n).sum(axis=1).max()))
    h = 1e-3
    assert exit_speed[0] == pytest.approx(1e-3 / (h + tau), rel=0.05)
    if tau > 0:
        assert exit_speed[1] == pytest.approx(exit_speed[0] * h / (h + tau), rel=0.1)


def test_contact_dissipation_acts_on_the_velocity_relative_to_the_surface():
    # Strip and drum translating together at 0.3 m/s (the drum's velocity given): no drag, the forces are the
    # static ones. Without the drum's velocity the same motion is dragged by the contacts' dissipation.
    model, R, p = _dissipative_strip(1e-3)
    a = np.array([0.8])
    st0, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-10)
    static = membrane_loads(model, st0, R, p, a).attached_force(a)
    u = np.array([0.0, -0.3, 0.0])  # along the drum's normal at its top: dissipation would resist it
    errors = {}
    for given in (True, False):
        st = MembraneState(st0.x, np.broadcast_to(u, st0.v.shape).copy())
        xa0 = st.x[model.attached].copy()
        w_S, v_S = (np.zeros((1, 3)), u[None]) if given else (None, None)
        for k in range(1, 51):
            t = k * 1e-3
            st = step(model, st, xa0 + u * t, np.broadcast_to(u, xa0.shape).copy(), R, p + u * t, a,
                      w_WS=w_S, v_WSo=v_S)
        moving = membrane_loads(model, st, R, p + u * 0.05, a, w_WS=w_S, v_WSo=v_S)
        errors[given] = np.abs(moving.attached_force(a) - static).max() / np.abs(static).max()
    assert errors[True] < 1e-3 and errors[False] > 10 * errors[True]


@pytest.mark.parametrize("n_along", [31, 61])
def test_a_pressed_node_follows_a_receding_surface(n_along):
    # A strip settled on a drum presses its nodes in by their working depth, force / k (0.01-0.02 mm here).
    # The drum then recedes at 3 cm/s, by more than that depth within each 1 ms step. The nodes must follow
    # it at its speed. When the contact set was decided on the depth at the step's end alone, they left it
    # for the step and fell into the drum under the strip's tension (measured before the fix: 0.10 m/s on
    # the 31-node strip; in the study's 17 x 33 mesh 0.4 m/s and kN of wrap reaction within 2 ms).
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (0.04, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-0.1, 0.03, -0.005], [-0.1, 0.03, 0.005]], [[0.1, 0.03, -0.005], [0.1, 0.03, 0.005]],
                        3, n_along, surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    model = build_model([SegmentSpec("strip", mesh, thickness=THICK, wrap_surfaces=(0,))], surf)
    a = np.array([0.5])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-10)
    settled_depth = penetration(st.x[model.pair_node], model.pair_surface, surf, R, p)[0].max()
    assert 0.0 < settled_depth < 0.029e-3  # less than the drum's advance per step
    u = np.array([0.0, -0.03, 0.0])
    xa = st.x[model.attached]
    for k in range(1, 4):
        p_k = p + u * k * 1e-3
        st = step(model, st, xa, 0 * xa, R, p_k, a, w_WS=np.zeros((1, 3)), v_WSo=u[None])
        depth = penetration(st.x[model.pair_node], model.pair_surface, surf, R, p_k)[0].max()
        assert np.abs(st.v).max() < 1.2 * np.linalg.norm(u)
        assert depth < 1.5 * settled_depth


def _reaction_resultant(model, state, R, p, a):
    loads = membrane_loads(model, state, R, p, a)
    return loads, loads.contact_force.sum(axis=0)


def test_the_wrap_reaction_per_unit_activation_is_the_change_of_the_settled_reaction():
    # A strip wrapped over a drum, settled at a = 0.3: the reaction a unit of activation adds (from the
    # contact nodes' elastic force per unit activation) must predict how the settled reaction changes when
    # the activation does (a finite difference through the physics: settle again at a + da).
    model, R, p = _wrapped_strip("cylinder")
    a0, da = 0.3, 0.02
    st0, _ = settle(model, rest_state(model), R, p, np.array([a0]), v_tol=1e-10)
    loads, r0 = _reaction_resultant(model, st0, R, p, np.array([a0]))
    seg, passive, active = wrap_reaction_split(model, loads, np.array([a0]))
    np.testing.assert_allclose(passive + a0 * active, loads.contact_force, atol=1e-12)
    st1, _ = settle(model, st0, R, p, np.array([a0 + da]), v_tol=1e-10)
    _, r1 = _reaction_resultant(model, st1, R, p, np.array([a0 + da]))
    measured = (r1 - r0) / da
    predicted = active.sum(axis=0)
    assert np.linalg.norm(measured) > 1.0  # N per unit activation (4.6 N; T_act 45 N): the wrap carries tension
    np.testing.assert_allclose(predicted, measured, rtol=0, atol=0.03 * np.linalg.norm(measured))


def test_a_straight_strip_touching_a_surface_adds_no_wrap_reaction_with_activation():
    # A straight strip whose middle row dips 20 um into a drum below it: the penalty pushes those nodes
    # out, but the fibres through them are straight, so activating the strip presses no harder on the drum.
    # (Splitting the reaction like the tension, R T_act / T(a), made that R grow ~100-fold per unit of
    # activation at a = 0.01: a slack muscle touching a wrap became a large force in the controller's basis.)
    r, depth = 0.04, 20e-6
    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (r, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    Y = r - depth
    mesh = loft_segment([[-0.05, Y, -0.005], [-0.05, Y, 0.005]], [[0.05, Y, -0.005], [0.05, Y, 0.005]], 3, 21)
    model = build_model([SegmentSpec("strip", mesh, thickness=THICK, wrap_surfaces=(0,))], surf)
    a = np.array([0.01])
    loads = membrane_loads(model, rest_state(model), R, p, a)
    assert len(loads.contact_node) >= 3 and np.linalg.norm(loads.contact_force.sum(axis=0)) > 1.0
    _, passive, active = wrap_reaction_split(model, loads, a)
    t_act = np.linalg.norm(loads.attached_active, axis=1).sum()
    assert np.linalg.norm(active.sum(axis=0)) < 1e-6 * t_act
    np.testing.assert_allclose(passive, loads.contact_force, atol=1e-12)
