"""Triangle membrane elements over a fibre law and a matrix law, vectorised over all elements.

Every element e has three nodes, a reference configuration (node positions X, the draped
rest mesh), and in its reference plane an orthonormal basis (e1 along edge 0->1, e2 = n x e1).
In that basis the reference edge matrix is Dm = [X1 - X0, X2 - X0] (2x2); the shape-function
gradients are the rows of Dm^-1 (g_1, g_2) and g_0 = -(g_1 + g_2), so that the in-plane
deformation gradient is F = [x1 - x0, x2 - x0] Dm^-1 = sum_i x_i g_i^T (3x2).

The elements of all segments are one :class:`MembraneElements`: reference geometry, fibre directions, the
fibre law and the matrix law with per-element parameters (:mod:`shoulder_drake.muscles.materials`), and the
fibre lines (elements in series along a fibre, whose active law sees the line's mean stretch). Their energy,
forces and stiffness are :mod:`shoulder_drake.muscles.element_forces`.

>>> import numpy as np
>>> from shoulder_drake.muscles.blemker import Blemker2005
>>> X = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0]], float)
>>> el = make_elements(X, np.array([[0, 1, 2]]), fibre_dirs=np.array([[1.0, 0, 0]]),
...                    thickness=0.01, fibre_law=Blemker2005.of(lambda_ofl=1.05))
>>> float(fibre_stretch(el, X * np.array([1.05, 1.0, 1.0]))[0])
1.05
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles import kernels
from shoulder_drake.muscles.blemker import Blemker2005
from shoulder_drake.muscles.corotated import CoRotatedLinear
from shoulder_drake.muscles.materials import FibreLaw, MatrixLaw, per_element



@dataclass(frozen=True)
class MembraneElements:
    """Reference data of triangle membrane elements (all segments together).

    Attributes:
        tris: (E, 3) node indices.
        n_nodes: number of nodes N.
        grad: (E, 3, 2) shape-function gradients g_i in the element basis [1/m].
        area: (E,) reference area A0 [m^2].
        thickness: (E,) thickness t [m].
        volume: (E,) reference volume A0 t [m^3].
        fibre: (E, 2) unit fibre direction a0 in the element basis.
        fibre_coef: (E, 3) c_i = g_i . a0 [1/m], so that F a0 = sum_i c_i x_i.
        segment: (E,) segment index of each element.
        n_segments: number of segments (activations).
        fibre_law: the fibre law, its parameters per element (:class:`~shoulder_drake.muscles.materials.FibreLaw`).
        matrix_law: the matrix law, per element (:class:`~shoulder_drake.muscles.materials.MatrixLaw`).
        basis: (E, 3, 2) the reference in-plane basis (world), for reference.
        line: (E,) fibre line of each element, or None. With lines, the *active* fibre law is
            evaluated at the line's mean stretch (see :func:`line_stretch`), the passive one
            locally.
        line_weight: (E,) w_e = L0_e / sum of L0 over the line (the element's share of its line's
            reference length; L0_e its fibre edge length), or None.
        active_volume: (E,) V_line w_e, the volume whose active energy the element carries, or None.
        n_lines: number of fibre lines (0 without).
        compiled: evaluate them with the compiled kernel where it applies (``MembraneSettings.kernel``).
    """

    tris: NDArray[np.int64]
    n_nodes: int
    grad: NDArray[np.float64]
    area: NDArray[np.float64]
    thickness: NDArray[np.float64]
    volume: NDArray[np.float64]
    fibre: NDArray[np.float64]
    fibre_coef: NDArray[np.float64]
    segment: NDArray[np.int64]
    n_segments: int
    fibre_law: FibreLaw
    matrix_law: MatrixLaw
    basis: NDArray[np.float64] = field(repr=False)
    line: NDArray[np.int64] | None = None
    line_weight: NDArray[np.float64] | None = None
    active_volume: NDArray[np.float64] | None = None
    n_lines: int = 0
    compiled: bool = False

    def __post_init__(self) -> None:
        # "Structure of arrays" copies for the hot path: element index fastest.
        object.__setattr__(self, "_grad_T", np.ascontiguousarray(self.grad.transpose(1, 2, 0)))
        object.__setattr__(self, "_coef_T", np.ascontiguousarray(self.fibre_coef.T))
        object.__setattr__(self, "_tris_T", np.ascontiguousarray(self.tris.T))
        object.__setattr__(self, "_scatter_T",
                           (3 * self.tris.T[:, None, :] + np.arange(3)[None, :, None]).ravel())

    @property
    def n_elements(self) -> int:
        return len(self.tris)


def element_basis(X: ArrayLike, tris: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Orthonormal in-plane basis of each triangle: e1 along edge 0->1, e2 = n x e1.

    Args:
        X: (N, 3) node positions [m].
        tris: (E, 3) node indices.

    Returns:
        basis (E, 3, 2) with columns e1, e2 (world), and unit normals (E, 3).

    Raises:
        ValueError: for a degenerate (zero-area) triangle.
    """
    X = np.asarray(X, dtype=float)
    tris = np.asarray(tris, dtype=np.int64)
    d1 = X[tris[:, 1]] - X[tris[:, 0]]
    d2 = X[tris[:, 2]] - X[tris[:, 0]]
    nrm = np.cross(d1, d2)
    a2 = np.linalg.norm(nrm, axis=1)
    l1 = np.linalg.norm(d1, axis=1)
    bad = (a2 <= 1e-14 * np.maximum(l1, 1e-300) ** 2) | ~np.isfinite(a2)
    if np.any(bad):
        raise ValueError(f"degenerate triangle(s) (zero area): element indices {np.flatnonzero(bad)[:10]}")
    n = nrm / a2[:, None]
    e1 = d1 / l1[:, None]
    e2 = np.cross(n, e1)
    return np.stack([e1, e2], axis=2), n


