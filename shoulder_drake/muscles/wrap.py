"""Analytic wrap surfaces fixed to bones, and their penalty contact with membrane nodes.

Surfaces (each in its own frame S, posed in the world by ``R_WS``, ``p_WS``):

* ``sphere``: radius r, centre So. Exact depth r - |p_S|.
* ``cylinder``: axis = S's z axis, radius r, half-length h_z; contact only for |z_S| <= h_z
  (no end caps). Exact depth r - sqrt(x_S^2 + y_S^2).
* ``ellipsoid``: radii (a, b, c) along S's x, y, z. With s = |D^-1 p_S|, D = diag(a, b, c),
  the depth is the smooth first-order distance estimate d = (1 - s)/|grad s| (exact on the
  surface and for a sphere; for an ellipsoid its error grows with the depth squared relative
  to the curvature radius, i.e. negligible at the sub-millimetre penalty depths here), with
  normal n = grad s / |grad s|.

Penalty: a point with depth d > 0 gets f = k d n (k = 1e5 N/m, the study's wrap penalty,
DESIGN §2), outward. Its stiffness ``K = -df/dx`` is returned either exact (including the
curvature term, FD-checked; for the ellipsoid estimate K is not symmetric, since k d n is not
an exact gradient field there) or as the symmetric PSD part k n n^T used inside the implicit
step (the curvature term is of relative size d/r, ~1e-2 at the penalty depths, and is
destabilising, so it is left out of the linearisation; the force itself stays exact).

All functions are vectorised over arrays of (point, surface) pairs.

>>> import numpy as np
>>> from shoulder_drake.muscles.wrap import WrapSurface, WrapSet, penalty
>>> surfaces = WrapSet.from_surfaces([WrapSurface("sphere", (0.02,), name="humeral head")])
>>> R_WS, p_WS = np.eye(3)[None], np.zeros((1, 3))
>>> c = penalty(np.array([[0.0, 0.019, 0.0]]), np.array([0]), surfaces, R_WS, p_WS)
>>> np.round(c.force, 6).tolist()    # 1 mm deep: 1e5 N/m * 1e-3 m along +y
[[0.0, 100.0, 0.0]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles import kernels

#: Penalty stiffness of wrap contact [N/m] (DESIGN §2, the study).
WRAP_STIFFNESS = 1.0e5

SPHERE, CYLINDER, ELLIPSOID = 0, 1, 2
_KINDS = {"sphere": (SPHERE, 1), "cylinder": (CYLINDER, 2), "ellipsoid": (ELLIPSOID, 3)}
_TINY = 1e-12


@dataclass(frozen=True)
class WrapSurface:
    """One analytic wrap surface, in its own frame S.

    Attributes:
        kind: "sphere", "cylinder" or "ellipsoid".
        dims: sphere (r,), cylinder (r, half_length), ellipsoid (a, b, c); metres.
        name: label used in error messages and diagnostics.
    """

    kind: str
    dims: tuple[float, ...]
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"WrapSurface {self.name!r}: kind must be one of {sorted(_KINDS)}, "
                             f"got {self.kind!r}")
        n = _KINDS[self.kind][1]
        dims = tuple(float(d) for d in self.dims)
        if len(dims) != n or not all(np.isfinite(d) and d > 0.0 for d in dims):
            raise ValueError(f"WrapSurface {self.name!r}: dims of a {self.kind} must be {n} "
                             f"positive lengths [m], got {self.dims!r}")
        object.__setattr__(self, "dims", dims)


@dataclass(frozen=True)
class WrapSet:
    """A set of surfaces as arrays, for vectorised evaluation.

    Attributes:
        kind: (S,) int codes SPHERE / CYLINDER / ELLIPSOID.
        radii: (S, 3) metres: sphere (r, r, r); cylinder (r, r, half_length); ellipsoid (a, b, c).
        names: surface names.
    """

    kind: NDArray[np.int64]
    radii: NDArray[np.float64]
    names: tuple[str, ...]

    @staticmethod
    def from_surfaces(surfaces: Sequence[WrapSurface]) -> "WrapSet":
        """Pack a list of :class:`WrapSurface` into arrays."""
        kind = np.array([_KINDS[s.kind][0] for s in surfaces], dtype=np.int64)
        radii = np.zeros((len(surfaces), 3))
        for i, s in enumerate(surfaces):
            if s.kind == "sphere":
                radii[i] = s.dims[0]
            elif s.kind == "cylinder":
                radii[i] = (s.dims[0], s.dims[0], s.dims[1])
            else:
                radii[i] = s.dims
        return WrapSet(kind=kind, radii=radii, names=tuple(s.name for s in surfaces))

    def __len__(self) -> int:
        return len(self.kind)


@dataclass(frozen=True)
class Contact:
    """Penalty contact of points with surfaces (one row per (point, surface) pair).

    Attributes:
        depth: (P,) penetration depth [m], > 0 inside (estimate for ellipsoids).
        normal: (P, 3) outward unit normal, world frame.
        force: (P, 3) penalty force on the point [N], world frame (zero where depth <= 0).
        stiffness: (P, 3, 3) K = -d force / d point [N/m], world frame (zero where no contact);
            exact or the PSD part k n n^T, see :func:`penalty`.
    """

    depth: NDArray[np.float64]
    normal: NDArray[np.float64]
    force: NDArray[np.float64]
    stiffness: NDArray[np.float64] | None


def _local(points_W: NDArray, surf: NDArray, R_WS: NDArray, p_WS: NDArray) -> NDArray:
    """Points in their surface's frame: p_S = R_WS^T (p_W - p_WS)."""
    d = points_W - p_WS[surf]
    return (R_WS[surf] * d[:, :, None]).sum(axis=1)


