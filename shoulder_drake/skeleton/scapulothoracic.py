"""The scapulothoracic contact geometry, for kinematics that need it without SceneGraph queries.

The model (``sdf/shoulder.sdf``) keeps the scapula on the thorax by point
contact between small spheres on the scapula and an ellipsoid on the thorax: one
at Seth's scapulothoracic joint point (ST, touching at rest) and two backstops on
the medial border (TS, AI). :class:`ScapulothoracicGeometry` reads those shapes from the model and
gives the gap of each sphere (its surface's Euclidean distance to the
ellipsoid, < 0 when it penetrates) and the outward normal, for inverse
kinematics and for divergence checks.

>>> import numpy as np
>>> radii = np.array([0.1, 0.2, 0.1])
>>> d, n = ellipsoid_distance(np.array([[0.0, 0.25, 0.0], [0.05, 0.0, 0.0]]), radii)
>>> np.round(d, 6).tolist(), np.round(n, 6).tolist()
([0.05, -0.05], [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Ellipsoid, Role, Sphere

from shoulder_drake.muscles import kernels


def ellipsoid_distance(p_E: np.ndarray, radii: np.ndarray, iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Signed Euclidean distance of points from an axis-aligned ellipsoid, and the outward normal.

    Compiled (numba, :func:`_ellipsoid_distance_loop`) when
    :data:`~shoulder_drake.muscles.kernels.AVAILABLE`, else numpy (:func:`_ellipsoid_distance_numpy`, the
    reference); the two perform the same floating-point operations in the same order and agree bit for bit
    on finite input (``tests/motion/test_feasible_fast.py``). The inverse kinematics calls this with a few points per
    residual, where numpy's per-operation overhead on (3, 3) arrays dominated.

    Args:
        p_E: (n, 3) points in the ellipsoid frame (m).
        radii: (3,) semi-axes (m).
        iterations: bisection steps on the closest-point parameter (60 reach machine precision).

    Returns:
        d (n,) signed distance (> 0 outside, m), n (n, 3) unit outward normal at the closest point.
    """
    if kernels.AVAILABLE:
        p = np.atleast_2d(np.asarray(p_E, dtype=float))
        r = np.asarray(radii, dtype=float)
        if p.ndim == 2 and p.shape[1] == 3 and r.shape == (3,):
            return _ellipsoid_distance_kernel(np.ascontiguousarray(p), np.ascontiguousarray(r), int(iterations))
    return _ellipsoid_distance_numpy(p_E, radii, iterations)


