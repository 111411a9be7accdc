"""The controller's model of one plant step: the next generalized velocities, affine in the activations.

The plant's SAP step is linearly implicit in its compliant constraints (ligaments, the last step's
contacts, the membranes' coupling lines) and in joint damping::

    A v⁺ = M v + h (τ_known + B a),   A = M + h D + Σ_c (h² k_c + h d_c) g_c g_cᵀ

so v⁺(a) = v0 + P a (:func:`velocity_prediction`). :class:`PlantStepModel` gathers the terms from the
plant itself: the ligaments' stiffness and damping from its distance constraints, the joints' damping,
gravity, and each contact's stiffness and dissipation time from the scene graph's proximity properties,
combined per pair as the plant does (stiffnesses in series, dissipation times added), so that a change of
``sdf/shoulder.sdf`` reaches the prediction.

>>> import numpy as np
>>> v0, P = velocity_prediction(np.diag([2.0]), np.array([0.0]), 0.1, np.array([0.5]), np.array([[1.0, -1.0]]))
>>> v0, P
(array([0.025]), array([[ 0.05, -0.05]]))
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
import scipy.linalg
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, Frame, JacobianWrtVariable

from shoulder_drake.muscles.basis import ActivationBasis
from shoulder_drake.muscles.coupling import CouplingLines

_KV = JacobianWrtVariable.kV


def velocity_prediction(M: np.ndarray, v: np.ndarray, h: float, tau_known: np.ndarray, B: np.ndarray, *,
                        damping: np.ndarray | None = None, constraint_rows: np.ndarray | None = None,
                        constraint_gains: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Affine map a ↦ v⁺ of one linearly implicit step.

    Args:
        M: (nv, nv) mass matrix.
        v: (nv,) current generalized velocities.
        h: time step (s).
        tau_known: (nv,) generalized forces that do not depend on a (gravity, bias −C v, passive muscle
            forces, the compliant constraints' forces at the current state), N or N m.
        B: (nv, S) generalized force per unit activation.
        damping: (nv,) diagonal joint damping, applied implicitly (−D v⁺).
        constraint_rows: (C, nv) Jacobians g_c of compliant constraints (ligament lengths, contact normals).
        constraint_gains: (C,) h² k_c + h d_c of each constraint (k stiffness N/m, d damping N s/m).

    Returns:
        v0 (nv,), P (nv, S) with v⁺ = v0 + P a.
    """
    A = np.array(M, dtype=float, copy=True)
    if damping is not None:
        A[np.diag_indices_from(A)] += h * np.asarray(damping)
    if constraint_rows is not None and len(constraint_rows):
        G = np.asarray(constraint_rows)
        A += G.T @ (np.asarray(constraint_gains)[:, None] * G)
    factor = scipy.linalg.cho_factor(A)
    rhs = np.column_stack([M @ v + h * tau_known, h * B])
    sol = scipy.linalg.cho_solve(factor, rhs)
    return sol[:, 0], sol[:, 1:]


@dataclass(frozen=True)
class ContactParameters:
    """A geometry pair's point contact as the plant's SAP step combines it.

    Attributes:
        stiffness: N/m, k_A k_B / (k_A + k_B) (the two geometries' ``point_contact_stiffness`` in series).
        dissipation_time: s, τ_A + τ_B (the two geometries' ``relaxation_time`` added).
    """

    stiffness: float
    dissipation_time: float


def contact_parameters(inspector, id_A, id_B) -> ContactParameters:
    """The combined point-contact parameters of geometries ``id_A`` and ``id_B`` from the scene graph's
    proximity properties (group "material"), as Drake's SAP combines them.

    Raises:
        ValueError: a geometry without ``point_contact_stiffness`` or ``relaxation_time``, named.
    """
    k, tau = [], []
    for gid in (id_A, id_B):
        props = inspector.GetProximityProperties(gid)
        name = inspector.GetName(gid)
        for prop, out in (("point_contact_stiffness", k), ("relaxation_time", tau)):
            if props is None or not props.HasProperty("material", prop):
                raise ValueError(f"collision geometry '{name}' has no material/{prop}: the controller's step "
                                 "prediction needs it (sdf/shoulder.sdf: <drake:proximity_properties>)")
            out.append(float(props.GetProperty("material", prop)))
    if math.isinf(k[0]) or math.isinf(k[1]):  # a rigid geometry: the other's stiffness (both rigid: rigid)
        stiffness = min(k)
    else:
        stiffness = k[0] * k[1] / (k[0] + k[1])
    return ContactParameters(stiffness, tau[0] + tau[1])


