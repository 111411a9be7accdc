"""The study's default motion: a synthetic anterior flexion on a plain rigid chain.

Humerothoracic elevation follows a minimum-jerk profile (Flash & Hogan 1985, J Neurosci 5:1688)
from the model's rest elevation θ0 to a peak θ1 over a duration T::

    θ(t) = θ0 + (θ1 − θ0)(10 s³ − 15 s⁴ + 6 s⁵),  s = clip((t − t0) / T, 0, 1)

(zero velocity and acceleration at both ends; the pose holds before t0 and after t0 + T).
Defaults: peak 150° (the study's flexion), T = 2.5 s. The reference trial FLX01 (Seth et al.
2019) raises the arm from 8.3° to its peak of 152.5° (ISB, from its landmarks) in 2.44 s (from
2 % of the rise at 0.87 s to the peak at 3.31 s); 10-90 % of the rise takes 1.71 s.

The humerus moves in the flexion plane (ISB plane of elevation, default +90° = forward flexion):
the plane blends from its rest value to the flexion plane with a minimum-jerk step over the first
``plane_blend`` of elevation (default 30°; in FLX01 the plane of elevation settles at ≈ 82° by
48° elevation, 40° above its start — an assumption informed by that trial). The humerus does not
twist: β + γ of the YXY sequence stays at its rest value (so the arm swings about a horizontal
axis, no axial spin); FLX01's β + γ varies by ≈ 15° during its raise, which is not modelled.
Clavicle and scapula follow a scapulohumeral rhythm table (default Ludewig et al. 2009, flexion)
as increments from the rest angles, so the motion starts exactly at the rest pose.

The chain: the clavicle rotates about SC, the scapula about AC (carried by the clavicle), the
humerus about GH (carried by the scapula); each rotation is chosen so that the ISB frames of the
moved landmarks have exactly the prescribed angles relative to the (fixed) thorax frame. The
clavicle's axial rotation (invisible to its landmark frame) turns the clavicle body about SC–AC.
Every pose is a function of θ alone, so velocities are ``dp/dθ · θ̇`` (dp/dθ by a central
difference in θ), exactly zero at both ends.

>>> import numpy as np
>>> from shoulder_drake.skeleton.landmarks import example_rest_landmarks
>>> rest = RestSkeleton.from_landmarks(example_rest_landmarks())
>>> motion = synthetic_flexion(np.linspace(0.0, 2.5, 6), rest)
>>> np.degrees(motion.elevation).round(1).tolist()
[13.0, 20.9, 56.5, 106.5, 142.1, 150.0]
>>> from shoulder_drake.skeleton.isb import isb_angles
>>> back = isb_angles(motion.landmarks)
>>> bool(np.allclose(back["humerothoracic_elevation"], motion.elevation))
True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from shoulder_drake.motion.rhythm import LUDEWIG_2009_FLEXION, RHYTHM_ANGLES, RhythmTable
from shoulder_drake.motion.trc import MarkerTrajectory
from shoulder_drake.skeleton.isb import (
    clavicle_frame,
    euler_yxy,
    euler_yxz,
    humerus_frame,
    relative_rotation,
    rotation_yxy,
    rotation_yxz,
    scapula_frame,
    thorax_frame,
)
from shoulder_drake.skeleton.landmarks import BODY_OF, complete_landmarks

#: Step in θ for dp/dθ by central differences, rad (truncation ~ h² · |d³p/dθ³| ≈ 1e-12 m).
_DTHETA = 1e-6

#: The angles the chain takes, ISB names of :mod:`shoulder_drake.skeleton.isb`.
CHAIN_ANGLES: tuple[str, ...] = RHYTHM_ANGLES + (
    "ht_plane_of_elevation", "ht_elevation_isb", "ht_axial_rotation")


def minimum_jerk(t: np.ndarray, t0: float, duration: float, q0: float, q1: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk transition from q0 to q1, held outside [t0, t0 + duration].

    Args:
        t: times (...), s.
        t0: start time, s.
        duration: T > 0, s.
        q0: start value (any unit u).
        q1: end value (u).

    Returns:
        ``(q, q̇, q̈)`` (...), in u, u/s, u/s².

    Raises:
        ValueError: duration <= 0.
    """
    if not duration > 0:
        raise ValueError(f"minimum_jerk: duration must be > 0 s, got {duration}")
    t = np.asarray(t, dtype=float)
    s = np.clip((t - t0) / duration, 0.0, 1.0)
    d = q1 - q0
    q = q0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    qdd = d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    return q, qd, qdd


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def _wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class RestSkeleton:
    """The model's rest pose in its world (thorax) frame, m.

    Attributes:
        landmarks: ISB landmarks ``{name: (3,)}``; needs IJ, C7 (or IJC7), PXT8 (or PX, T8),
            SC, AC, AA, TS, AI, GH, EM, EL.
        sc: SC joint centre (3,) — the clavicle rotates about it.
        ac: AC joint centre (3,) — the scapula rotates about it.
        gh: GH joint centre (3,) — the humerus rotates about it.
    """

    landmarks: Mapping[str, np.ndarray]
    sc: np.ndarray
    ac: np.ndarray
    gh: np.ndarray
    R_WT: np.ndarray = field(init=False, repr=False)
    R_WC0: np.ndarray = field(init=False, repr=False)
    R_WS0: np.ndarray = field(init=False, repr=False)
    R_WH0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lm = {k: np.asarray(v, dtype=float) for k, v in complete_landmarks(self.landmarks)[0].items()}
        need = ("IJ", "C7", "PXT8", "SC", "AC", "AA", "TS", "AI", "GH", "EM", "EL")
        missing = [n for n in need if n not in lm]
        if missing:
            raise ValueError(f"RestSkeleton: missing rest landmark(s) {', '.join(missing)}")
        for name in ("sc", "ac", "gh"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"RestSkeleton: joint centre {name!r} must be a finite (3,) position")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "landmarks", lm)
        R_WT = thorax_frame(lm["IJ"], lm["C7"], lm["PXT8"])[0]
        object.__setattr__(self, "R_WT", R_WT)
        object.__setattr__(self, "R_WC0", clavicle_frame(lm["SC"], lm["AC"], R_WT)[0])
        object.__setattr__(self, "R_WS0", scapula_frame(lm["AA"], lm["TS"], lm["AI"])[0])
        object.__setattr__(self, "R_WH0", humerus_frame(lm["GH"], lm["EM"], lm["EL"])[0])

    @staticmethod
    def from_landmarks(landmarks: Mapping[str, np.ndarray], *, sc: np.ndarray | None = None,
                       ac: np.ndarray | None = None, gh: np.ndarray | None = None) -> RestSkeleton:
        """Rest skeleton whose joint centres default to the SC, AC and GH landmarks."""
        lm = dict(landmarks)
        return RestSkeleton(lm, lm["SC"] if sc is None else sc, lm["AC"] if ac is None else ac,
                            lm["GH"] if gh is None else gh)

    def rest_angles(self) -> dict[str, float]:
        """The ISB angles of the rest pose (:data:`CHAIN_ANGLES`), rad; sc_posterior_rotation = 0."""
        a, b, g = euler_yxz(relative_rotation(self.R_WT, self.R_WC0))
        out = {"sc_protraction": float(a), "sc_depression": float(b), "sc_posterior_rotation": float(g)}
        a, b, g = euler_yxz(relative_rotation(self.R_WT, self.R_WS0))
        out.update(st_protraction=float(a), st_medial_rotation=float(b), st_posterior_tilt=float(g))
        b, a, g = euler_yxy(relative_rotation(self.R_WT, self.R_WH0))
        out.update(ht_plane_of_elevation=float(b), ht_elevation_isb=float(a), ht_axial_rotation=float(g))
        return out

    @property
    def rest_elevation(self) -> float:
        """Humerothoracic elevation at rest, rad (+ = raised)."""
        return -self.rest_angles()["ht_elevation_isb"]


