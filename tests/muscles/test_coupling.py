"""The implicit membrane-bone coupling (shoulder_drake.muscles.coupling, systems/membrane_coupling.py).

Numerics on a single strip: the attachment stiffness against finite differences of the attached nodes'
forces, and the lines against the blocks they stand for. Drake: the plant carries a line as the force
−k h (e·(v⁺ − v)) e, checked on a one-body plant against the closed form and the controller's numerics.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    ExternallyAppliedSpatialForce,
)
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from shoulder_drake.control.plant_step import velocity_prediction
from shoulder_drake.muscles.coupling import (
    LINES_PER_BODY,
    CouplingLines,
    CouplingModel,
    _zero_diagonal_basis,
    attachment_stiffness,
    coupling_lines,
    per_body_lines,
)
from shoulder_drake.muscles.element_forces import internal_forces
from shoulder_drake.muscles.membranes import SegmentSpec, build_model, rest_state
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.muscles.wrap import WrapSet
from shoulder_drake.systems.membrane_coupling import MembraneCoupling

H = 1e-3


def _strip(beta: float = 0.0, fibre_lines: bool = True):
    """A 10 cm strip, fibres along x, origin row on body 1 and insertion row on body 2, stretched 4 % with
    a little shear so no block is diagonal."""
    mesh = loft_segment([[0, 0, 0], [0, 0, 0.02]], [[0.1, 0, 0], [0.1, 0, 0.02]], 3, 6)
    model = build_model([SegmentSpec("strip", mesh, thickness=0.01)], WrapSet.from_surfaces([]),
                        settings=MembraneSettings(beta=beta, fibre_lines=fibre_lines))
    x = rest_state(model).x.copy()
    x[:, 0] *= 1.04
    x[:, 1] += 0.05 * x[:, 0] + 0.1 * x[:, 2] * x[:, 0] / 0.1
    body = np.where(model.attached_end == 0, 1, 2)
    return model, x, body


@pytest.mark.parametrize("activation", [0.0, 0.6])
def test_attachment_stiffness_is_the_derivative_of_the_attached_forces_under_rigid_translation(activation):
    # Element-local fibre law: with fibre lines (the default) the fibre law acts through each line's mean
    # stretch, whose coupling between elements the step's stiffness keeps only in its diagonal blocks
    # (membrane_fem.evaluate), and so does this one; the lines' case is checked apart below.
    model, x, body = _strip(fibre_lines=False)
    a = np.array([activation])
    K = CouplingModel(model, body).attachment_stiffness(x, a, H, stiffness="exact", symmetric=False)
    A = model.attached
    eps = 1e-7
    for b in (1, 2):
        moving = A[body == b]
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = eps
            xp, xm = x.copy(), x.copy()
            xp[moving] += dx
            xm[moving] -= dx
            dfdt = (internal_forces(model.elements, xp, a)[A] - internal_forces(model.elements, xm, a)[A]) / (2 * eps)
            rows = body == b
            np.testing.assert_allclose(K[rows, :, k], -dfdt[rows], rtol=2e-5, atol=1e-6 * np.abs(K).max())
    assert np.abs(K).max() > (1e2 if activation else 1.0)  # N/m (passive: the matrix only at 4 %): not vacuous
    # the step's PSD stiffness: the same in the fibres' direction, where the strip is in tension
    K_psd = attachment_stiffness(model, x, a, H, body)
    np.testing.assert_allclose(K_psd[:, 0, 0], 0.5 * (K + K.transpose(0, 2, 1))[:, 0, 0], rtol=0.05)


def test_attachment_stiffness_with_fibre_lines_is_the_steps_stiffness_at_the_attachments():
    """With fibre lines the blocks are those of the membranes' own step matrix (muscles.integrator.step
    assembles the same per-element stiffness), and close to the derivative: the line-mean coupling
    between a row's nodes is what they leave out (here 11 % of one entry)."""
    from shoulder_drake.muscles.element_forces import evaluate
    from shoulder_drake.muscles.elements import line_stretch

    model, x, body = _strip()
    a = np.array([0.6])
    K = CouplingModel(model, body).attachment_stiffness(x, a, H, stiffness="exact", symmetric=False)
    ev = evaluate(model.elements, x, a, stiffness="exact", energy=False)
    N = model.n_nodes
    K_full = np.zeros((3 * N, 3 * N))
    for e, tri in enumerate(model.elements.tris):
        dofs = (3 * tri[:, None] + np.arange(3)).ravel()
        K_full[np.ix_(dofs, dofs)] += ev.stiffness_soa[:, :, e]
    A = model.attached
    for n, P in enumerate(A):
        same = A[body == body[n]]
        cols = (3 * same[:, None] + np.arange(3)).ravel()
        block = K_full[3 * P:3 * P + 3, cols].reshape(3, len(same), 3).sum(axis=1)
        np.testing.assert_allclose(K[n], block, rtol=1e-10, atol=1e-9 * np.abs(block).max())
    eps = 1e-7
    moving = A[body == 1]
    xp, xm = x.copy(), x.copy()
    xp[moving, 0] += eps
    xm[moving, 0] -= eps
    dfdt = (internal_forces(model.elements, xp, a)[A] - internal_forces(model.elements, xm, a)[A]) / (2 * eps)
    np.testing.assert_allclose(K[body == 1, :, 0], -dfdt[body == 1], rtol=0.15, atol=0.02 * np.abs(K).max())
    assert line_stretch(model.elements, x).min() > 1.03


