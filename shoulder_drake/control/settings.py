"""Settings of the inverse-dynamics tracking controller (not model parameters; the same for every scenario).

The plant's own parameters (contact stiffness and dissipation, ligaments, joint damping, gravity) are not
settings: :mod:`shoulder_drake.control.plant_step` reads them from the plant and its scene graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Default tracking weights per landmark body (DESIGN §5: humerus high, scapula and clavicle lower). At 0.1
#: for the girdle the QP drove the light scapula and clavicle step by step and the activations chattered;
#: at 0.03 the scapula follows within ~1 cm (docs/findings.md, "controller").
DEFAULT_BODY_WEIGHTS = {"humerus": 1.0, "forearm_hand": 1.0, "scapula": 0.03, "clavicle": 0.03, "thorax": 0.0}

TRACKING_LAWS = ("pd", "chase")
#: How the effort and smoothness terms weight each segment's activation (``effort_weighting``).
EFFORT_WEIGHTINGS = ("max_isometric_force", "uniform")
#: The force per unit effort weight of the "max_isometric_force" weighting (N): a segment of this strength
#: costs w_a a². 1 kN is about the default model's mean segment strength (18.3 kN over 19 segments), so the
#: default w_a keeps the meaning it was chosen with (docs/findings.md, "controller").
EFFORT_FORCE_UNIT = 1000.0
SOLVERS = ("osqp", "clarabel")
#: How the scapula follows its landmarks' targets (``scapula_tracking``).
SCAPULA_TRACKINGS = ("qp", "springs")


@dataclass
class ControllerSettings:
    """Settings of the tracking controller.

    Attributes:
        landmark_weights: weight per landmark name (overrides ``body_weights``).
        body_weights: weight per body name for landmarks not listed in ``landmark_weights``.
        tracking: "pd" (default) or "chase" (DESIGN §5 allows either). "chase": the next-step landmark
            velocity target is ``v* = ṗ_target + (p_target − p)/T``. "pd": ``v* = ṗ + h (p̈_target +
            K_d (ṗ_target − ṗ) + K_p (p_target − p))`` with K_p = ω², K_d = 2ζω, the acceleration of a
            critically damped tracking error (a velocity demanded within one 1 ms step saturates the
            muscles and makes the activations chatter).
        pd_frequency_hz: ω/2π of the PD law: 10 Hz, above the bandwidth of a 2.5 s raise (< 1 Hz) and
            of voluntary arm movement (~5 Hz), below the membranes' own modes (> 50 Hz).
        pd_damping_ratio: ζ of the PD law.
        pd_max_position_error: m; the PD law's position error is clipped to this length (and the velocity
            error to ``pd_max_velocity_error``, m/s), so an unreachable target asks for a bounded
            acceleration.
        chase_time: T of the "chase" law (s); DESIGN §5: about 0.01 s.
        activation_weight: w_a, (m/s)² per unit activation², the preference for low activations (the
            static-optimisation criterion Σa²); 1e-3, the largest weight that keeps the humerus within
            ~3 mm of its target at rest (docs/findings.md, "controller").
        effort_weighting: "max_isometric_force" (default): the effort and smoothness terms weight each
            segment's activation² by its maximal isometric force F_i / ``EFFORT_FORCE_UNIT``, so a muscle
            costs the same however it is cut into segments (Σ F_i a_i²: strength-weighted, in the spirit of the
            energy-like, muscle-size-weighted criterion of Praagman et al. 2006, J Biomech 39:758; F ∝ PCSA,
            not volume). The total effort weight then scales with the model's total strength.
            "uniform": Σ a_i² (the earlier criterion, kept for comparison), where a muscle cut into two
            segments costs double.
        damping_weight: w_d, (m/s)² per unit activation change², smooths activations between steps.
        velocity_weight: w_v, (m/s)² per (rad/s)², on ‖v⁺ − v‖²: damps motions no landmark observes (the
            clavicle's spin about its own axis).
        activation_time_constant, deactivation_time_constant: s; first-order excitation-activation
            dynamics bound each step's activation to a_prev − h a_prev/τ_deact ≤ a ≤ a_prev + h (1 −
            a_prev)/τ_act (backward Euler for u ∈ [0, 1]). 10 and 40 ms: the Seth 2019 model's muscles
            (Millard2012, ThoracoscapularShoulderModel.osim). None disables them.
        solver: "osqp" or "clarabel" (never the automatic choice).
        control_period: s; None = the plant's time step.
        stability_constraint: keep the predicted GH reaction inside the glenoid cone (off in the study).
        stability_margin_m: m; the cone runs through the glenoid outline's convex hull with its edges moved
            this far inwards. The QP holds the predicted reaction on the cone's boundary where the constraint
            is active, and the plant's reaction must land inside the (non-convex) outline too: the hull
            exceeds the outline by up to 0.7 mm (two concave vertices of the default outline,
            sdf/glenoid_outline.csv), and the prediction misses the plant's reaction by at most 0.8 N of ~1.3 kN
            (intact, test mesh, measured), i.e. < 0.02 mm at the glenoid plane. 1 mm covers both; it
            shrinks the 31 × 27 mm glenoid by ~14 % of its area.
        scapula_tracking: "qp" (default): the scapular landmarks are terms of the QP's tracking objective
            (weight ``body_weights["scapula"]``), so the activations are chosen to make the scapula follow.
            "springs": as the study did, each scapular landmark is joined to its target by a zero-length
            spring with damper acting on the plant (:mod:`shoulder_drake.control.springs`; their stiffness
            from the scapula's mass and the PD law's ``pd_frequency_hz`` and ``pd_damping_ratio``), and the
            QP does not track the scapula: the muscles may move it away from its targets where that is
            cheaper, against the springs' force, a non-muscle load on the scapula that is logged.
    """

    landmark_weights: dict[str, float] = field(default_factory=dict)
    body_weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_BODY_WEIGHTS))
    tracking: str = "pd"
    pd_frequency_hz: float = 10.0
    pd_damping_ratio: float = 1.0
    pd_max_position_error: float = 0.01
    pd_max_velocity_error: float = 0.2
    chase_time: float = 0.01
    activation_weight: float = 1e-3
    effort_weighting: str = "max_isometric_force"
    damping_weight: float = 1e-6
    velocity_weight: float = 1e-7
    activation_time_constant: float = 0.01
    deactivation_time_constant: float = 0.04
    solver: str = "clarabel"
    control_period: float | None = None
    stability_constraint: bool = False
    stability_margin_m: float = 1e-3
    scapula_tracking: str = "qp"

    def __post_init__(self) -> None:
        if self.tracking not in TRACKING_LAWS:
            raise ValueError(f"controller setting 'tracking' must be 'pd' or 'chase', got {self.tracking!r}")
        if self.effort_weighting not in EFFORT_WEIGHTINGS:
            raise ValueError(f"controller setting 'effort_weighting' must be one of {', '.join(EFFORT_WEIGHTINGS)}, "
                             f"got {self.effort_weighting!r}")
        if self.scapula_tracking not in SCAPULA_TRACKINGS:
            raise ValueError(f"controller setting 'scapula_tracking' must be 'qp' or 'springs', "
                             f"got {self.scapula_tracking!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"controller setting 'solver' must be 'osqp' or 'clarabel', got {self.solver!r}")
        for name in ("chase_time", "pd_frequency_hz", "pd_damping_ratio", "pd_max_position_error",
                     "pd_max_velocity_error"):
            if not getattr(self, name) > 0:
                raise ValueError(f"controller setting '{name}' must be positive")
        if self.control_period is not None and not self.control_period > 0:
            raise ValueError("controller setting 'control_period' must be positive (or left out: the plant's step)")
        for name in ("activation_weight", "damping_weight", "velocity_weight", "stability_margin_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"controller setting '{name}' must be non-negative")

    def effort_scale(self, max_isometric_forces) -> "np.ndarray":
        """(S,) the weight of each segment's activation in the effort and smoothness terms."""
        F = np.asarray(max_isometric_forces, dtype=float)
        if self.effort_weighting == "uniform":
            return np.ones(len(F))
        if not np.all(np.isfinite(F) & (F > 0)):
            raise ValueError(f"effort weighting 'max_isometric_force' needs positive maximal isometric forces, got {F}")
        return F / EFFORT_FORCE_UNIT

    def landmark_weight(self, name: str, body_name: str) -> float:
        """The tracking weight of landmark ``name`` on body ``body_name`` (0 for the scapula's with
        ``scapula_tracking = "springs"``: the springs track it)."""
        if self.scapula_springs and body_name == "scapula":
            return 0.0
        if name in self.landmark_weights:
            return float(self.landmark_weights[name])
        return float(self.body_weights.get(body_name, 1.0))

    @property
    def scapula_springs(self) -> bool:
        """Whether springs on the plant track the scapula (``scapula_tracking = "springs"``)."""
        return self.scapula_tracking == "springs"

    @property
    def rate_bounded(self) -> bool:
        """Whether the activation dynamics bound each step's activation change."""
        return bool(self.activation_time_constant and self.deactivation_time_constant)
