"""Tracking springs: a bone's landmarks pulled towards their targets by zero-length springs with dampers.

The study tracked the scapula as a soft constraint: it duplicated the scapular landmarks, moved the
duplicates along the measured paths and joined each to its landmark on the bone by a spring, so the muscles
can move the scapula away from the tracking where that is cheaper for them, at the price of the springs'
force, a non-muscle load on the bone that the results must show. Here each sprung landmark P feels

    f_P = k (p_T − p_P) + c (v_T − v_P)

(``spring_forces``), the gradient of the energy ½ k ‖p_T − p_P‖² plus a linear damper, with T its target.

The springs' stiffness and damping are not fitted: :func:`spring_parameters` gives the n springs of a body
of mass m the natural frequency and damping ratio that the controller's tracking law asks of every landmark
(``ControllerSettings.pd_frequency_hz``, 10 Hz, and ``pd_damping_ratio``, 1: the bandwidth of voluntary arm
movement, below the membranes' modes), as springs holding the bone's own mass: k = m ω² / n, c = 2 ζ ω m / n.
For the scapula (0.50 kg, 4 landmarks): 495 N/m and 15.8 N s/m per landmark. They are explicit forces in
the plant's 1 ms step: h² k / m = 1e-3 for the scapula, far inside the explicit limit of 4.

>>> import numpy as np
>>> k, c = spring_parameters(0.5, 4, 10.0, 1.0)
>>> round(k, 1), round(c, 2)
(493.5, 15.71)
>>> round(float(spring_forces(np.zeros((1, 3)), np.zeros((1, 3)), np.array([[0.01, 0, 0]]), np.zeros((1, 3)), k, c)[0, 0]), 3)
4.935
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def spring_parameters(mass: float, n_springs: int, frequency_hz: float, damping_ratio: float
                      ) -> tuple[float, float]:
    """Stiffness k [N/m] and damping c [N s/m] of each of ``n_springs`` equal springs that, together, hold
    a body of ``mass`` [kg] at the natural frequency ``frequency_hz`` with the damping ratio ``damping_ratio``.

    Raises:
        ValueError: a non-positive mass, count or frequency, or a negative damping ratio.
    """
    if not (mass > 0 and n_springs > 0 and frequency_hz > 0 and damping_ratio >= 0):
        raise ValueError(f"spring parameters need mass > 0, n_springs > 0, frequency > 0 and damping ratio >= 0; "
                         f"got {mass}, {n_springs}, {frequency_hz}, {damping_ratio}")
    omega = 2.0 * math.pi * frequency_hz
    return mass * omega**2 / n_springs, 2.0 * damping_ratio * omega * mass / n_springs


def spring_forces(p_WP: ArrayLike, v_WP: ArrayLike, p_WT: ArrayLike, v_WT: ArrayLike, stiffness: ArrayLike,
                  damping: ArrayLike) -> NDArray[np.float64]:
    """(n, 3) force of each spring on its bone point P [N], world: k (p_T − p_P) + c (v_T − v_P).

    Args:
        p_WP, v_WP: (n, 3) the landmarks on the bone, and their velocities [m, m/s].
        p_WT, v_WT: (n, 3) their targets and the targets' velocities [m, m/s].
        stiffness, damping: k [N/m] and c [N s/m], scalars or (n,).
    """
    k = np.asarray(stiffness, dtype=float).reshape(-1, 1) if np.ndim(stiffness) else float(stiffness)
    c = np.asarray(damping, dtype=float).reshape(-1, 1) if np.ndim(damping) else float(damping)
    return (k * (np.asarray(p_WT, dtype=float) - np.asarray(p_WP, dtype=float))
            + c * (np.asarray(v_WT, dtype=float) - np.asarray(v_WP, dtype=float)))


def spring_energy(p_WP: ArrayLike, p_WT: ArrayLike, stiffness: ArrayLike) -> float:
    """The springs' elastic energy ½ Σ k ‖p_T − p_P‖² [J] (``spring_forces`` at zero velocity is its
    negative gradient with respect to p_P)."""
    d = np.asarray(p_WT, dtype=float) - np.asarray(p_WP, dtype=float)
    return float(0.5 * np.sum(np.asarray(stiffness, dtype=float) * np.einsum("ij,ij->i", d, d)))
