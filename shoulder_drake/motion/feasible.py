"""Feasible landmark paths: per-frame inverse kinematics of the constrained skeleton, with continuity.

Morphed motion-capture landmarks (or a synthetic motion) are not exactly
reachable by the model: bones are rigid, the ligaments keep their length, the
scapula glides on the thorax. :func:`feasible_paths` finds, frame by frame, the
joint positions q that bring the model's landmarks closest to the targets
(weighted least squares), with

* the AC and CC ligaments at their rest length (a stiff penalty: the model's
  1e6 N/m springs stretch < 0.1 mm under the loads of a raise),
* no penetration of the scapula's contact spheres into the thorax ellipsoid (a
  stiff one-sided penalty; the scapula may stand off the thorax, as it does at
  the rest pose, where it is winged),
* a small continuity term towards the previous frame's solution (warm start
  too), so that the path does not jump between equivalent solutions.

The model's landmarks along the solution are the controller's targets.
Analytic Jacobians (Drake, w.r.t. q̇) and ``scipy.optimize.least_squares``.

The study's morph registers the model on the first frame only, and its thorax
step rotates the thorax about a point in the scapula, which can leave the
subject's scapula out of the clavicle's reach (FLX01: the morphed AC joint lies
19 mm beyond the clavicle's length). :func:`register_feasible_paths` therefore
refines the subject-to-model registration with one rigid transform for the
whole trial, found together with the joint positions of a subsample of frames
(the same least-squares objective), and reports the correction.

>>> import numpy as np
>>> from pydrake.systems.framework import DiagramBuilder
>>> from shoulder_drake.skeleton.model import build_model
>>> model = build_model(DiagramBuilder())
>>> ik = SkeletonIK(model)
>>> rest = ik.landmarks(np.zeros(9))
>>> paths = feasible_paths(ik, np.array([0.0]), {k: v[None] for k, v in rest.items()})
>>> float(paths.rms_residual_mm) < 1e-3
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.optimize import least_squares

from shoulder_drake.motion.morphing import Similarity
from shoulder_drake.skeleton.scapulothoracic import ScapulothoracicGeometry

#: Residual scales (m): each of these weighs like 1 mm of landmark error.
LIGAMENT_SCALE = 1e-5  # 0.01 mm: the 1e6 N/m ligaments carry < 100 N in a raise, i.e. < 0.1 mm stretch
PENETRATION_SCALE = 1e-4  # 0.1 mm: the scapula does not sink into the thorax
GLIDE_SCALE = np.inf  # no pull towards contact: the rest pose itself stands off (winged, sdf/shoulder.sdf)



@dataclass
class FeasiblePaths:
    """Joint positions and model landmarks along a motion.

    Attributes:
        times: (T,) s.
        q: (T, nq) joint positions.
        landmarks: name -> (T, 3) model landmark positions (world, m).
        residual: name -> (T,) distance from the target (m), NaN where the target was missing.
        ligament_strain: (T, n_lig) length change of each ligament (m).
        gaps: (T, n_spheres) scapulothoracic gaps (m, < 0 = penetration).
        notes: what was skipped and why.
    """

    times: np.ndarray
    q: np.ndarray
    landmarks: dict[str, np.ndarray]
    residual: dict[str, np.ndarray]
    ligament_strain: np.ndarray
    gaps: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def rms_residual_mm(self) -> float:
        """RMS landmark residual over all frames and tracked landmarks (mm)."""
        r = np.concatenate([v[np.isfinite(v)] for v in self.residual.values()]) if self.residual else np.zeros(1)
        return float(np.sqrt(np.mean(r**2)) * 1e3)

    def rms_by_landmark_mm(self) -> dict[str, float]:
        return {k: float(np.sqrt(np.nanmean(v**2)) * 1e3) for k, v in self.residual.items()}


class SkeletonIK:
    """Kinematics of a :class:`~shoulder_drake.skeleton.model.ShoulderModel` for inverse kinematics.

    Args:
        model: the model (its plant is used with a private context).
        weights: landmark name -> weight (default 1 for every landmark on a moving body).
        contact_spheres: the scapulothoracic contact spheres that keep the scapula on the thorax in the
            IK, by name ("ST", "TS", "AI"; default: all). A diagnostic: the gaps of all spheres are
            still reported, so a path computed without one shows where that sphere would have to go
            (``tools/scapulothoracic_admissibility.py``).
    """

    def __init__(self, model, weights: Mapping[str, float] | None = None,
                 contact_spheres: tuple[str, ...] | list[str] | None = None):
        self.model = model
        self.plant = model.plant
        self.context = self.plant.CreateDefaultContext()
        self.world = self.plant.world_frame()
        self.frames = {n: f for n, f in model.landmark_frames.items() if f.body().name() != "thorax"}
        self.weights = {n: float((weights or {}).get(n, 1.0)) for n in self.frames}
        self.ligaments = [self.plant.GetDistanceConstraintParams(self.context, cid) for cid in model.ligaments.values()]
        self.contact = ScapulothoracicGeometry.from_model(model)
        names = [n.rsplit("contact_", 1)[-1] for n in self.contact.sphere_names]
        if contact_spheres is None:
            self.contact_active = np.ones(len(names), dtype=bool)
        else:
            unknown = set(contact_spheres) - set(names)
            if unknown:
                raise ValueError(f"unknown contact spheres {sorted(unknown)}; the model has {names}")
            self.contact_active = np.array([n in contact_spheres for n in names])
        self.nq = self.plant.num_positions()

    def set(self, q: np.ndarray) -> None:
        self.plant.SetPositions(self.context, q)

    def landmarks(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """All landmark positions (world, m) at q."""
        self.set(q)
        return self.model.landmark_positions(self.context)

    def _point(self, frame, p_FP):
        p = self.plant.CalcPointsPositions(self.context, frame, p_FP, self.world).ravel()
        J = self.plant.CalcJacobianTranslationalVelocity(self.context, JacobianWrtVariable.kQDot, frame, p_FP,
                                                         self.world, self.world)
        return p, J

    def ligament_lengths(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lengths (n,) and their Jacobians (n, nq) at q (context must be set)."""
        lengths, rows = [], []
        for lig in self.ligaments:
            pP, JP = self._point(self.plant.get_body(lig.bodyA()).body_frame(), lig.p_AP())
            pQ, JQ = self._point(self.plant.get_body(lig.bodyB()).body_frame(), lig.p_BQ())
            d = pQ - pP
            length = np.linalg.norm(d)
            lengths.append(length - lig.distance())
            rows.append(d / length @ (JQ - JP))
        return np.array(lengths), np.array(rows)

    def gaps(self) -> tuple[np.ndarray, np.ndarray]:
        """Scapulothoracic gaps (n,) and Jacobians (n, nq) at the set q."""
        plant, c = self.plant, self.context
        X_WT = plant.EvalBodyPoseInWorld(c, plant.GetBodyByName(self.contact.thorax_body))
        scapula = plant.GetBodyByName(self.contact.scapula_body)
        X_WS = plant.EvalBodyPoseInWorld(c, scapula)
        gaps, normals, _ = self.contact.gaps(X_WT, X_WS)
        rows = [n @ self._point(scapula.body_frame(), p)[1] for n, p in zip(normals, self.contact.p_SC)]
        return gaps, np.array(rows)


