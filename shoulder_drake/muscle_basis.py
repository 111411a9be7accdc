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


def wrap_reaction_shares(tension_passive: np.ndarray, tension_active: np.ndarray, activations: np.ndarray,
                         reaction_N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How each segment's wrap reactions split into the passive basis and the basis per unit activation.

    A frictionless wrap presses on its surface in proportion to the tension over it, so the reactions
    follow the tension T(a) = T_pas + a T_act: at the activations a the membranes were stepped with they
    are exactly the penalty reactions R, and a unit of activation adds R T_act / T(a). Only the part of
    R the tension can carry follows it, though: in equilibrium the resultant of a membrane's wrap
    reactions is at most the sum of its end forces (2 T sin(θ/2) ≤ 2 T for a wrap angle θ; T here is the
    summed attached-node force magnitude of both ends, i.e. 2 T). A resultant beyond it is no tension
    effect but a transient (nodes that overshot into the surface) and stays with the state. Without this
    cap a slack muscle (T_pas ≈ 0) gave R / a per unit activation: at a = 0.08 the teres minor's 15 nodes
    hitting its wrap became 4.6 kN per unit activation for one step (measured, 9 x 17 mesh), and the QP
    co-activated every muscle.

    Args:
        tension_passive, tension_active: (S,) summed attached-node force magnitudes, passive and per unit
            activation [N].
        activations: (S,) the activations the membranes were stepped with.
        reaction_N: (S,) magnitude of the resultant of each segment's wrap reactions [N].

    Returns:
        (share_passive, share_active), each (S,): a segment's reaction R enters the basis as
        ``share_passive R`` (passive) and ``share_active R`` (per unit activation), with
        ``share_passive + a share_active = 1`` and ``share_active |R| <= T_act``.

    >>> sp, sa = wrap_reaction_shares(np.array([0.0, 0.0]), np.array([100.0, 100.0]), np.array([0.5, 0.5]),
    ...                               np.array([30.0, 200.0]))
    >>> sa.round(3).tolist(), (sp + 0.5 * sa).tolist()   # the second: 200 N > T = 50 N, capped
    ([2.0, 0.5], [1.0, 1.0])
    """
    t_pas, t_act = np.asarray(tension_passive, float), np.asarray(tension_active, float)
    a, r = np.asarray(activations, float), np.asarray(reaction_N, float)
    t_now = t_pas + a * t_act
    follow = np.where(r > t_now, t_now / np.where(r > 0, r, 1.0), 1.0)  # the part the tension can carry
    share_active = np.where(t_now > 0, follow * t_act / np.where(t_now > 0, t_now, 1.0), 0.0)
    return 1.0 - a * share_active, share_active


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (``np.cross`` without its per-call overhead).

    >>> cross3(np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]])).tolist()
    [[0.0, 0.0, 1.0]]
    """
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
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