def _check(points_W: ArrayLike, surf: ArrayLike, surfaces: WrapSet, R_WS: ArrayLike,
           p_WS: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    points_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
    surf = np.asarray(surf, dtype=np.int64).reshape(-1)
    R_WS = np.asarray(R_WS, dtype=float).reshape(-1, 3, 3)
    p_WS = np.asarray(p_WS, dtype=float).reshape(-1, 3)
    if len(points_W) != len(surf):
        raise ValueError(f"points ({len(points_W)}) and surface indices ({len(surf)}) differ")
    if len(R_WS) != len(surfaces) or len(p_WS) != len(surfaces):
        raise ValueError(f"R_WS/p_WS must hold one pose per surface ({len(surfaces)}), "
                         f"got {len(R_WS)}/{len(p_WS)}")
    if len(surf) and (surf.min() < 0 or surf.max() >= len(surfaces)):
        raise ValueError("surface index out of range")
    return points_W, surf, R_WS, p_WS


def _geometry(p: NDArray, kind: NDArray, radii: NDArray, want_hessian: bool):
    """Normalised radius s, its gradient g and (optionally) H = dg/dp, surface frame.

    s = |D^-1 p| (cylinder: the z component dropped), g = grad s = D^-2 p / s; for every kind
    depth = (1 - s)/|g| and n = g/|g| (exact distance for spheres and cylinders).
    """
    d_inv = 1.0 / radii
    d_inv[kind == CYLINDER, 2] = 0.0
    q = p * d_inv  # D^-1 p
    s = np.sqrt((q * q).sum(axis=1))
    s_safe = np.maximum(s, _TINY)
    g = q * d_inv / s_safe[:, None]
    H = None
    if want_hessian:
        # d g / d p = (D^-2 - g g^T) / s
        H = (d_inv[:, :, None] ** 2 * np.eye(3) - g[:, :, None] * g[:, None, :]) / s_safe[:, None, None]
    return s, g, H


def penetration(points_W: ArrayLike, surf: ArrayLike, surfaces: WrapSet, R_WS: ArrayLike,
                p_WS: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Penetration depth and outward normal of points with respect to surfaces.

    Args:
        points_W: (P, 3) points, world frame [m].
        surf: (P,) index of the surface of each pair.
        surfaces: the surface set.
        R_WS: (S, 3, 3) surface orientations in the world.
        p_WS: (S, 3) surface origins in the world [m].

    Returns:
        depth (P,) [m] (> 0 inside; -inf beyond a cylinder's ends), normal (P, 3) world.
    """
    c = penalty(points_W, surf, surfaces, R_WS, p_WS, stiffness=None)
    return c.depth, c.normal


def penalty(points_W: ArrayLike, surf: ArrayLike, surfaces: WrapSet, R_WS: ArrayLike,
            p_WS: ArrayLike, k: float = WRAP_STIFFNESS, stiffness: str | None = "exact"
            ) -> Contact:
    """Penalty forces k d n on points inside surfaces, and their stiffness.

    Args:
        points_W: (P, 3) points, world frame [m].
        surf: (P,) index of the surface of each pair.
        surfaces: the surface set.
        R_WS: (S, 3, 3) surface orientations in the world.
        p_WS: (S, 3) surface origins in the world [m].
        k: penalty stiffness [N/m].
        stiffness: "exact" (K = -df/dx incl. curvature), "psd" (k n n^T), or None.

    Returns:
        :class:`Contact` (world frame).
    """
    if stiffness not in ("exact", "psd", None):
        raise ValueError(f"stiffness must be 'exact', 'psd' or None, got {stiffness!r}")
    points_W, surf, R_WS, p_WS = _check(points_W, surf, surfaces, R_WS, p_WS)
    kind = surfaces.kind[surf]
    radii = surfaces.radii[surf]
    p = _local(points_W, surf, R_WS, p_WS)
    s, g, H = _geometry(p, kind, radii, stiffness == "exact")
    gamma = np.sqrt((g * g).sum(axis=1))
    gamma_safe = np.maximum(gamma, _TINY)
    n_S = g / gamma_safe[:, None]
    depth = (1.0 - s) / gamma_safe
    outside_cyl = (kind == CYLINDER) & (np.abs(p[:, 2]) > radii[:, 2])
    depth = np.where(outside_cyl, -np.inf, depth)
    active = depth > 0.0
    R = R_WS[surf]
    n_W = (R * n_S[:, None, :]).sum(axis=2)
    f_W = (k * np.where(active, depth, 0.0))[:, None] * n_W
    K_W = None
    if stiffness == "psd":
        K_W = (k * active)[:, None, None] * (n_W[:, :, None] * n_W[:, None, :])
    elif stiffness == "exact":
        nn = n_S[:, :, None] * n_S[:, None, :]
        # f = k (1 - s) g / gamma^2; df/dp = k[-g g^T/gamma^2 + (1-s)/gamma^2 (H - 2 n n^T H)]
        fac = (np.where(active, 1.0 - s, 0.0) / gamma_safe**2)[:, None, None]
        K_S = k * nn - k * fac * (H - 2.0 * np.matmul(nn, H))
        K_S = np.where(active[:, None, None], K_S, 0.0)
        K_W = np.matmul(np.matmul(R, K_S), R.transpose(0, 2, 1))
    return Contact(depth=depth, normal=n_W, force=f_W, stiffness=K_W)


def depth_normal(points_W: NDArray, surf: NDArray, surfaces: WrapSet, R_WS: NDArray,
                 p_WS: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Fast path of :func:`penetration` for validated arrays (the membrane step's hot path).

    Same results as :func:`penetration`; no input checks (a surface index out of range is not
    caught on the compiled path). Compiled (numba, one loop over the pairs) when
    :data:`~shoulder_drake.muscles.kernels.AVAILABLE`, else numpy; the two paths perform the
    same floating-point operations in the same order and agree bit for bit.

    Args:
        points_W: (P, 3) float points, world [m]; surf: (P,) int surface indices;
        surfaces, R_WS (S, 3, 3), p_WS (S, 3): as for :func:`penetration`.

    Returns:
        depth (P,) [m] and normal (P, 3), world.
    """
    if kernels.AVAILABLE:
        return _depth_normal_kernel(points_W, surf, surfaces.kind, surfaces.radii, R_WS, p_WS)
    return _depth_normal_numpy(points_W, surf, surfaces, R_WS, p_WS)


def _depth_normal_numpy(points_W: NDArray, surf: NDArray, surfaces: WrapSet, R_WS: NDArray,
                        p_WS: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`depth_normal` in numpy, (3, P) layout: the reference of the compiled kernel."""
    d = (points_W - p_WS[surf]).T  # (3, P)
    Rg = R_WS[surf].transpose(1, 2, 0)  # (3, 3, P): Rg[j, k] = R[j, k]
    pS = Rg[0] * d[0] + Rg[1] * d[1] + Rg[2] * d[2]  # p_S = R^T d, (3, P)
    kind = surfaces.kind[surf]
    inv = (1.0 / surfaces.radii[surf]).T  # (3, P)
    cyl = kind == CYLINDER
    inv[2, cyl] = 0.0
    q = pS * inv
    s = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    g = q * inv / np.maximum(s, _TINY)
    gam = np.maximum(np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]), _TINY)
    depth = (1.0 - s) / gam
    depth[cyl & (np.abs(pS[2]) > surfaces.radii[surf, 2])] = -np.inf
    nS = g / gam
    nW = Rg[:, 0] * nS[0] + Rg[:, 1] * nS[1] + Rg[:, 2] * nS[2]  # R n_S, (3, P)
    return depth, nW.T


@kernels._inline
def _to_surface_frame(x0, x1, x2, R_WS, p_WS, s):
    """p_S = R_WSᵀ (x − p_WSo) of the world point x in surface ``s``'s frame, each sum left to right (as
    numpy's matrix products over 3 components)."""
    d0 = x0 - p_WS[s, 0]
    d1 = x1 - p_WS[s, 1]
    d2 = x2 - p_WS[s, 2]
    return (R_WS[s, 0, 0] * d0 + R_WS[s, 1, 0] * d1 + R_WS[s, 2, 0] * d2,
            R_WS[s, 0, 1] * d0 + R_WS[s, 1, 1] * d1 + R_WS[s, 2, 1] * d2,
            R_WS[s, 0, 2] * d0 + R_WS[s, 1, 2] * d1 + R_WS[s, 2, 2] * d2)


def _depth_normal_loop(points_W, surf, kind, radii, R_WS, p_WS):
    """:func:`_depth_normal_numpy` pair by pair (compiled): the same operations in the same order
    (sums left to right, ``max(s, _TINY)`` keeping NaN as ``np.maximum`` does), hence bit-equal.
    1/r is taken once per surface (the same IEEE result); the pair loop is branch-free."""
    n_surf = kind.shape[0]
    inv = np.empty((n_surf, 3))
    z_max = np.empty(n_surf)  # |z_S| beyond which depth = -inf: a cylinder's half-length, else inf
    for j in range(n_surf):
        cyl = kind[j] == CYLINDER
        inv[j, 0] = 1.0 / radii[j, 0]
        inv[j, 1] = 1.0 / radii[j, 1]
        inv[j, 2] = 0.0 if cyl else 1.0 / radii[j, 2]
        z_max[j] = radii[j, 2] if cyl else np.inf
    n_pairs = surf.shape[0]
    depth = np.empty(n_pairs)
    normal = np.empty((n_pairs, 3))
    for i in range(n_pairs):
        j = surf[i]
        p0, p1, p2 = _to_surface_frame(points_W[i, 0], points_W[i, 1], points_W[i, 2], R_WS, p_WS, j)
        i0 = inv[j, 0]
        i1 = inv[j, 1]
        i2 = inv[j, 2]
        q0 = p0 * i0
        q1 = p1 * i1
        q2 = p2 * i2
        s = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        s_safe = s if not s < _TINY else _TINY  # np.maximum(s, _TINY), NaN kept
        g0 = q0 * i0 / s_safe
        g1 = q1 * i1 / s_safe
        g2 = q2 * i2 / s_safe
        gam = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        gam = gam if not gam < _TINY else _TINY
        dep = (1.0 - s) / gam
        depth[i] = -np.inf if abs(p2) > z_max[j] else dep
        n0 = g0 / gam
        n1 = g1 / gam
        n2 = g2 / gam
        normal[i, 0] = R_WS[j, 0, 0] * n0 + R_WS[j, 0, 1] * n1 + R_WS[j, 0, 2] * n2  # n_W = R n_S
        normal[i, 1] = R_WS[j, 1, 0] * n0 + R_WS[j, 1, 1] * n1 + R_WS[j, 1, 2] * n2
        normal[i, 2] = R_WS[j, 2, 0] * n0 + R_WS[j, 2, 1] * n1 + R_WS[j, 2, 2] * n2
    return depth, normal


# error_model="numpy": IEEE division (inf/NaN, as numpy) instead of ZeroDivisionError.
_depth_normal_kernel = (kernels.numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")(
    _depth_normal_loop) if kernels.numba is not None else _depth_normal_loop)


def project_outside(points_W: ArrayLike, surf: ArrayLike, surfaces: WrapSet, R_WS: ArrayLike,
                    p_WS: ArrayLike, clearance: float = 0.0) -> NDArray[np.float64]:
    """Move points found inside their surface onto it, plus ``clearance`` along the normal.

    Spheres and cylinders: radial projection (exact closest point). Ellipsoids: points near
    the surface (s > 0.5) take four Newton steps along the gradient (close to the closest
    point) and are then scaled radially onto the surface; deeper points are scaled radially,
    p_S / s (on the surface, not the closest point). Then ``clearance`` along the outward
    normal there; moving outward along the outward normal of a convex surface never re-enters
    it. Points outside (or beyond a
    cylinder's ends) are returned unchanged. When several pairs name the same point, only
    this pair's surface is considered: call repeatedly for overlapping surfaces.

    Args:
        points_W: (P, 3) points, world [m].
        surf: (P,) surface index per point.
        surfaces: the surface set.
        R_WS, p_WS: surface poses in the world.
        clearance: distance left between the surface and a projected point [m], >= 0.

    Returns:
        (P, 3) projected points, world [m].
    """
    if clearance < 0.0:
        raise ValueError(f"clearance must be >= 0, got {clearance}")
    points_W, surf, R_WS, p_WS = _check(points_W, surf, surfaces, R_WS, p_WS)
    kind = surfaces.kind[surf]
    radii = surfaces.radii[surf]
    p = _local(points_W, surf, R_WS, p_WS)
    s, g, _ = _geometry(p, kind, radii, False)
    inside = s < 1.0
    inside &= ~((kind == CYLINDER) & (np.abs(p[:, 2]) > radii[:, 2]))
    # A point at the very centre has no direction: push it along the surface's x axis.
    centre = s < _TINY
    p = np.where(centre[:, None], radii * np.array([_TINY, 0.0, 0.0]), p)
    s, g, _ = _geometry(p, kind, radii, False)
    scale = 1.0 / np.maximum(s, _TINY)
    on = np.where((kind == CYLINDER)[:, None], p * np.stack([scale, scale, np.ones_like(s)], 1),
                  p * scale[:, None])
    # Ellipsoid points near the surface (s > 0.5): Newton steps along the gradient instead,
    # q <- q + (1 - s)/|grad s| n, which converge to (nearly) the closest surface point; the
    # radial map is not orthogonal and makes the drape's projected iteration cycle.
    near = (kind == ELLIPSOID) & (s > 0.5)
    if np.any(near):
        q = p[near]
        for _ in range(4):
            sq, gq, _ = _geometry(q, kind[near], radii[near], False)
            gam = np.maximum(np.linalg.norm(gq, axis=1), _TINY)
            q = q + ((1.0 - sq) / gam**2)[:, None] * gq
        sq, _, _ = _geometry(q, kind[near], radii[near], False)
        q = q / sq[:, None]  # land exactly on the surface (a tiny radial correction)
        on[near] = q
    _, g_on, _ = _geometry(on, kind, radii, False)
    n = g_on / np.maximum(np.linalg.norm(g_on, axis=1), _TINY)[:, None]
    new_S = on + clearance * n
    new_W = (R_WS[surf] * new_S[:, None, :]).sum(axis=2) + p_WS[surf]
    return np.where(inside[:, None], new_W, points_W)