@dataclass(frozen=True)
class FlexionSpec:
    """Parameters of the synthetic flexion (angles in rad, times in s).

    Attributes:
        peak_elevation: humerothoracic elevation at the top; default 150° (the study's flexion).
        duration: raise time T of the minimum-jerk profile; default 2.5 s (FLX01's raise, 2.44 s).
        start_time: t0, s.
        plane_of_elevation: the flexion plane (ISB β); default +90° = forward flexion (Wu 2005).
        plane_blend: elevation above rest over which the plane of elevation moves from its rest
            value to the flexion plane; default 30° (see the module docstring).
        rhythm: clavicle and scapula angles against elevation; default Ludewig et al. 2009.
        start_elevation: humerothoracic elevation the motion starts (and holds) at; None (default): the
            model's rest elevation (the reference model's default pose). Below the rest elevation the
            clavicle and scapula follow the rhythm table's increments from rest, continued linearly below
            its first point (:class:`~shoulder_drake.motion.rhythm.RhythmTable`).
    """

    peak_elevation: float = np.radians(150.0)
    duration: float = 2.5
    start_time: float = 0.0
    plane_of_elevation: float = np.radians(90.0)
    plane_blend: float = np.radians(30.0)
    rhythm: RhythmTable = LUDEWIG_2009_FLEXION
    start_elevation: float | None = None

    def __post_init__(self) -> None:
        if not 0 < self.peak_elevation < np.pi:
            raise ValueError(f"FlexionSpec: peak_elevation must be in (0, π) rad, got {self.peak_elevation}")
        if not self.duration > 0:
            raise ValueError(f"FlexionSpec: duration must be > 0 s, got {self.duration}")
        if not self.plane_blend > 0:
            raise ValueError(f"FlexionSpec: plane_blend must be > 0 rad, got {self.plane_blend}")
        if self.start_elevation is not None and not 0 <= self.start_elevation < self.peak_elevation:
            raise ValueError(f"FlexionSpec: start_elevation must be in [0, peak_elevation) rad, "
                             f"got {self.start_elevation}")