def make_elements(X: ArrayLike, tris: ArrayLike, fibre_dirs: ArrayLike, thickness: ArrayLike,
                  fibre_law: FibreLaw | None = None, matrix_law: MatrixLaw | None = None,
                  segment: ArrayLike | None = None, n_segments: int | None = None,
                  line: ArrayLike | None = None, line_length0: ArrayLike | None = None, compiled: bool = False
                  ) -> MembraneElements:
    """Reference data of the elements from the reference mesh.

    Args:
        X: (N, 3) reference node positions (the stress-free draped mesh), world [m].
        tris: (E, 3) node indices.
        fibre_dirs: (E, 3) fibre directions in the world (projected into each element's
            plane and normalised) or (E, 2) directions already in the element basis.
        thickness: thickness t [m], scalar or (E,).
        fibre_law: the fibre law, parameters scalar or (E,) (default: Blemker 2005 at its defaults).
        matrix_law: the matrix law, parameters scalar or (E,) (default: co-rotated linear at its defaults).
        segment: (E,) segment index per element (default all 0).
        n_segments: number of segments (default max(segment) + 1).
        line: optional (E,) fibre-line index of each element (see :class:`MembraneElements`);
            then ``line_length0`` (E,) gives each element's reference fibre length L0_e [m].
        compiled: evaluate with the compiled kernel where it applies (:mod:`shoulder_drake.muscles.kernels`).

    Returns:
        :class:`MembraneElements`.

    Raises:
        ValueError: on bad shapes, non-positive thickness, or a fibre normal to its element.
    """
    X = np.asarray(X, dtype=float)
    tris = np.asarray(tris, dtype=np.int64)
    if X.ndim != 2 or X.shape[1] != 3 or not np.all(np.isfinite(X)):
        raise ValueError(f"X must be a finite (N, 3) array, got shape {X.shape}")
    if tris.ndim != 2 or tris.shape[1] != 3 or tris.min(initial=0) < 0 or tris.max(initial=0) >= len(X):
        raise ValueError(f"tris must be (E, 3) indices into X (N = {len(X)})")
    E = len(tris)
    basis, _ = element_basis(X, tris)
    d1 = X[tris[:, 1]] - X[tris[:, 0]]
    d2 = X[tris[:, 2]] - X[tris[:, 0]]
    Dm = np.stack([np.einsum("eka,ek->ea", basis, d1), np.einsum("eka,ek->ea", basis, d2)], axis=2)
    det = Dm[:, 0, 0] * Dm[:, 1, 1] - Dm[:, 0, 1] * Dm[:, 1, 0]
    Dinv = np.stack([np.stack([Dm[:, 1, 1], -Dm[:, 0, 1]], 1),
                     np.stack([-Dm[:, 1, 0], Dm[:, 0, 0]], 1)], 1) / det[:, None, None]
    # F = Ds Dm^-1 with Ds = [x1-x0, x2-x0]  =>  g_1 = Dinv[0, :], g_2 = Dinv[1, :], g_0 = -(g_1+g_2)
    g1, g2 = Dinv[:, 0, :], Dinv[:, 1, :]
    grad = np.stack([-(g1 + g2), g1, g2], axis=1)
    area = 0.5 * np.abs(det)

    fd = np.asarray(fibre_dirs, dtype=float)
    if fd.shape == (E, 3):
        a0 = np.einsum("eka,ek->ea", basis, fd)
    elif fd.shape == (E, 2):
        a0 = fd
    else:
        raise ValueError(f"fibre_dirs must be (E, 3) or (E, 2) with E = {E}, got {fd.shape}")
    na = np.linalg.norm(a0, axis=1)
    norm3 = np.linalg.norm(fd, axis=1)
    if np.any(~np.isfinite(na)) or np.any(na <= 1e-6 * np.maximum(norm3, 1e-300)):
        raise ValueError("fibre_dirs: a fibre direction is zero or normal to its element")
    a0 = a0 / na[:, None]

    t = per_element(thickness, E, "thickness")
    fibre_law = (fibre_law if fibre_law is not None else Blemker2005()).broadcast(E)
    matrix_law = (matrix_law if matrix_law is not None else CoRotatedLinear.of()).broadcast(E)
    seg = np.zeros(E, dtype=np.int64) if segment is None else np.asarray(segment, dtype=np.int64)
    if seg.shape != (E,) or (E and seg.min() < 0):
        raise ValueError("make_elements: segment must be (E,) non-negative indices")
    n_seg = int(seg.max(initial=-1) + 1) if n_segments is None else int(n_segments)
    if E and seg.max() >= n_seg:
        raise ValueError("make_elements: segment index >= n_segments")
    line_arr = weight = active = None
    n_lines = 0
    if line is not None:
        line_arr = np.asarray(line, dtype=np.int64)
        L0 = np.asarray(line_length0, dtype=float) if line_length0 is not None else None
        if line_arr.shape != (E,) or (E and line_arr.min() < 0) or L0 is None or L0.shape != (E,) \
                or not np.all(np.isfinite(L0) & (L0 > 0)):
            raise ValueError("make_elements: line must be (E,) non-negative indices with (E,) positive line_length0")
        n_lines = int(line_arr.max(initial=-1) + 1)
        total = np.bincount(line_arr, weights=L0, minlength=n_lines)
        weight = L0 / total[line_arr]
        active = np.bincount(line_arr, weights=area * t, minlength=n_lines)[line_arr] * weight
    return MembraneElements(
        tris=tris, n_nodes=len(X), grad=grad, area=area, thickness=t, volume=area * t,
        fibre=a0, fibre_coef=np.einsum("eia,ea->ei", grad, a0), segment=seg, n_segments=n_seg,
        fibre_law=fibre_law, matrix_law=matrix_law, basis=basis,
        line=line_arr, line_weight=weight, active_volume=active, n_lines=n_lines, compiled=compiled,
    )