def test_attachment_stiffness_folds_in_the_fibre_damping_as_the_membrane_step_does():
    model, x, body = _strip(beta=1e-3)
    plain, _, _ = _strip(beta=0.0)
    a = np.array([0.6])
    K_damped = attachment_stiffness(model, x, a, H, body)
    K_plain = attachment_stiffness(plain, x, a, H, body)
    # beta / h = 1: the axial fibre stiffness counted twice along the fibres (x), not across them
    assert np.all(K_damped[:, 0, 0] > 1.5 * K_plain[:, 0, 0])
    np.testing.assert_allclose(K_damped[:, 2, 2], K_plain[:, 2, 2], rtol=1e-9)


def test_unlumped_lines_are_the_positive_eigen_directions_of_each_block():
    model, x, body = _strip()
    a = np.array([0.6])
    K = attachment_stiffness(model, x, a, H, body)
    lines = coupling_lines(model, x, np.zeros_like(x), a, H, body, lump=False, min_line_mass=0.0)
    A = model.attached
    for n, node in enumerate(A):
        sel = np.flatnonzero(np.all(lines.p_WP == x[node], axis=1))
        rebuilt = np.einsum("l,li,lj->ij", lines.stiffness[sel], lines.e_W[sel], lines.e_W[sel])
        w, V = np.linalg.eigh(K[n])
        psd = (V * np.maximum(w, 0)) @ V.T
        np.testing.assert_allclose(rebuilt, psd, atol=1e-9 * np.abs(K[n]).max())
    np.testing.assert_allclose(np.linalg.norm(lines.e_W, axis=1), 1.0)


def test_lumped_lines_keep_each_attachments_translational_and_rotational_stiffness():
    model, x, body = _strip()
    a = np.array([0.6])
    K = attachment_stiffness(model, x, a, H, body)
    v = np.zeros_like(x)
    v[model.attached[body == 2]] = [0.1, -0.2, 0.3]  # the insertion's bone translating
    lines = coupling_lines(model, x, v, a, H, body)
    assert len(lines) <= 12  # two attachments, two halves each, up to three directions each
    for b in (1, 2):
        sel = lines.body == b
        rebuilt = np.einsum("l,li,lj->ij", lines.stiffness[sel], lines.e_W[sel], lines.e_W[sel])
        total = K[body == b].sum(axis=0)
        np.testing.assert_allclose(rebuilt, total, rtol=1e-6, atol=1e-6 * np.abs(total).max())  # the blocks are PSD here
        row = x[model.attached[body == b]]
        assert np.all(lines.p_WP[sel] >= row.min(axis=0) - 1e-12) and np.all(lines.p_WP[sel] <= row.max(axis=0) + 1e-12)
        # two points across the row (its 2 cm width, z): a rotational stiffness about the row's centre
        assert np.ptp(lines.p_WP[sel][:, 2]) > 0.005
        c = row.mean(axis=0)
        r = lines.p_WP[sel] - c
        u = np.cross(r, lines.e_W[sel])  # moment arm of each line about the centre, for a rotation about x
        assert np.sum(lines.stiffness[sel] * u[:, 0] ** 2) > 0.0
    np.testing.assert_allclose(lines.v_WP[lines.body == 2], [[0.1, -0.2, 0.3]] * int(np.sum(lines.body == 2)))
    skipped = coupling_lines(model, x, v, a, H, body, skip_bodies=(1,))
    assert set(skipped.body.tolist()) == {2}