def _residuals(ik: SkeletonIK, q, targets, q_prev, continuity):
    ik.set(q)
    res, jac = [], []
    for name, target in targets.items():
        p, J = ik._point(ik.frames[name], np.zeros(3))
        w = np.sqrt(ik.weights[name])
        res.append(w * (p - target))
        jac.append(w * J)
    dl, Jl = ik.ligament_lengths(q)  # bilateral springs, as the plant's distance constraints
    res.append(dl / LIGAMENT_SCALE * 1e-3)
    jac.append(Jl / LIGAMENT_SCALE * 1e-3)
    g, Jg = ik.gaps()
    scale = np.where(g < 0, PENETRATION_SCALE, GLIDE_SCALE)
    on = ik.contact_active
    res.append(g[on] / scale[on] * 1e-3)
    jac.append(Jg[on] / scale[on, None] * 1e-3)
    if q_prev is not None:
        res.append(continuity * (q - q_prev))
        jac.append(continuity * np.eye(len(q)))
    return np.concatenate(res), np.vstack(jac)


#: Whether :func:`feasible_paths` solves with :class:`_FrameResiduals` and :func:`_last_evaluation` (True) or
#: with :func:`_residuals` evaluated afresh at every request (False: the reference of the tests, the code as it
#: was before). The two give bit-identical paths (``tests/motion/test_feasible_fast.py``); the compiled
#: ellipsoid distance has its own switch (:data:`shoulder_drake.muscles.kernels.AVAILABLE`).
_FAST = True


