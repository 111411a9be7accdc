"""Glenohumeral stability: the predicted joint reaction, affine in the activations, and the cone over the
glenoid outline that keeps it pointing into the glenoid (DESIGN §5, beyond the study).

A force F on the glenoid (in the glenoid frame G) whose ray from the head centre H meets the glenoid plane
inside the outline satisfies ``N @ F >= 0`` for every facet normal of the cone (:func:`glenoid_cone_normals`);
over the outline's convex hull that keeps the controller's problem a QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import Frame, JacobianWrtVariable, Joint
from scipy.spatial import ConvexHull

from shoulder_drake.control.plant_step import PlantStepModel, StepPrediction
from shoulder_drake.muscles.basis import ActivationBasis
from shoulder_drake.muscles.coupling import CouplingLines


@dataclass
class GlenoidStability:
    """What the GH stability constraint needs.

    Attributes:
        gh_joint: the glenohumeral joint (parent: scapula, child: humerus).
        glenoid_frame: frame G on the scapula (x outward normal).
        outline_yz: (n, 2) glenoid outline in G's (y, z) plane (m).
    """

    gh_joint: Joint
    glenoid_frame: Frame
    outline_yz: np.ndarray


def inset_hull(outline_yz: np.ndarray, margin: float) -> np.ndarray:
    """The outline's convex hull with every edge moved ``margin`` [m] inwards: (m, 2) vertices,
    counter-clockwise (the hull itself for ``margin`` = 0).

    Raises:
        ValueError: a negative margin, or one that leaves no polygon (as large as the hull's inradius).
    """
    if not margin >= 0:
        raise ValueError(f"stability margin must be non-negative, got {margin}")
    pts = np.asarray(outline_yz, dtype=float)
    ring = pts[ConvexHull(pts).vertices]  # counter-clockwise for 2-D hulls
    if margin == 0:
        return ring
    t = np.roll(ring, -1, axis=0) - ring
    n = np.column_stack([-t[:, 1], t[:, 0]]) / np.linalg.norm(t, axis=1, keepdims=True)  # inward (CCW ring)
    a = ring + margin * n  # a point of each moved edge line, direction t
    # vertex k of the inset: the moved lines of edges k-1 and k meet
    a0, t0, a1, t1 = np.roll(a, 1, axis=0), np.roll(t, 1, axis=0), a, t
    cross = t0[:, 0] * t1[:, 1] - t0[:, 1] * t1[:, 0]
    s = ((a1 - a0)[:, 0] * t1[:, 1] - (a1 - a0)[:, 1] * t1[:, 0]) / cross
    inset = a0 + s[:, None] * t0
    # a margin beyond the inradius turns edges around: their direction flips
    t_new = np.roll(inset, -1, axis=0) - inset
    if np.any(np.einsum("ij,ij->i", t_new, t) <= 0):
        raise ValueError(f"stability margin {margin * 1e3:.1f} mm leaves no glenoid area (the outline's hull is "
                         "narrower than twice that)")
    return inset


def glenoid_cone_normals(outline_yz: np.ndarray, p_GoH_G: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Facet normals of the cone from the head centre H through the glenoid outline.

    Args:
        outline_yz: (n, 2) outline in the glenoid plane (y, z), metres.
        p_GoH_G: (3,) the head centre in G (x > 0: on the outward side).
        margin: the cone goes through the outline's convex hull with its edges moved this far inwards [m]
            (:func:`inset_hull`).

    Returns:
        (m, 3) unit normals, one per hull edge, oriented so that ``N @ F >= 0`` inside.
    """
    p_GoH_G = np.asarray(p_GoH_G, dtype=float)
    if not p_GoH_G[0] > 0:
        raise ValueError("the head centre must lie on the outward side of the glenoid plane (x > 0)")
    ring = inset_hull(outline_yz, margin)
    u = np.column_stack([np.zeros(len(ring)), ring]) - p_GoH_G
    N = np.cross(u, np.roll(u, -1, axis=0))
    # orient inwards: the ray through the hull's centroid must satisfy N @ d >= 0
    d = np.array([0.0, *ring.mean(axis=0)]) - p_GoH_G
    N *= np.sign(N @ d)[:, None]
    return N / np.linalg.norm(N, axis=1, keepdims=True)


class JointReactionPrediction:
    """The GH reaction on the glenoid, in G, after the predicted step: c0 + C1 a [N], from Newton's law for
    the humerus subtree, f_joint = Σ m_b a_b − Σ m_b g − f_muscles.

    Args:
        model: the controller's plant-step model (its private context at the current state).
        stability: the joint and glenoid.
        margin: the cone's inset from the outline's hull [m] (``ControllerSettings.stability_margin_m``).
    """

    def __init__(self, model: PlantStepModel, stability: GlenoidStability, margin: float = 0.0) -> None:
        self.model = model
        self.stability = stability
        self.margin = float(margin)
        plant = model.plant
        self._subtree = [plant.get_body(b) for b in
                         plant.GetBodiesKinematicallyAffectedBy([stability.gh_joint.index()])]

    def affine(self, basis: ActivationBasis, step: StepPrediction, lines: CouplingLines | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """(c0 (3,), C1 (3, S)): the predicted reaction on the glenoid in G is c0 + C1 a.

        ``lines``: the membranes' implicit coupling lines the plant carries over the step; their forces on the
        humerus subtree, −k h e eᵀ (v_P⁺ − v_P) with v⁺ = v0 + P a, are affine in a too."""
        model = self.model
        plant, pc, h = model.plant, model.context, model.h
        world = plant.world_frame()
        kV = JacobianWrtVariable.kV
        v0, P, v = step.v0, step.P, step.v
        c0 = np.zeros(3)
        C1 = np.zeros((3, P.shape[1]))
        index_of = {int(b): k for k, b in enumerate(basis.body_indices)}
        for body in self._subtree:
            m = body.get_mass(pc)
            if m > 0:
                com = body.CalcCenterOfMassInBodyFrame(pc)
                J = plant.CalcJacobianTranslationalVelocity(pc, kV, body.body_frame(), com, world, world)
                bias = plant.CalcBiasTranslationalAcceleration(pc, kV, body.body_frame(), com, world, world).ravel()
                c0 += m * ((J @ (v0 - v)) / h + bias) - m * model.gravity
                C1 += m * (J @ P) / h
            k = index_of.get(int(body.index()))
            if k is not None:
                c0 -= basis.passive_F_Bo_W[k, 3:]
                C1 -= basis.active_F_Bo_W[:, k, 3:].T
            if lines is not None and len(lines):
                sel = np.flatnonzero(lines.body == int(body.index()))
                if len(sel):
                    J = plant.CalcJacobianTranslationalVelocity(pc, kV, body.body_frame(), lines.p_BP[sel].T, world,
                                                                world).reshape(len(sel), 3, -1)
                    e = lines.e_W[sel]
                    g = np.einsum("lk,lkn->ln", e, J)  # e·v_P = g v
                    F = -(lines.stiffness[sel] * h)[:, None] * e  # force per unit e·(v⁺ − v)
                    c0 -= F.T @ (g @ (v0 - v))
                    C1 -= F.T @ (g @ P)
        R_GW = self.stability.glenoid_frame.CalcPoseInWorld(pc).rotation().inverse().matrix()
        return -R_GW @ c0, -R_GW @ C1  # reaction on the glenoid = −(force of the joint on the humerus)

    def cone(self) -> np.ndarray:
        """The cone's facet normals at the current head position (:func:`glenoid_cone_normals`)."""
        s = self.stability
        p_GoH_G = s.gh_joint.frame_on_parent().CalcPose(self.model.context, s.glenoid_frame).translation()
        return glenoid_cone_normals(s.outline_yz, p_GoH_G, self.margin)