def _ellipsoid_distance_numpy(p_E: np.ndarray, radii: np.ndarray,
                              iterations: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ellipsoid_distance` in numpy: the reference of the compiled kernel (and the fallback)."""
    p = np.atleast_2d(np.asarray(p_E, dtype=float))
    a2 = np.asarray(radii, dtype=float) ** 2
    # closest point x = a² p / (a² + t), with t the root of f(t) = Σ a² p² / (a² + t)² − 1 = 0,
    # t > 0 outside and -min(a²) < t < 0 inside; f decreases monotonically on that interval
    outside = np.sum(p**2 / a2, axis=1) > 1.0
    lo = np.where(outside, 0.0, -a2.min() * (1 - 1e-12))
    hi = np.where(outside, np.linalg.norm(p, axis=1) * np.sqrt(a2.max()) + a2.max(), 0.0)
    for _ in range(iterations):
        t = 0.5 * (lo + hi)
        f = np.sum(a2 * p**2 / (a2 + t[:, None]) ** 2, axis=1) - 1.0
        lo = np.where(f > 0, t, lo)
        hi = np.where(f > 0, hi, t)
    t = 0.5 * (lo + hi)
    x = a2 * p / (a2 + t[:, None])
    grad = x / a2
    normal = grad / np.linalg.norm(grad, axis=1, keepdims=True)
    d = np.linalg.norm(p - x, axis=1) * np.where(outside, 1.0, -1.0)
    return d, normal


def _ellipsoid_distance_loop(p, radii, iterations):
    """:func:`_ellipsoid_distance_numpy` point by point (compiled): the same operations in the same order.

    numpy's ``x**2`` is ``x * x``; its sums over the 3 components (``np.sum(axis=1)`` and the
    ``np.linalg.norm(axis=1)``, which is ``sqrt(add.reduce(x * x))``) add left to right, ((c0 + c1) + c2);
    ``np.where(f > 0, ...)`` sends NaN to the ``else`` side, as ``if f > 0`` does; the sign is applied by
    multiplying by ±1.0, as numpy does. ``a2.min()``/``a2.max()`` propagate NaN as numpy's reductions do.
    Bit for bit for finite inputs; with a NaN or infinite input the NaNs are in the same places, but their
    sign bits may differ (LLVM may rewrite ``x * ±1.0`` as ``±x``, which is exact for every number but
    leaves a NaN's sign unspecified).
    """
    a20 = radii[0] * radii[0]
    a21 = radii[1] * radii[1]
    a22 = radii[2] * radii[2]
    if a20 != a20 or a21 != a21 or a22 != a22:
        a2min = a2max = np.nan
    else:
        a2min = min(a20, a21, a22)
        a2max = max(a20, a21, a22)
    lo_inside = -a2min * (1 - 1e-12)
    sqrt_a2max = math.sqrt(a2max)
    n = p.shape[0]
    d = np.empty(n)
    normal = np.empty((n, 3))
    for i in range(n):
        p0 = p[i, 0]
        p1 = p[i, 1]
        p2 = p[i, 2]
        s0 = p0 * p0
        s1 = p1 * p1
        s2 = p2 * p2
        outside = s0 / a20 + s1 / a21 + s2 / a22 > 1.0
        if outside:
            lo = 0.0
            hi = math.sqrt(s0 + s1 + s2) * sqrt_a2max + a2max
        else:
            lo = lo_inside
            hi = 0.0
        w0 = a20 * s0  # numpy's a2 * p**2 of every bisection step: the same products, taken once
        w1 = a21 * s1
        w2 = a22 * s2
        for _ in range(iterations):
            t = 0.5 * (lo + hi)
            b0 = a20 + t
            b1 = a21 + t
            b2 = a22 + t
            f = w0 / (b0 * b0) + w1 / (b1 * b1) + w2 / (b2 * b2) - 1.0
            if f > 0:
                lo = t
            else:
                hi = t
        t = 0.5 * (lo + hi)
        x0 = a20 * p0 / (a20 + t)
        x1 = a21 * p1 / (a21 + t)
        x2 = a22 * p2 / (a22 + t)
        g0 = x0 / a20
        g1 = x1 / a21
        g2 = x2 / a22
        g = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        normal[i, 0] = g0 / g
        normal[i, 1] = g1 / g
        normal[i, 2] = g2 / g
        e0 = p0 - x0
        e1 = p1 - x1
        e2 = p2 - x2
        d[i] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) * (1.0 if outside else -1.0)
    return d, normal


# as wrap._depth_normal_kernel; error_model="numpy": IEEE division (0/0 = NaN at the centre, as numpy)
_ellipsoid_distance_kernel = (kernels.numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(
    _ellipsoid_distance_loop) if kernels.numba is not None else _ellipsoid_distance_loop)


@dataclass(frozen=True)
class ScapulothoracicGeometry:
    """The thorax ellipsoid and the scapula contact spheres of a model.

    Attributes:
        thorax_body, scapula_body: body names.
        X_TE: (R (3,3), p (3,)) pose of the ellipsoid in the thorax body frame.
        radii: (3,) ellipsoid semi-axes (m).
        sphere_names: names of the contact spheres.
        p_SC: (k, 3) sphere centres in the scapula frame (m).
        sphere_radii: (k,) (m).
    """

    thorax_body: str
    scapula_body: str
    R_TE: np.ndarray
    p_TE: np.ndarray
    radii: np.ndarray
    sphere_names: tuple[str, ...]
    p_SC: np.ndarray
    sphere_radii: np.ndarray

    @classmethod
    def from_model(cls, model) -> "ScapulothoracicGeometry":
        """Read the shapes from a :class:`~shoulder_drake.skeleton.model.ShoulderModel`'s scene graph."""
        inspector = model.scene_graph.model_inspector()
        plant = model.plant
        ellipsoid, spheres = None, []
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            shape = inspector.GetShape(gid)
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).name()
            X = inspector.GetPoseInFrame(gid)
            if isinstance(shape, Ellipsoid):
                ellipsoid = (body, X.rotation().matrix(), X.translation(), np.array([shape.a(), shape.b(), shape.c()]))
            elif isinstance(shape, Sphere):
                spheres.append((body, inspector.GetName(gid), X.translation(), shape.radius()))
        if ellipsoid is None or not spheres:
            raise ValueError(f"{model.sdf_path}: the model has no thorax ellipsoid and scapula contact spheres")
        return cls(
            thorax_body=ellipsoid[0], scapula_body=spheres[0][0], R_TE=ellipsoid[1], p_TE=ellipsoid[2],
            radii=ellipsoid[3], sphere_names=tuple(s[1] for s in spheres),
            p_SC=np.array([s[2] for s in spheres]), sphere_radii=np.array([s[3] for s in spheres]),
        )

    def gaps(self, X_WT, X_WS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gap of each sphere (m, < 0 = penetration), the outward normal in W, and the sphere centres in W.

        Args:
            X_WT, X_WS: Drake ``RigidTransform`` poses of the thorax and the scapula in the world.
        """
        R_WT, p_WT = X_WT.rotation().matrix(), X_WT.translation()
        R_WS, p_WS = X_WS.rotation().matrix(), X_WS.translation()
        p_WC = self.p_SC @ R_WS.T + p_WS
        R_WE = R_WT @ self.R_TE
        p_WE = R_WT @ self.p_TE + p_WT
        d, n_E = ellipsoid_distance((p_WC - p_WE) @ R_WE, self.radii)
        return d - self.sphere_radii, n_E @ R_WE.T, p_WC