@dataclass(frozen=True)
class StepPrediction:
    """One prediction: v⁺ = v0 + P a.

    Attributes:
        v: (nv,) the current generalized velocities.
        v0: (nv,) the next velocities with all activations zero.
        P: (nv, S) their change per unit activation of each segment.
    """

    v: np.ndarray
    v0: np.ndarray
    P: np.ndarray


class PlantStepModel:
    """The plant's step, linearised in the activations, on a private plant context.

    Args:
        plant: the finalized, discrete plant.
        ligaments: ids of the plant's distance constraints that are ligaments (default: all of them).
        inspector: the scene graph's ``SceneGraphInspector``, needed to read contact parameters (a plant
            without collision geometry needs none).
    """

    def __init__(self, plant: MultibodyPlant, ligaments=None, inspector=None) -> None:
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.h = plant.time_step()
        if not self.h > 0:
            raise ValueError("the controller needs a discrete plant")
        self.nv = plant.num_velocities()
        self.damping = np.zeros(self.nv)
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            if joint.num_velocities():
                self.damping[joint.velocity_start(): joint.velocity_start() + joint.num_velocities()] = \
                    joint.default_damping_vector()
        ids = plant.GetConstraintIds() if ligaments is None else list(ligaments)
        self.ligaments = [plant.GetDistanceConstraintParams(self.context, cid) for cid in ids
                          if self._is_distance_constraint(cid)]
        self.gravity = plant.gravity_field().gravity_vector()
        self._inspector = inspector
        self._contact_parameters: dict = {}
        if inspector is not None:  # every collision geometry must carry what the prediction reads: say so now
            for body_index in range(plant.num_bodies()):
                for gid in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(body_index))):
                    contact_parameters(inspector, gid, gid)

    def _is_distance_constraint(self, cid) -> bool:
        try:
            self.plant.GetDistanceConstraintParams(self.context, cid)
            return True
        except Exception:
            return False

    def set_state(self, x: np.ndarray) -> np.ndarray:
        """Set the private context to the plant state ``x`` (nq + nv); returns v."""
        self.plant.SetPositionsAndVelocities(self.context, x)
        return x[self.plant.num_positions():]

    def contact(self, id_A, id_B) -> ContactParameters:
        """The parameters of a geometry pair (read once, then cached)."""
        key = (id_A, id_B)
        if key not in self._contact_parameters:
            if self._inspector is None:
                raise ValueError("the controller met a contact but was built without the scene graph's "
                                 "inspector, so it cannot read the contact's stiffness and dissipation")
            self._contact_parameters[key] = contact_parameters(self._inspector, id_A, id_B)
        return self._contact_parameters[key]

    def predict(self, v: np.ndarray, basis: ActivationBasis, lines: CouplingLines | None = None,
                contacts: ContactResults | None = None, applied=None) -> StepPrediction:
        """v⁺ = v0 + P a at the state last set (:meth:`set_state`), with the muscle ``basis``, the
        membranes' coupling ``lines`` and the last step's ``contacts`` implicit as in SAP, and ``applied``
        (a list of ``ExternallyAppliedSpatialForce``, e.g. tracking springs) as known forces."""
        plant, pc, h = self.plant, self.context, self.h
        world = plant.world_frame()
        M = plant.CalcMassMatrix(pc)
        tau = plant.CalcGravityGeneralizedForces(pc) - plant.CalcBiasTerm(pc)
        S = basis.active_F_Bo_W.shape[0]
        B = np.zeros((self.nv, S))
        for k, index in enumerate(basis.body_indices):
            frame = plant.get_body(BodyIndex(int(index))).body_frame()
            J = plant.CalcJacobianSpatialVelocity(pc, _KV, frame, np.zeros(3), world, world)
            tau += J.T @ basis.passive_F_Bo_W[k]
            B += J.T @ basis.active_F_Bo_W[:, k, :].T
        for F in applied or ():
            frame = plant.get_body(F.body_index).body_frame()
            J = plant.CalcJacobianSpatialVelocity(pc, _KV, frame, F.p_BoBq_B, world, world)
            tau += J.T @ F.F_Bq_W.get_coeffs()
        rows, gains = [], []
        for lig in self.ligaments:  # compliant distance constraints, implicit like SAP
            fA, fB = plant.get_body(lig.bodyA()).body_frame(), plant.get_body(lig.bodyB()).body_frame()
            p_P = plant.CalcPointsPositions(pc, fA, lig.p_AP(), world).ravel()
            p_Q = plant.CalcPointsPositions(pc, fB, lig.p_BQ(), world).ravel()
            d = p_Q - p_P
            length = np.linalg.norm(d)
            u = d / length
            g = u @ (plant.CalcJacobianTranslationalVelocity(pc, _KV, fB, lig.p_BQ(), world, world)
                     - plant.CalcJacobianTranslationalVelocity(pc, _KV, fA, lig.p_AP(), world, world))
            tau += g * (-lig.stiffness() * (length - lig.distance()))
            rows.append(g)
            gains.append(h * h * lig.stiffness() + h * lig.damping())
        # The membranes' implicit stiffness lines (systems/membrane_coupling.py): a distance constraint from
        # P to a world-fixed Q = P + ℓ e with d − d0 = h e·v_P = −h g v, so its force k (−(d − d0)) along g
        # and its gain h² k.
        if lines is not None and len(lines):
            G = np.zeros((len(lines), self.nv))
            for b in np.unique(lines.body):
                sel = np.flatnonzero(lines.body == b)
                frame = plant.get_body(BodyIndex(int(b))).body_frame()
                J = plant.CalcJacobianTranslationalVelocity(pc, _KV, frame, lines.p_BP[sel].T, world, world)
                G[sel] = -np.einsum("lk,lkn->ln", lines.e_W[sel], J.reshape(len(sel), 3, -1))
            tau += G.T @ (lines.stiffness * h * (G @ v))
            rows.extend(G)
            gains.extend(h * h * lines.stiffness)
        for g, force, gain in self._contact_terms(contacts, v):  # SAP's compliant, frictionless contact
            tau += g * force
            rows.append(g)
            gains.append(gain)
        v0, P = velocity_prediction(M, v, h, tau, B, damping=self.damping,
                                    constraint_rows=np.array(rows) if rows else None,
                                    constraint_gains=np.array(gains) if gains else None)
        return StepPrediction(v, v0, P)

    def _contact_terms(self, contacts: ContactResults | None, v: np.ndarray):
        """Per contact of the last step: its normal row ``g`` (separation velocity ``g v``), the normal force
        it carries at the current state before this step's velocity change, and its implicit gain. SAP's
        force is ``k (d − h gᵀv) − k (h + τ_d) gᵀv⁺`` with the penetration ``d`` at the last step's start:
        the constant part ``k (d − h gᵀv)``, the ``v⁺`` part implicit (gain h (h + τ_d) k). Taking the last
        step's *force* instead would count its dissipation once more, a damping the next step does not
        have (docs/findings.md, "controller")."""
        if contacts is None:
            return []
        h = self.h
        terms = []
        for i in range(contacts.num_point_pair_contacts()):
            info = contacts.point_pair_contact_info(i)
            pair = info.point_pair()
            p = info.contact_point()
            g = pair.nhat_BA_W @ (self._point_jacobian(info.bodyA_index(), p)
                                  - self._point_jacobian(info.bodyB_index(), p))
            depth_now = pair.depth - h * float(g @ v)
            if depth_now > 0:
                c = self.contact(pair.id_A, pair.id_B)
                terms.append((g, c.stiffness * depth_now, h * (h + c.dissipation_time) * c.stiffness))
        return terms

    def _point_jacobian(self, body_index, p_WP: np.ndarray) -> np.ndarray:
        plant, pc = self.plant, self.context
        frame = plant.get_body(body_index).body_frame()
        p_BP = plant.CalcPointsPositions(pc, plant.world_frame(), p_WP, frame).ravel()
        return plant.CalcJacobianTranslationalVelocity(pc, _KV, frame, p_BP, plant.world_frame(),
                                                       plant.world_frame())