def test_coupling_model_reuses_its_index_maps_and_gives_the_same_lines():
    model, x, body = _strip()
    a = np.array([0.3])
    cm = CouplingModel(model, body)
    one = cm.lines(x, np.zeros_like(x), a, H)
    two = coupling_lines(model, x, np.zeros_like(x), a, H, body)
    np.testing.assert_allclose(one.stiffness, two.stiffness)
    np.testing.assert_allclose(one.e_W, two.e_W)


def test_line_force_acts_on_the_velocity_change_only():
    lines = CouplingLines(np.array([3]), np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.array([2e4]),
                          np.array([[0.5, 0.0, 0.2]]), np.zeros((1, 3)))
    np.testing.assert_allclose(lines.force([[0.5, 0.0, 0.2]], H), 0.0)  # steady motion: no drag
    np.testing.assert_allclose(lines.force([[9.0, 0.0, 0.25]], H), [[0.0, 0.0, -2e4 * H * 0.05]])


def _random_lines(n: int, bodies=(1, 2, 3), seed: int = 0):
    """Random lines on rigid bodies: each line's point velocity from its body's random twist."""
    rng = np.random.default_rng(seed)
    body = rng.choice(bodies, n)
    p = rng.normal(size=(n, 3)) * 0.05 + [0.1, -0.2, 0.15]
    e = rng.normal(size=(n, 3))
    e /= np.linalg.norm(e, axis=1)[:, None]
    k = rng.uniform(1e3, 1e5, n)
    twist = {b: (rng.normal(size=3), rng.normal(size=3)) for b in bodies}
    v = np.array([twist[b][1] + np.cross(twist[b][0], p[i]) for i, b in enumerate(body)])
    return CouplingLines(body, p, e, k, v), twist


def _spatial(lines: CouplingLines, b: int):
    """The 6 x 6 stiffness Σ k l lᵀ and known force Σ k l (e·v) of the lines on body b, l = (p × e, e)."""
    s = lines.body == b
    l = np.concatenate([np.cross(lines.p_WP[s], lines.e_W[s]), lines.e_W[s]], axis=1)
    K = np.einsum("n,ni,nj->ij", lines.stiffness[s], l, l)
    return K, l.T @ (lines.stiffness[s] * np.einsum("nk,nk->n", lines.e_W[s], lines.v_WP[s]))


@pytest.mark.parametrize("n", [1, 2, 5, 40])
def test_per_body_lines_are_the_same_spatial_stiffness_and_force_with_at_most_six_per_bone(n):
    lines, twist = _random_lines(n)
    fewer = per_body_lines(lines)
    for b in np.unique(lines.body):
        m = int(np.sum(lines.body == b))
        assert np.sum(fewer.body == b) == min(m, LINES_PER_BODY)  # the rank of the bone's stiffness
        K0, f0 = _spatial(lines, b)
        K1, f1 = _spatial(fewer, b)
        np.testing.assert_allclose(K1, K0, rtol=0, atol=1e-12 * np.abs(K0).max())
        np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-12 * np.abs(f0).max())
        s = fewer.body == b
        w, v = twist[b]
        v_bone = v + np.cross(w, fewer.p_WP[s])  # along e what counts; all of it when K has full rank
        np.testing.assert_allclose(np.einsum("nk,nk->n", fewer.e_W[s], fewer.v_WP[s]),
                                   np.einsum("nk,nk->n", fewer.e_W[s], v_bone), atol=1e-12)
        if m >= LINES_PER_BODY:
            np.testing.assert_allclose(fewer.v_WP[s], v_bone, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(fewer.e_W, axis=1), 1.0)
    assert np.all(fewer.stiffness > 0)
    assert set(fewer.body.tolist()) == set(lines.body.tolist())