def subset_elements(elems: MembraneElements, index: ArrayLike) -> MembraneElements:
    """The elements ``index`` (same nodes, same segments), e.g. those touching given nodes.

    Args:
        elems: the elements.
        index: element indices or a boolean mask (E,).

    Returns:
        A :class:`MembraneElements` with the selected elements only.
    """
    idx = np.arange(elems.n_elements)[np.asarray(index)]
    return MembraneElements(
        tris=elems.tris[idx], n_nodes=elems.n_nodes, grad=elems.grad[idx], area=elems.area[idx],
        thickness=elems.thickness[idx], volume=elems.volume[idx], fibre=elems.fibre[idx],
        fibre_coef=elems.fibre_coef[idx], segment=elems.segment[idx], n_segments=elems.n_segments,
        fibre_law=elems.fibre_law.take(idx), matrix_law=elems.matrix_law.take(idx), basis=elems.basis[idx],
        line=None if elems.line is None else elems.line[idx],
        line_weight=None if elems.line_weight is None else elems.line_weight[idx],
        active_volume=None if elems.active_volume is None else elems.active_volume[idx],
        n_lines=elems.n_lines, compiled=elems.compiled)


def deformation_gradient(elems: MembraneElements, x: ArrayLike) -> NDArray[np.float64]:
    """In-plane deformation gradient F = sum_i x_i g_i^T of each element.

    Args:
        elems: the elements.
        x: (N, 3) current node positions, world [m].

    Returns:
        (E, 3, 2) F (world x reference basis) [-].
    """
    xe = np.asarray(x, dtype=float)[elems.tris]  # (E, 3 nodes, 3)
    return np.matmul(xe.transpose(0, 2, 1), elems.grad)