class _FrameResiduals:
    """:func:`_residuals` for the solves of one :func:`feasible_paths` call, with what does not depend on q
    looked up once: the landmark frames and the square roots of their weights, the ligaments' frames, points
    and rest lengths, the contact bodies, the continuity block. Each value is computed by the same operations
    on the same operands as in :func:`_residuals` (the contact spheres' positions, which :func:`_residuals`
    computes and drops, are not computed), so the residuals and Jacobians are bit for bit the same.
    """

    def __init__(self, ik: SkeletonIK, names, continuity: float):
        plant = ik.plant
        self.ik, self.plant, self.context, self.world = ik, plant, ik.context, ik.world
        self.targets = {n: (ik.frames[n], np.sqrt(ik.weights[n])) for n in names}
        self.origin = np.zeros(3)
        self.ligaments = [(plant.get_body(lig.bodyA()).body_frame(), lig.p_AP(),
                           plant.get_body(lig.bodyB()).body_frame(), lig.p_BQ(), lig.distance())
                          for lig in ik.ligaments]
        self.thorax = plant.GetBodyByName(ik.contact.thorax_body)
        self.scapula = plant.GetBodyByName(ik.contact.scapula_body)
        self.scapula_frame = self.scapula.body_frame()
        self.p_SC = list(ik.contact.p_SC)
        self.on = ik.contact_active
        self.continuity = continuity
        self.continuity_jac = continuity * np.eye(ik.nq)

    def _point(self, frame, p_FP):
        p = self.plant.CalcPointsPositions(self.context, frame, p_FP, self.world).ravel()
        return p, self._jacobian(frame, p_FP)

    def _jacobian(self, frame, p_FP):
        return self.plant.CalcJacobianTranslationalVelocity(self.context, JacobianWrtVariable.kQDot, frame, p_FP,
                                                            self.world, self.world)

    def __call__(self, q, targets, q_prev):
        """``_residuals(ik, q, targets, q_prev, continuity)``; ``targets`` has names given at construction."""
        self.ik.set(q)
        res, jac = [], []
        for name, target in targets.items():
            frame, w = self.targets[name]
            p, J = self._point(frame, self.origin)
            res.append(w * (p - target))
            jac.append(w * J)
        lengths, rows = [], []  # SkeletonIK.ligament_lengths
        for frame_A, p_AP, frame_B, p_BQ, distance in self.ligaments:
            pP, JP = self._point(frame_A, p_AP)
            pQ, JQ = self._point(frame_B, p_BQ)
            d = pQ - pP
            length = np.linalg.norm(d)
            lengths.append(length - distance)
            rows.append(d / length @ (JQ - JP))
        dl, Jl = np.array(lengths), np.array(rows)
        res.append(dl / LIGAMENT_SCALE * 1e-3)
        jac.append(Jl / LIGAMENT_SCALE * 1e-3)
        X_WT = self.plant.EvalBodyPoseInWorld(self.context, self.thorax)  # SkeletonIK.gaps
        X_WS = self.plant.EvalBodyPoseInWorld(self.context, self.scapula)
        g, normals, _ = self.ik.contact.gaps(X_WT, X_WS)
        Jg = np.array([n @ self._jacobian(self.scapula_frame, p) for n, p in zip(normals, self.p_SC)])
        scale = np.where(g < 0, PENETRATION_SCALE, GLIDE_SCALE)
        on = self.on
        res.append(g[on] / scale[on] * 1e-3)
        jac.append(Jg[on] / scale[on, None] * 1e-3)
        if q_prev is not None:
            res.append(self.continuity * (q - q_prev))
            jac.append(self.continuity_jac)
        return np.concatenate(res), np.vstack(jac)