def test_zero_diagonal_basis_is_orthogonal_and_zeroes_the_diagonal():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 6):
        C = rng.normal(size=(n, n))
        C = C + C.T
        C -= np.trace(C) / n * np.eye(n)
        Q = _zero_diagonal_basis(C)
        np.testing.assert_allclose(Q.T @ Q, np.eye(n), atol=1e-14)
        np.testing.assert_allclose(np.diag(Q.T @ C @ Q), 0.0, atol=1e-13 * np.abs(C).max())


def test_per_body_lines_of_the_strip_are_the_patch_lines_coupling():
    model, x, body = _strip()
    v = np.zeros_like(x)
    v[model.attached[body == 2]] = [0.1, -0.2, 0.3]
    a = np.array([0.6])
    patch = coupling_lines(model, x, v, a, H, body)
    fewer = coupling_lines(model, x, v, a, H, body, per_body=True)
    assert len(fewer) < len(patch)
    for b in (1, 2):
        K0, f0 = _spatial(patch, b)
        K1, f1 = _spatial(fewer, b)
        np.testing.assert_allclose(K1, K0, atol=1e-12 * np.abs(K0).max())
        np.testing.assert_allclose(f1, f0, atol=1e-12 * max(np.abs(f0).max(), 1.0))


# ------------------------------------------------------------------------------------------- Drake


