"""The activation basis: muscle forces on bodies, affine in the activations.

At a fixed state the forces a muscle model applies on the bones are affine in
the activations (DESIGN §4): ``F(a) = F_passive + sum_i a_i F_i``. Muscle systems
output this basis; the inverse-dynamics controller maps it to generalized forces.
Forces are spatial forces ``F_Bo_W`` on each body B, at the body origin Bo,
expressed in the world W, stored as ``[torque(3), force(3)]`` rows (Drake's
``SpatialForce`` order).

>>> import numpy as np
>>> basis = ActivationBasis(
...     segment_names=("flexor", "extensor"),
...     body_indices=(1,),
...     passive_F_Bo_W=np.zeros((1, 6)),
...     active_F_Bo_W=np.array([[[0, 0, 2.0, 0, 0, 0]], [[0, 0, -3.0, 0, 0, 0]]]),
... )
>>> float(basis.forces(np.array([0.5, 1.0]))[0, 2])
-2.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shoulder_drake.skeleton.vectors import cross3


@dataclass(frozen=True)
class ActivationBasis:
    """Muscle spatial forces on bodies, passive + per unit activation.

    Attributes:
        segment_names: the S segments whose activations the basis is for.
        body_indices: the B bodies (Drake ``BodyIndex`` as int) the forces act on.
        passive_F_Bo_W: (B, 6) passive forces (activation zero), ``[torque, force]`` at Bo, in W (N m, N).
        active_F_Bo_W: (S, B, 6) forces per unit activation of each segment.
    """

    segment_names: tuple[str, ...]
    body_indices: tuple[int, ...]
    passive_F_Bo_W: np.ndarray
    active_F_Bo_W: np.ndarray

    def __post_init__(self) -> None:
        S, B = len(self.segment_names), len(self.body_indices)
        if np.shape(self.passive_F_Bo_W) != (B, 6) or np.shape(self.active_F_Bo_W) != (S, B, 6):
            raise ValueError(
                f"basis shapes: passive {np.shape(self.passive_F_Bo_W)} (expected {(B, 6)}), "
                f"active {np.shape(self.active_F_Bo_W)} (expected {(S, B, 6)})"
            )

    def forces(self, activations: np.ndarray) -> np.ndarray:
        """(B, 6) spatial forces at the given activations (S,)."""
        return self.passive_F_Bo_W + np.tensordot(np.asarray(activations, dtype=float), self.active_F_Bo_W, axes=1)

    @classmethod
    def empty(cls, segment_names: tuple[str, ...] = ()) -> "ActivationBasis":
        return cls(tuple(segment_names), (), np.zeros((0, 6)), np.zeros((len(segment_names), 0, 6)))


def wrap_reactions_per_activation(contact_force: np.ndarray, contact_normal: np.ndarray,
                                  active_normal: np.ndarray, segment: np.ndarray, node: np.ndarray,
                                  activations: np.ndarray, tension_active: np.ndarray
                                  ) -> tuple[np.ndarray, np.ndarray]:
    """Each wrap contact's reaction on its surface, split into a passive part and a part per unit
    activation of the contact node's segment.

    A contact node pressed onto a frictionless surface is held there, quasi-statically, by the normal part
    of its own elastic force: the penalty reaction balances n . (g_pas + a g_act), with g_act the node's
    elastic force per unit activation at the current shape. So a unit of activation adds the reaction
    -max(-n . g_act, 0) n on the surface (the activation's part pushes, never pulls: a node the activation
    would lift off keeps the reaction it has). A node on two surfaces at once shares its push between them:
    the multipliers λ >= 0 of g_act + λ_1 n_1 + λ_2 n_2 = 0 projected on the two normals (n_i . g_act =
    -λ_i - c λ_j, c = n_1 . n_2; one surface alone where the other would pull), so it is not counted twice.
    Node by node this is the wrap pressure of the activated fibres over the node. Its resultant per segment
    is bounded by the segment's end forces per unit activation, T_act (a wrap's resultant in equilibrium,
    2 T sin(θ/2), is at most the sum of its end forces), and scaled down to it where a crumpled shape would
    give more. The rest of the reaction the membranes have now is passive, so at the activations they were
    stepped with the split is exact. That passive rest can pull (where a node presses less than the
    activation's part, e.g. in a transient): the basis is exact at those activations and linear about them.

    It replaces splitting a segment's resultant like its tension, R T_act / (T_pas + a T_act), which agrees
    with it where the muscle is taut and in contact but blows up for a slack one: one node of a slack
    deltoid touching its wrap (2.9 N) became ~1.5 kN per unit activation for a single step (9 x 17 mesh,
    at 1.603 s of the intact raise), where this split gives ~0.2 kN, steady over the steps.

    Args:
        contact_force: (C, 3) each contact's reaction on its surface [N], world.
        contact_normal: (C, 3) the surface's outward unit normal at the contact, world.
        active_normal: (C,) -n . g_act [N per unit activation] (``MembraneLoads.contact_active_normal``).
        segment: (C,) the contact node's segment.
        node: (C,) the contact node (a node in two contacts appears twice; at most twice).
        activations: (S,) the activations the membranes were stepped with.
        tension_active: (S,) summed attached-node force magnitudes per unit activation [N].

    Returns:
        (passive, active), each (C, 3) [N, N per unit activation], with
        ``passive + activations[segment] active = contact_force``.

    >>> n = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])   # two nodes on a floor, normal +y
    >>> f = np.array([[0.0, -3.0, 0.0], [0.0, -1.0, 0.0]])  # pressing it with 3 N and 1 N
    >>> passive, active = wrap_reactions_per_activation(f, n, np.array([4.0, -2.0]), np.array([0, 0]),
    ...                                                 np.array([0, 1]), np.array([0.5]), np.array([100.0]))
    >>> active[:, 1].tolist(), passive[:, 1].tolist()   # the second would lift off: it stays passive
    ([-4.0, -0.0], [-1.0, -1.0])
    """
    f = np.asarray(contact_force, float).reshape(-1, 3)
    n = np.asarray(contact_normal, float).reshape(-1, 3)
    seg = np.asarray(segment, dtype=int)
    t_act = np.asarray(tension_active, float)
    a = np.broadcast_to(np.asarray(activations, float), t_act.shape)
    active_normal = np.asarray(active_normal, float)
    push = _shared_push(np.asarray(node, dtype=int), n, active_normal, np.maximum(active_normal, 0.0))
    active = -push[:, None] * n
    resultant = np.linalg.norm(np.stack([np.bincount(seg, active[:, k], minlength=len(t_act))
                                         for k in range(3)], axis=1), axis=1)
    scale = np.where(resultant > t_act, t_act / np.where(resultant > 0, resultant, 1.0), 1.0)
    active *= scale[seg][:, None]
    return f - a[seg][:, None] * active, active


def _shared_push(node: np.ndarray, n: np.ndarray, active_normal: np.ndarray, push: np.ndarray) -> np.ndarray:
    """``push`` (C,) with the contacts of nodes in two contacts replaced by the multipliers λ >= 0 that
    share the node's push between its two surfaces (:func:`wrap_reactions_per_activation`)."""
    order = np.argsort(node, kind="stable")
    twin = np.flatnonzero(node[order][1:] == node[order][:-1])
    if len(twin) == 0:
        return push
    i, j = order[twin], order[twin + 1]
    c = np.einsum("ck,ck->c", n[i], n[j])
    ai, aj = active_normal[i], active_normal[j]
    det = 1.0 - c * c
    parallel = det < 1e-9  # one normal twice: the node's push once, shared equally
    safe = np.where(parallel, 1.0, det)
    li = np.where(parallel, 0.5 * np.maximum(ai, 0.0), (ai - c * aj) / safe)
    lj = np.where(parallel, 0.5 * np.maximum(aj, 0.0), (aj - c * ai) / safe)
    # where one multiplier would pull, the node presses on the other surface alone
    li, lj = np.where(lj < 0, np.maximum(ai, 0.0), li), np.where(li < 0, np.maximum(aj, 0.0), lj)
    li, lj = np.maximum(li, 0.0), np.maximum(lj, 0.0)
    out = push.copy()
    out[i], out[j] = li, lj
    return out


def point_force_to_spatial(p_BoP_W: np.ndarray, f_P_W: np.ndarray) -> np.ndarray:
    """Spatial forces ``[p x f, f]`` at Bo of point forces f applied at points P.

    Args:
        p_BoP_W: (..., 3) positions of the application points relative to Bo, in W (m).
        f_P_W: (..., 3) the forces (N), in W.

    Returns:
        (..., 6) spatial forces at Bo, in W.
    """
    return np.concatenate([cross3(p_BoP_W, f_P_W), f_P_W], axis=-1)


def externally_applied_forces(basis: ActivationBasis, activations: np.ndarray) -> list:
    """The basis' forces at ``activations`` as Drake ``ExternallyAppliedSpatialForce``s (one per body, at
    its origin, in the world) for the plant's ``applied_spatial_force`` input."""
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.multibody.tree import BodyIndex

    F = basis.forces(activations)
    forces = []
    for k, index in enumerate(basis.body_indices):
        ext = ExternallyAppliedSpatialForce()
        ext.body_index = BodyIndex(int(index))
        ext.p_BoBq_B = np.zeros(3)
        ext.F_Bq_W = SpatialForce(F[k, :3], F[k, 3:])
        forces.append(ext)
    return forces