def _last_evaluation(fun):
    """``fun(x) -> (residual, Jacobian)``, remembering the last x and its value.

    ``least_squares(method="lm")`` asks for the residual and the Jacobian at the same x in separate calls
    (and asks again at x0: VectorFunction, then MINPACK), ~1.9 requests per distinct x in the study's motion;
    ``fun`` is deterministic, so the value at an equal x (same bytes) is what a fresh call would return, bit
    for bit. The callers hand out copies, so an in-place change by the solver cannot reach the remembered value.
    """
    last = [None, None]

    def cached(x):
        x = np.asarray(x)
        key = (x.dtype.str, x.shape, x.tobytes())
        if last[0] != key:
            last[1] = fun(x)
            last[0] = key
        return last[1]

    return cached


def feasible_paths(
    ik: SkeletonIK,
    times: np.ndarray,
    targets: Mapping[str, np.ndarray],
    *,
    q0: np.ndarray | None = None,
    continuity: float = 1e-3,
) -> FeasiblePaths:
    """Per-frame IK of the constrained skeleton.

    Args:
        ik: a :class:`SkeletonIK` of the model.
        times: (T,) frame times (s).
        targets: landmark name -> (T, 3) target positions (world, m); NaN rows = missing in that frame.
            Thorax landmarks are ignored (the thorax is welded to the world).
        q0: initial guess for the first frame (default: the rest pose).
        continuity: weight (m/rad) of the pull towards the previous frame's q.

    Returns:
        :class:`FeasiblePaths`.
    """
    times = np.asarray(times, dtype=float)
    T = len(times)
    notes = []
    usable = {}
    for name, values in targets.items():
        values = np.asarray(values, dtype=float)
        if values.shape != (T, 3):
            raise ValueError(f"target '{name}': expected shape {(T, 3)}, got {values.shape}")
        if name not in ik.frames:
            if name not in ik.model.landmark_frames:
                notes.append(f"target '{name}' is not a model landmark: ignored")
            continue
        if np.all(~np.isfinite(values)):
            notes.append(f"target '{name}' has no finite sample: not tracked")
            continue
        usable[name] = values
    if not usable:
        raise ValueError("no usable landmark targets on a moving body")
    q = np.zeros((T, ik.nq))
    q_prev = np.zeros(ik.nq) if q0 is None else np.asarray(q0, dtype=float)
    fast = _FrameResiduals(ik, usable, continuity) if _FAST else None
    for k in range(T):
        frame_targets = {n: v[k] for n, v in usable.items() if np.all(np.isfinite(v[k]))}
        if fast is not None:
            fun = _last_evaluation(lambda x: fast(x, frame_targets, q_prev if k else None))
            res, jac = (lambda x: fun(x)[0].copy()), (lambda x: fun(x)[1].copy())
        else:
            fun = lambda x: _residuals(ik, x, frame_targets, q_prev if k else None, continuity)  # noqa: E731
            res, jac = (lambda x: fun(x)[0]), (lambda x: fun(x)[1])
        sol = least_squares(res, q_prev, jac=jac, method="lm", xtol=1e-10, ftol=1e-12, max_nfev=200)
        q[k] = q_prev = sol.x
    landmarks = {n: np.zeros((T, 3)) for n in ik.model.landmark_frames}
    residual = {n: np.full(T, np.nan) for n in usable}
    strain = np.zeros((T, len(ik.ligaments)))
    gaps = np.zeros((T, len(ik.contact.sphere_names)))
    for k in range(T):
        pos = ik.landmarks(q[k])
        for n, p in pos.items():
            landmarks[n][k] = p
        for n, v in usable.items():
            residual[n][k] = np.linalg.norm(pos[n] - v[k])
        strain[k] = ik.ligament_lengths(q[k])[0]
        gaps[k] = ik.gaps()[0]
    return FeasiblePaths(times, q, landmarks, residual, strain, gaps, notes)


@dataclass
class RegisteredPaths:
    """Feasible paths after the rigid registration refinement.

    Attributes:
        paths: the :class:`FeasiblePaths` of all frames, for the registered targets.
        correction: the rigid transform applied to the targets (their frame -> model world).
        history_mm: RMS residual (mm) on the subsample before and after the correction.
        targets: the registered targets (name -> (T, 3)).
    """

    paths: FeasiblePaths
    correction: Similarity
    history_mm: list[float]
    targets: dict[str, np.ndarray]