def _one_body_plant(force_W: np.ndarray, p_BoBq_B: np.ndarray, n_slots: int = 1):
    """A free 0.4 kg body (inertia of a 5 cm sphere), a world-welded anchor, ``n_slots`` coupling slots (the
    coupling's ``slots`` attribute holds their ids), and a constant force at Bq."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, H)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    body = plant.AddRigidBody("bone", SpatialInertia.SolidSphereWithMass(0.4, 0.05))
    anchor = plant.AddRigidBody("anchor", SpatialInertia.SolidSphereWithMass(1.0, 0.05))
    plant.WeldFrames(plant.world_frame(), anchor.body_frame())
    slots = tuple(plant.AddDistanceConstraint(body, np.zeros(3), anchor, np.array([1.0, 0, 0]), 1.0, 1e-12, 0.0)
                  for _ in range(n_slots))
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = body.index()
    applied.p_BoBq_B = p_BoBq_B
    applied.F_Bq_W = SpatialForce(np.zeros(3), force_W)
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([applied])))
    builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    coupling = MembraneCoupling(plant, {int(body.index()): slots}, anchor)
    coupling.slots = slots
    return diagram, plant, body, coupling


def test_the_plant_carries_a_line_as_the_stiffness_of_the_velocity_change():
    """A line at the body's centre: the step gives m Δv = h f − k h² (e·Δv) e, so along e the velocity
    changes by h f/(m + k h²) and across it by h f/m; without the line by h f/m in every direction."""
    f = np.array([30.0, -10.0, 5.0])
    k, m = 1e5, 0.4  # h² k = 0.1 kg: well inside SAP's compliant (not near-rigid) regime
    e = np.array([0.0, 0.6, 0.8])
    diagram, plant, body, coupling = _one_body_plant(f, np.zeros(3))
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    v0 = np.array([0.3, 0.2, -0.1])
    plant.SetVelocities(pc, np.concatenate([np.zeros(3), v0]))
    p_WBo = plant.EvalBodyPoseInWorld(pc, body).translation()
    lines = CouplingLines(np.array([int(body.index())]), p_WBo[None], e[None], np.array([k]), v0[None], np.zeros((1, 3)))
    coupling.apply(pc, lines)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(H)
    dv = plant.GetVelocities(pc)[3:] - v0
    along = H * (f @ e) / (m + k * H * H)
    across = H * (f - (f @ e) * e) / m
    np.testing.assert_allclose(dv, along * e + across, rtol=1e-6, atol=1e-9)


def test_the_controllers_numerics_of_a_line_match_the_plant_step():
    f = np.array([-20.0, 40.0, 10.0])
    p_BoBq_B = np.array([0.02, 0.0, -0.01])  # off the centre: the line also turns the body
    k = 5e4
    e = np.array([0.8, 0.0, 0.6])
    diagram, plant, body, coupling = _one_body_plant(f, p_BoBq_B)
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    v = np.array([0.5, -1.0, 0.2, 0.3, 0.2, -0.1])
    plant.SetVelocities(pc, v)
    p_BP = np.array([0.03, 0.01, 0.0])
    X_WB = plant.EvalBodyPoseInWorld(pc, body)
    p_WP = X_WB.multiply(p_BP)
    J_P = plant.CalcJacobianTranslationalVelocity(pc, JacobianWrtVariable.kV, body.body_frame(), p_BP,
                                                  plant.world_frame(), plant.world_frame())
    lines = CouplingLines(np.array([int(body.index())]), p_WP[None], e[None], np.array([k]), (J_P @ v)[None],
                          p_BP[None])
    coupling.apply(pc, lines)
    # the controller's prediction (InverseDynamicsController._predict): rows g = −eᵀ J_P, gains h² k,
    # known force gᵀ k h (g v); the applied force and the bias as known forces
    M = plant.CalcMassMatrix(pc)
    J_q = plant.CalcJacobianTranslationalVelocity(pc, JacobianWrtVariable.kV, body.body_frame(), p_BoBq_B,
                                                  plant.world_frame(), plant.world_frame())
    tau = J_q.T @ f - plant.CalcBiasTerm(pc)
    g = -(e @ J_P)
    tau = tau + g * (k * H * (g @ v))
    v_pred, _ = velocity_prediction(M, v, H, tau, np.zeros((6, 0)), constraint_rows=g[None], constraint_gains=np.array([H * H * k]))
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(H)
    np.testing.assert_allclose(plant.GetVelocities(pc), v_pred, rtol=1e-6, atol=1e-8)
    # the line changed the step (the test is not vacuous)
    v_free, _ = velocity_prediction(M, v, H, J_q.T @ f - plant.CalcBiasTerm(pc), np.zeros((6, 0)))
    assert np.abs(v_free - v_pred).max() > 1e-3


def test_the_plant_steps_the_same_with_the_per_body_lines():
    """Twenty lines off the centre of one free body, and the at most six lines of per_body_lines in their
    place: SAP gives the same step (its constraints are linear in v⁺), with a quarter of the constraints."""
    f = np.array([-20.0, 40.0, 10.0])
    diagram, plant, body, coupling = _one_body_plant(f, np.array([0.02, 0.0, -0.01]), n_slots=20)
    v = np.array([0.5, -1.0, 0.2, 0.3, 0.2, -0.1])
    rng = np.random.default_rng(7)
    p_BP = rng.normal(size=(20, 3)) * 0.03
    e = rng.normal(size=(20, 3))
    e /= np.linalg.norm(e, axis=1)[:, None]
    k = rng.uniform(1e4, 1e5, 20)
    steps = []
    for per_body in (False, True):
        context = diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(context)
        plant.SetVelocities(pc, v)
        X_WB = plant.EvalBodyPoseInWorld(pc, body)
        V_WB = plant.EvalBodySpatialVelocityInWorld(pc, body)
        p_WP = X_WB.multiply(p_BP.T).T
        v_WP = V_WB.translational() + np.cross(V_WB.rotational(), p_WP - X_WB.translation())
        lines = CouplingLines(np.full(20, int(body.index())), p_WP, e, k, v_WP)
        if per_body:
            lines = per_body_lines(lines)
            assert len(lines) == LINES_PER_BODY
        lines = CouplingLines(lines.body, lines.p_WP, lines.e_W, lines.stiffness, lines.v_WP,
                              X_WB.inverse().multiply(lines.p_WP.T).T)
        coupling.apply(pc, lines)
        simulator = Simulator(diagram, context)
        simulator.AdvanceTo(H)
        steps.append(plant.GetVelocities(pc).copy())
    np.testing.assert_allclose(steps[1], steps[0], rtol=0, atol=1e-9)
    assert np.abs(steps[0] - v).max() > 1e-3  # the step is not trivial


def test_coupling_refuses_lines_on_bodies_without_enough_slots():
    diagram, plant, body, coupling = _one_body_plant(np.zeros(3), np.zeros(3))
    pc = plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())
    two = CouplingLines(np.array([int(body.index())] * 2), np.zeros((2, 3)), np.tile([1.0, 0, 0], (2, 1)),
                        np.array([1e3, 1e3]), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="only 1 constraint slots"):
        coupling.apply(pc, two)
    stray = CouplingLines(np.array([0]), np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.array([1e3]), np.zeros((1, 3)),
                          np.zeros((1, 3)))
    with pytest.raises(ValueError, match="without constraint slots"):
        coupling.apply(pc, stray)


def test_the_active_slots_are_the_lines_count_in_every_context_written():
    # Four slots on one bone; contexts written in turn with 3, 1, 4, 0 and 2 lines, a fresh context (all
    # slots active by default) and one switched off by deactivate_all in between: after each apply exactly
    # the first n slots of that context are active, whatever the other contexts were last given.
    diagram, plant, body, coupling = _one_body_plant(np.zeros(3), np.zeros(3), n_slots=4)
    slots = coupling.slots

    def lines(n):
        return CouplingLines(np.full(n, int(body.index())), np.zeros((n, 3)), np.tile([1.0, 0, 0], (n, 1)),
                             np.full(n, 1e3), np.zeros((n, 3)), np.zeros((n, 3)))

    contexts = [plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext()) for _ in range(3)]
    coupling.deactivate_all(contexts[2])
    for which, n in [(0, 3), (1, 3), (0, 1), (2, 1), (1, 4), (0, 4), (2, 0), (0, 0), (1, 2), (2, 2), (0, 2)]:
        coupling.apply(contexts[which], lines(n))
        status = [plant.GetConstraintActiveStatus(contexts[which], c) for c in slots]
        assert status == [k < n for k in range(4)], (which, n, status)


# ------------------------------------------------------------------------------------- the shoulder


def _run_frozen(scenario, motion, steps: int) -> np.ndarray:
    """Joint velocities (steps, nv) of ``scenario`` stepped from rest with its activations frozen at the
    static ones (activation time constants 1e9 s: the QP cannot change them), so what moves the bones is
    the membrane-bone coupling alone."""
    from shoulder_drake.study.diagram import build_scenario_diagram

    sd = build_scenario_diagram(scenario, motion=motion)
    simulator = sd.create_simulator()
    simulator.Initialize()
    plant_context = sd.model.plant.GetMyContextFromRoot(simulator.get_context())
    v = []
    for k in range(1, steps + 1):
        simulator.AdvanceTo(k * scenario.time_step_s)
        v.append(sd.model.plant.GetVelocities(plant_context).copy())
        if not np.all(np.isfinite(v[-1])) or np.abs(v[-1]).max() > 1e3:
            break
    return np.array(v)


def test_a_mesh_refined_along_the_fibres_stays_quiet():
    """6 x 17 nodes per segment (short, stiff elements at the attachments), activations frozen, 40 ms
    from rest, with the implicit coupling: the joint velocities' second difference over the last 20 ms
    stays small (measured 0.010 rad/s). It was 0.15 rad/s (and 1.1 rad/s with the explicit coupling)
    while wrap contacts could drop out of a step's contact set (tests/muscles/test_membranes.py,
    ``test_a_pressed_node_follows_a_receding_surface``); with that fixed the explicit coupling measured
    0.016 rad/s here too, so the difference between the two couplings is no longer tested at this mesh."""
    from shoulder_drake.control.settings import ControllerSettings
    from shoulder_drake.skeleton.model import build_model
    from shoulder_drake.study.preparation import prepare_motion
    from shoulder_drake.study.scenario import Scenario

    frozen = ControllerSettings(activation_time_constant=1e9, deactivation_time_constant=1e9)
    scenario = Scenario.from_name("intact", resolution=(6, 17), controller=frozen, raise_duration_s=0.3,
                                  peak_flexion_deg=25.0, hold_before_s=0.05)
    motion = prepare_motion(build_model(DiagramBuilder(), scenario), scenario)
    v = _run_frozen(scenario.replace(implicit_coupling=True), motion, 40)
    assert len(v) == 40 and np.all(np.isfinite(v))
    ringing = np.abs(np.diff(v, 2, axis=0)[len(v) // 2:]).max()
    assert ringing < 0.05, ringing


@pytest.mark.parametrize("tau", [0.0, 1e-3])
def test_contact_lines_carry_the_penalty_and_its_dissipation(tau):
    # A strip draped over a drum on body 3: the unlumped contact lines are k (1 + tau/h) n n^T per contact,
    # the dissipation k tau n.(v - v_S) acting on the bone's velocity change like a stiffness k tau / h.
    from shoulder_drake.muscles.integrator import settle
    from shoulder_drake.muscles.wrap import WrapSurface, depth_normal

    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (0.04, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-0.1, 0.03, -0.005], [-0.1, 0.03, 0.005]], [[0.1, 0.03, -0.005], [0.1, 0.03, 0.005]],
                        3, 16, surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    model = build_model([SegmentSpec("strip", mesh, thickness=0.01, wrap_surfaces=(0,))], surf,
                        settings=MembraneSettings(contact_dissipation_time=tau))
    a = np.array([0.5])
    st, _ = settle(model, rest_state(model), R, p, a, v_tol=1e-10)
    body = np.where(model.attached_end == 0, 1, 2)
    lines = CouplingModel(model, body, np.array([3]), lump=False, min_line_mass=0.0).lines(
        st.x, st.v, a, H, surfaces=(R, p))
    on_drum = lines.body == 3
    K = np.einsum("l,li,lj->ij", lines.stiffness[on_drum], lines.e_W[on_drum], lines.e_W[on_drum])
    depth, n = depth_normal(st.x[model.pair_node], model.pair_surface, model.surfaces, R, p)
    c = depth > 0
    assert c.sum() > 3
    expected = np.einsum("p,pi,pj->ij", model.pair_k[c] * (1 + tau / H), n[c], n[c])
    np.testing.assert_allclose(K, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_lines_from_the_loads_contacts_and_line_stretch_are_the_lines_found_afresh():
    # The system hands the lines the contacts and line stretch membrane_loads found at the same state (one
    # depth search and one line stretch per step, not three): the lines must be the same as found afresh,
    # on a strip pressed onto a drum on body 3 and on a skipped body.
    from shoulder_drake.muscles.elements import line_stretch
    from shoulder_drake.muscles.integrator import settle
    from shoulder_drake.muscles.loads import membrane_loads
    from shoulder_drake.muscles.wrap import WrapSurface

    surf = WrapSet.from_surfaces([WrapSurface("cylinder", (0.04, 0.05), "drum")])
    R, p = np.eye(3)[None], np.zeros((1, 3))
    mesh = loft_segment([[-0.1, 0.03, -0.005], [-0.1, 0.03, 0.005]], [[0.1, 0.03, -0.005], [0.1, 0.03, 0.005]],
                        3, 16, surfaces=surf, surface_ids=[0], R_WS=R, p_WS=p)
    model = build_model([SegmentSpec("strip", mesh, thickness=0.01, wrap_surfaces=(0,))], surf,
                        settings=MembraneSettings(contact_dissipation_time=1e-3))
    a = np.array([0.5])
    st, _ = settle(model, rest_state(model), R, p, a, max_steps=300)
    loads = membrane_loads(model, st, R, p, a)
    assert len(loads.contact_pair) > 3  # pressed on the drum: the contacts matter
    np.testing.assert_array_equal(loads.line_stretch, line_stretch(model.elements, st.x))
    body = np.where(model.attached_end == 0, 1, 2)
    for skip in ((), (3,)):
        coupling = CouplingModel(model, body, np.array([3]), skip_bodies=skip)
        afresh = coupling.lines(st.x, st.v, a, H, surfaces=(R, p))
        shared = coupling.lines(st.x, st.v, a, H, surfaces=(R, p), contacts=(loads.contact_pair, loads.contact_normal),
                                line_stretch_=loads.line_stretch)
        assert (3 in afresh.body) == (not skip)
        for field in ("body", "p_WP", "e_W", "stiffness", "v_WP"):
            np.testing.assert_array_equal(getattr(shared, field), getattr(afresh, field))