def fibre_stretch(elems: MembraneElements, x: ArrayLike) -> NDArray[np.float64]:
    """Fibre stretch lambda = |F a0| of each element [-] (compiled where numba is, bit for bit
    :func:`fibre_stretch_numpy`)."""
    compiled = compiled_stretch(elems, x)
    return compiled[1] if compiled is not None else fibre_stretch_numpy(elems, x)


def fibre_stretch_numpy(elems: MembraneElements, x: ArrayLike) -> NDArray[np.float64]:
    """:func:`fibre_stretch` in numpy, the reference."""
    m = np.einsum("ei,eik->ek", elems.fibre_coef, np.asarray(x, dtype=float)[elems.tris])
    return np.linalg.norm(m, axis=1)


def compiled_stretch(elems: MembraneElements, x: ArrayLike):
    """(F a0 (3, E), λ, λ̄) from :func:`shoulder_drake.muscles.kernels.fibre_line_stretch`, or None without numba."""
    if not kernels.AVAILABLE:
        return None
    x = np.ascontiguousarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] != elems.n_nodes:
        return None  # numpy's path, which says what is wrong (the loop would not check the indices)
    line = elems.line if elems.line is not None else _NO_LINES
    weight = elems.line_weight if elems.line is not None else _NO_WEIGHTS
    return kernels.fibre_line_stretch(elems.tris, elems.fibre_coef, x, line, weight, elems.n_lines)


_NO_LINES = np.zeros(0, dtype=np.int64)
_NO_WEIGHTS = np.zeros(0)


def line_stretch(elems: MembraneElements, x: ArrayLike) -> NDArray[np.float64]:
    """Mean fibre stretch of each element's fibre line, lambda_bar = sum_e w_e lambda_e (E,).

    Why the active law sees the line's mean stretch: on the descending limb of the active
    force-length curve (r > 1) a fibre discretised into elements in series is unstable, and the
    strain localises in one element (measured on the default muscles: element stretches 0.6-1.7 at
    a = 1 in flexion, a mesh artefact, not resolved sarcomere non-uniformity). Applying the active
    law to the whole fibre, as it is measured (whole fibres and muscles, Gordon et al. 1966), keeps
    the force-length relation and removes the instability; the passive law stays local (it is
    monotonic), and :func:`line_uniformity_modulus` keeps the line's elements evenly stretched.
    Without lines this is the element's own stretch.
    """
    compiled = compiled_stretch(elems, x)
    return compiled[2] if compiled is not None else line_stretch_numpy(elems, x)


def line_stretch_numpy(elems: MembraneElements, x: ArrayLike) -> NDArray[np.float64]:
    """:func:`line_stretch` in numpy, the reference."""
    lam = fibre_stretch_numpy(elems, x)
    if elems.line is None:
        return lam
    mean = np.bincount(elems.line, weights=elems.line_weight * lam, minlength=elems.n_lines)
    return mean[elems.line]


def line_uniformity_modulus(law: FibreLaw) -> NDArray[np.float64]:
    """kappa [Pa] of the fibre-line uniformity energy 1/2 kappa V_line sum_e w_e (lambda_e - lambda_bar)^2.

    With the active law at the line's mean stretch, nothing but the passive law (which acts only
    beyond lambda_ofl) and the very soft matrix would resist strain moving between the elements of a
    line: they could bunch up at no cost. This energy resists non-uniform stretch along a fibre with
    the passive fibre law's own stiffness at the optimal length, d(sigma_p)/d(lambda) at lambda_ofl+
    (:meth:`~shoulder_drake.muscles.materials.FibreLaw.uniformity_modulus`), and is zero (with zero force)
    for a uniformly stretched line: the whole-fibre force-length relation is untouched.
    """
    return law.uniformity_modulus()