def chain_angles(elevation: np.ndarray, rest: RestSkeleton, spec: FlexionSpec = FlexionSpec()
                 ) -> dict[str, np.ndarray]:
    """The prescribed ISB angles at given humerothoracic elevations.

    Args:
        elevation: θ (...), rad (+ = raised).
        rest: the rest skeleton.
        spec: the motion parameters (flexion plane, blend, rhythm).

    Returns:
        ``{name: (...)}`` for every name in :data:`CHAIN_ANGLES`, rad.
    """
    th = np.asarray(elevation, dtype=float)
    r = rest.rest_angles()
    th0 = -r["ht_elevation_isb"]
    inc = spec.rhythm.increments(th, th0)
    out = {k: r[k] + inc.get(k, np.zeros_like(th)) for k in RHYTHM_ANGLES}
    beta0 = r["ht_plane_of_elevation"]
    twist = beta0 + r["ht_axial_rotation"]
    # the plane of elevation blends from the motion's start (the rest plane there)
    th_start = th0 if spec.start_elevation is None else min(th0, spec.start_elevation)
    w = _smoothstep((th - th_start) / spec.plane_blend)
    beta = beta0 + _wrap(spec.plane_of_elevation - beta0) * w
    out["ht_plane_of_elevation"] = beta
    out["ht_elevation_isb"] = -th
    out["ht_axial_rotation"] = _wrap(twist - beta)
    return out


@dataclass
class ChainPose:
    """Poses of the rigid chain at N samples (world = thorax frame, m).

    Attributes:
        angles: the prescribed ISB angles ``{name: (N,)}``, rad.
        rotations: ``{"clavicle" | "scapula" | "humerus": (N, 3, 3)}`` R_Δ, the rotation of each
            body from its rest pose (world frame): R_WB(t) = R_Δ(t) R_WB(rest).
        translations: ``{body: (N, 3)}`` p_Δ: a body-fixed point at rest position p is at
            R_Δ p + p_Δ.
        joint_centres: ``{"SC" | "AC" | "GH": (N, 3)}``.
        landmarks: ``{name: (N, 3)}`` (thorax landmarks constant).
    """

    angles: dict[str, np.ndarray]
    rotations: dict[str, np.ndarray]
    translations: dict[str, np.ndarray]
    joint_centres: dict[str, np.ndarray]
    landmarks: dict[str, np.ndarray]

    def transform_points(self, body: str, p_W0: np.ndarray) -> np.ndarray:
        """Positions (N, M, 3) of body-fixed points whose rest positions are ``p_W0`` (M, 3)."""
        p = np.asarray(p_W0, dtype=float)
        if body == "thorax":
            n = next(iter(self.translations.values())).shape[0]
            return np.broadcast_to(p, (n,) + p.shape).copy()
        return np.einsum("nij,mj->nmi", self.rotations[body], p) + self.translations[body][:, None, :]