class LandmarkKinematics:
    """Positions and translational Jacobians of tracked landmarks, one Drake call per body.

    Args:
        plant: the plant.
        frames: the landmarks, in order, as frames fixed to their bodies.
    """

    def __init__(self, plant: MultibodyPlant, frames: list[Frame]) -> None:
        self.plant = plant
        self.n = len(frames)
        groups: dict = {}
        for k, frame in enumerate(frames):
            body = frame.body()
            groups.setdefault(int(body.index()), (body.body_frame(), [], []))
            groups[int(body.index())][1].append(k)
            groups[int(body.index())][2].append(frame.GetFixedPoseInBodyFrame().translation())
        self._groups = [(bf, rows, np.array(pts).T) for bf, rows, pts in groups.values()]

    def evaluate(self, context) -> tuple[np.ndarray, list[np.ndarray]]:
        """Positions (L, 3) [m] and the (3, nv) Jacobians at the plant ``context``."""
        plant = self.plant
        world = plant.world_frame()
        p = np.zeros((self.n, 3))
        J_all = [None] * self.n
        for body_frame, rows, p_BQ in self._groups:
            p[rows] = plant.CalcPointsPositions(context, body_frame, p_BQ, world).T
            J = plant.CalcJacobianTranslationalVelocity(context, _KV, body_frame, p_BQ, world, world)
            for j, k in enumerate(rows):
                J_all[k] = J[3 * j: 3 * j + 3]
        return p, J_all