def _rigid(params: np.ndarray, centre: np.ndarray) -> Similarity:
    """Rigid transform from a rotation vector (about ``centre``) and a translation."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(params[:3]).as_matrix()
    return Similarity(1.0, R, centre - R @ centre + params[3:6])


def _embed(y: np.ndarray, free: np.ndarray, x0: np.ndarray) -> np.ndarray:
    x = x0.copy()
    x[free] = y
    return x


def register_feasible_paths(
    ik: SkeletonIK,
    times: np.ndarray,
    targets: Mapping[str, np.ndarray],
    *,
    subsample: int = 16,
    continuity: float = 1e-3,
    rotation: bool = False,
) -> RegisteredPaths:
    """Refine the subject-to-model registration by one rigid transform, then solve the feasible paths.

    The transform and the joint positions of a subsample of frames are found together, minimising the
    same least-squares objective as :func:`feasible_paths` summed over those frames (Jacobians: Drake's
    for q, finite differences of the target transform for its 6 parameters, which needs no kinematics).

    Args:
        ik: the model's :class:`SkeletonIK`.
        times: (T,) s.
        targets: name -> (T, 3) morphed landmark targets (model world, m).
        subsample: number of evenly spaced frames used while registering.
        continuity: passed to :func:`feasible_paths` for the final solve.
        rotation: also rotate the targets (default: translate only, so that the morph's thorax
            alignment, and with it every humerothoracic angle of the data, is kept).

    Returns:
        :class:`RegisteredPaths`.
    """
    times = np.asarray(times, dtype=float)
    names = [n for n in targets if n in ik.frames]
    raw = {n: np.asarray(targets[n], dtype=float) for n in names}
    idx = np.unique(np.linspace(0, len(times) - 1, min(subsample, len(times))).round().astype(int))
    start = feasible_paths(ik, times[idx], {n: v[idx] for n, v in raw.items()})
    frames = [{n: raw[n][k] for n in names if np.all(np.isfinite(raw[n][k]))} for k in idx]
    centre = np.nanmean(np.concatenate([raw[n][idx] for n in names]), axis=0)
    nq = ik.nq

    def moved(params, k):
        X = _rigid(params, centre)
        return {n: X.apply(p) for n, p in frames[k].items()}

    def fun(x):
        res, jac = [], []
        params = x[:6]
        for k in range(len(idx)):
            q = x[6 + k * nq: 6 + (k + 1) * nq]
            r, Jq = _residuals(ik, q, moved(params, k), None, 0.0)
            # landmark rows come first, 3 per target, in frame order: d(res)/d(params) = -w dX(t)/dparams
            Jx = np.zeros((len(r), 6))
            for j in range(0 if rotation else 3, 6):
                e = np.zeros(6)
                e[j] = 1e-6
                plus, minus = moved(params + e, k), moved(params - e, k)
                col = np.concatenate([-np.sqrt(ik.weights[n]) * (plus[n] - minus[n]) / 2e-6 for n in frames[k]])
                Jx[: len(col), j] = col
            block = np.zeros((len(r), len(x)))
            block[:, :6] = Jx
            block[:, 6 + k * nq: 6 + (k + 1) * nq] = Jq
            res.append(r)
            jac.append(block)
        return np.concatenate(res), np.vstack(jac)

    x0 = np.concatenate([np.zeros(6), start.q.ravel()])
    cache = {}

    def cached(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = fun(x)
        return cache[key]

    free = np.ones(len(x0), dtype=bool)
    free[:3] = rotation
    full = lambda y: _embed(y, free, x0)  # noqa: E731
    sol = least_squares(lambda y: cached(full(y))[0], x0[free], jac=lambda y: cached(full(y))[1][:, free],
                        method="trf", x_scale="jac", xtol=1e-10, ftol=1e-10, max_nfev=100)
    sol.x = full(sol.x)
    X = _rigid(sol.x[:6], centre)
    registered = {n: X.apply(v) for n, v in raw.items()}
    after = feasible_paths(ik, times[idx], {n: v[idx] for n, v in registered.items()}, q0=sol.x[6:6 + nq])
    paths = feasible_paths(ik, times, registered, q0=sol.x[6:6 + nq], continuity=continuity)
    return RegisteredPaths(paths, X, [start.rms_residual_mm, after.rms_residual_mm], registered)