def chain_pose(angles: Mapping[str, np.ndarray], rest: RestSkeleton) -> ChainPose:
    """Place the rigid chain so that its landmarks' ISB frames have the given angles.

    Args:
        angles: ``{name: (N,)}`` for every name in :data:`CHAIN_ANGLES`, rad (clavicle and
            scapula YXZ, humerus YXY, all relative to the thorax).
        rest: the rest skeleton.

    Returns:
        The :class:`ChainPose`.
    """
    a = {k: np.atleast_1d(np.asarray(angles[k], dtype=float)) for k in CHAIN_ANGLES}
    R_WT = rest.R_WT
    R_dC = R_WT @ rotation_yxz(a["sc_protraction"], a["sc_depression"], a["sc_posterior_rotation"]) @ rest.R_WC0.T
    R_dS = R_WT @ rotation_yxz(a["st_protraction"], a["st_medial_rotation"], a["st_posterior_tilt"]) @ rest.R_WS0.T
    R_dH = R_WT @ rotation_yxy(a["ht_plane_of_elevation"], a["ht_elevation_isb"], a["ht_axial_rotation"]) @ rest.R_WH0.T
    n = R_dC.shape[0]
    sc = np.broadcast_to(rest.sc, (n, 3))
    ac = sc + R_dC @ (rest.ac - rest.sc)
    gh = ac + R_dS @ (rest.gh - rest.ac)
    rotations = {"clavicle": R_dC, "scapula": R_dS, "humerus": R_dH}
    translations = {
        "clavicle": sc - R_dC @ rest.sc,
        "scapula": ac - R_dS @ rest.ac,
        "humerus": gh - R_dH @ rest.gh,
    }
    landmarks = {}
    for name, p in rest.landmarks.items():
        body = BODY_OF.get(name)
        if body is None:
            continue
        if body == "thorax":
            landmarks[name] = np.broadcast_to(p, (n, 3)).copy()
        else:
            landmarks[name] = rotations[body] @ p + translations[body]
    return ChainPose(a, rotations, translations, {"SC": sc.copy(), "AC": ac, "GH": gh}, landmarks)


@dataclass
class SyntheticMotion(ChainPose):
    """A :class:`ChainPose` over time.

    Attributes:
        time: (N,) s.
        elevation: θ (N,) humerothoracic elevation, rad (the target flexion angle).
        elevation_rate: θ̇ (N,), rad/s.
        elevation_acceleration: θ̈ (N,), rad/s².
        landmark_velocities: ``{name: (N, 3)}``, m/s.
    """

    time: np.ndarray
    elevation: np.ndarray
    elevation_rate: np.ndarray
    elevation_acceleration: np.ndarray
    landmark_velocities: dict[str, np.ndarray]

    def to_trajectory(self):
        """The landmarks as a :class:`shoulder_drake.motion.trc.MarkerTrajectory` (m)."""
        names = tuple(self.landmarks)
        pos = np.stack([self.landmarks[n] for n in names], axis=1)
        return MarkerTrajectory(self.time, names, pos, None, "synthetic flexion",
                                ["synthetic anterior flexion (shoulder_drake.motion.synthetic)"])


def synthetic_flexion(time: np.ndarray, rest: RestSkeleton, spec: FlexionSpec = FlexionSpec()
                      ) -> SyntheticMotion:
    """The synthetic anterior flexion at the given times.

    Args:
        time: (N,) sample times, s (any; the pose holds outside the raise).
        rest: the model's rest skeleton.
        spec: the motion parameters.

    Returns:
        The :class:`SyntheticMotion`.

    Raises:
        ValueError: a peak elevation not above the start elevation.
    """
    t = np.atleast_1d(np.asarray(time, dtype=float))
    th0 = rest.rest_elevation if spec.start_elevation is None else spec.start_elevation
    if spec.peak_elevation <= th0:
        raise ValueError(f"synthetic_flexion: peak elevation {np.degrees(spec.peak_elevation):.1f}° "
                         f"is not above the start elevation {np.degrees(th0):.1f}°")
    th, thd, thdd = minimum_jerk(t, spec.start_time, spec.duration, th0, spec.peak_elevation)
    pose = chain_pose(chain_angles(th, rest, spec), rest)
    hi = chain_pose(chain_angles(th + _DTHETA, rest, spec), rest).landmarks
    lo = chain_pose(chain_angles(th - _DTHETA, rest, spec), rest).landmarks
    vel = {k: (hi[k] - lo[k]) / (2 * _DTHETA) * thd[:, None] for k in pose.landmarks}
    return SyntheticMotion(pose.angles, pose.rotations, pose.translations, pose.joint_centres,
                           pose.landmarks, t, th, thd, thdd, vel)
