"""Structured triangle mesh of one membrane segment, lofted between its attachment lines and
draped over its wrap surfaces at the rest pose (the stress-free reference, DESIGN §4).

Workflow:

1. the origin line, optional via-lines and the insertion line (ordered points across the
   width, world frame at the rest pose) are each resampled by arc length to ``n_across``
   points;
2. each longitudinal fibre line j (origin[j] -> via[j] ... -> insertion[j]) gets ``n_along``
   nodes, straight between consecutive control lines (a polyline loft: the via-lines act like
   OpenSim via points); nodes are shared out over the spans in proportion to the spans' mean
   lengths, and via-line points are nodes;
3. draping: per fibre line, interior nodes are pushed out of the wrap surfaces (onto the
   surface plus ``clearance``) and relaxed towards the shortest path (smoothing of the
   polyline with its span ends held, which minimises sum |x_{i+1} - x_i|^2, i.e. the taut
   string with even spacing), by projected red-black SOR (Gauss-Seidel once it stalls) until
   nodes stop moving; via points and attachment nodes stay where they are (an attachment
   inside a surface is left there: only interior nodes are draped and checked);
   (:mod:`shoulder_drake.muscles.drape`: :func:`~shoulder_drake.muscles.drape.drape` is the numpy
   reference, :func:`~shoulder_drake.muscles.drape.drape_compiled` the same iteration compiled, bit-identical);
4. every quad of the grid is split into two triangles (alternating diagonals); the fibre
   direction of both is the mean of the quad's two longitudinal edges (origin -> insertion),
   also given in each element's reference basis (:func:`shoulder_drake.muscles.elements.element_basis`).

Node numbering: ``grid[i, j] = i * n_across + j`` (i = 0 at the origin line), which keeps the
stiffness bandwidth at about 3 (n_across + 1).

>>> import numpy as np
>>> from shoulder_drake.muscles.mesh import loft_segment
>>> origin = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.04]])
>>> insertion = np.array([[0.1, 0.0, 0.0], [0.1, 0.0, 0.04]])
>>> m = loft_segment(origin, insertion, n_across=3, n_along=5)
>>> m.nodes.shape, m.triangles.shape, m.origin_nodes.tolist()
((15, 3), (16, 3), [0, 1, 2])
>>> np.round(m.fibre_dirs[0], 6).tolist()
[1.0, 0.0, 0.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shoulder_drake.muscles.elements import element_basis
from shoulder_drake.muscles.drape import DRAPE_CLEARANCE, drape, drape_compiled
from shoulder_drake.muscles.wrap import WrapSet, penetration, project_outside



@dataclass(frozen=True)
class SegmentMesh:
    """Mesh of one segment at the rest pose (world frame).

    Attributes:
        nodes: (N, 3) node positions [m], N = n_along * n_across.
        triangles: (E, 3) node indices, E = 2 (n_along - 1)(n_across - 1).
        fibre_dirs: (E, 3) unit fibre directions (origin -> insertion), world.
        fibre_2d: (E, 2) the same in each element's reference basis (unit).
        grid: (n_along, n_across) node index of each grid point.
        origin_nodes: (n_across,) node indices of the origin line (= grid[0]).
        insertion_nodes: node indices attached at the insertion: the insertion line (= grid[-1]), and
            with a tendon (``loft_segment(tendon_length=...)``) also the row before it (= grid[-2:]).
        s_along: (N,) normalised arc length along the node's fibre line, 0 at the origin, 1 at
            the insertion.
        element_line: (E,) the fibre line (grid column) of each triangle's longitudinal edge.
        element_edge_length: (E,) that edge's reference length [m].
    """

    nodes: NDArray[np.float64]
    triangles: NDArray[np.int64]
    fibre_dirs: NDArray[np.float64]
    fibre_2d: NDArray[np.float64]
    grid: NDArray[np.int64]
    origin_nodes: NDArray[np.int64]
    insertion_nodes: NDArray[np.int64]
    s_along: NDArray[np.float64]
    element_line: NDArray[np.int64] | None = None
    element_edge_length: NDArray[np.float64] | None = None

    @property
    def n_along(self) -> int:
        return self.grid.shape[0]

    @property
    def n_across(self) -> int:
        return self.grid.shape[1]

    def reference_area(self) -> float:
        """Total reference area of the mesh [m^2]."""
        X = self.nodes
        t = self.triangles
        return float(0.5 * np.linalg.norm(np.cross(X[t[:, 1]] - X[t[:, 0]], X[t[:, 2]] - X[t[:, 0]]),
                                          axis=1).sum())


def _check_line(line: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(line, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) < 2:
        raise ValueError(f"{name}: expected an ordered (k >= 2, 3) array of points [m], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.linalg.norm(np.diff(arr, axis=0), axis=1).sum() <= 1e-9:
        raise ValueError(f"{name}: the line has zero length (all points coincide)")
    return arr


def resample_polyline(points: ArrayLike, n: int) -> NDArray[np.float64]:
    """n points evenly spaced by arc length along a polyline (ends kept).

    Args:
        points: (k, 3) polyline vertices [m].
        n: number of output points, >= 2.

    Returns:
        (n, 3) points [m].
    """
    P = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, P[:, k]) for k in range(3)], axis=1)


def fibre_constant_thickness(mesh: "SegmentMesh", mean_thickness: float) -> NDArray[np.float64]:
    """Per-element thickness (E,) that keeps every fibre's cross-section constant along its line.

    A muscle fibre keeps its cross-section from origin to insertion, so a fan-shaped muscle is thicker
    where it is narrow. In the structured mesh each triangle's fibre part is a string along its own
    longitudinal edge (see :func:`loft_segment`), carrying the cross-section t_e A_e / L_e (A_e area,
    L_e edge length). Along each column of triangles (the same side of the same fibre line, row after
    row) the thickness is set to ``mean_thickness * (sum A / sum L) / (A_e / L_e)`` (sums over the
    column): the cross-section is then the column's volume at ``mean_thickness`` over its length at
    every row, so each column, and the whole membrane, keeps the volume ``mean_thickness * area``
    exactly (hence the maximal isometric force sigma_max V / L_fibre that the thickness was chosen
    for), also where the rows are unevenly spaced (via-lines, draping). Without it, a uniform membrane
    converging 7:1 (infraspinatus) pulls its narrow end past the force-length optimum and the fibre
    strain localises (measured: stretch 0.6-1.7 at a = 0.2).

    Args:
        mesh: the segment's mesh.
        mean_thickness: the segment's thickness (m), e.g. from its maximal isometric force.

    Returns:
        (E,) thickness of each triangle [m], in the order of ``mesh.triangles``.

    Raises:
        ValueError: if ``mean_thickness`` is not a positive finite number.
    """
    if not (np.isfinite(mean_thickness) and mean_thickness > 0.0):
        raise ValueError(f"fibre_constant_thickness: mean_thickness must be > 0 m and finite, got {mean_thickness!r}")
    X, tris = mesh.nodes, mesh.triangles
    area = 0.5 * np.linalg.norm(np.cross(X[tris[:, 1]] - X[tris[:, 0]], X[tris[:, 2]] - X[tris[:, 0]]), axis=1)
    na, nc = mesh.n_along, mesh.n_across
    P = X[mesh.grid]
    edge = np.linalg.norm(P[1:] - P[:-1], axis=2)  # (na-1, nc)
    L = np.stack([edge[:, :-1], edge[:, 1:]], axis=2)  # (na-1, nc-1, 2): each triangle's longitudinal edge
    A = area.reshape(na - 1, nc - 1, 2)
    # the column's cross-section at uniform thickness, volume / length (rows are axis 0)
    section = A.sum(axis=0, keepdims=True) / L.sum(axis=0, keepdims=True)
    t = mean_thickness * section / (A / L)
    return t.reshape(-1)


def triangulate_grid(n_along: int, n_across: int) -> NDArray[np.int64]:
    """Triangles of a structured grid, node (i, j) = i * n_across + j; alternating diagonals.

    All triangles share the orientation of (grid[0,0], grid[1,0], grid[1,1]).
    """
    i, j = np.meshgrid(np.arange(n_along - 1), np.arange(n_across - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    n00 = i * n_across + j
    n10 = n00 + n_across
    n01 = n00 + 1
    n11 = n10 + 1
    even = (i + j) % 2 == 0
    t1 = np.where(even[:, None], np.stack([n00, n10, n11], 1), np.stack([n00, n10, n01], 1))
    t2 = np.where(even[:, None], np.stack([n00, n11, n01], 1), np.stack([n10, n11, n01], 1))
    return np.stack([t1, t2], axis=1).reshape(-1, 3).astype(np.int64)


def _span_counts(control: NDArray, n_along: int) -> list[int]:
    """Number of node intervals per span between consecutive control lines."""
    n_spans = control.shape[0] - 1
    intervals = n_along - 1
    if intervals < n_spans:
        raise ValueError(f"n_along = {n_along} is too small for {n_spans} spans (via-lines): "
                         f"need n_along >= {n_spans + 1}")
    lengths = np.linalg.norm(np.diff(control, axis=0), axis=2).mean(axis=1)
    share = lengths / lengths.sum() * intervals
    counts = np.maximum(1, np.floor(share).astype(int))
    while counts.sum() < intervals:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > intervals:
        k = np.argmax(np.where(counts > 1, counts - share, -np.inf))
        counts[k] -= 1
    return [int(c) for c in counts]


def _place_tendon_row(P: NDArray, fixed: NDArray, tendon_length: float, name: str) -> NDArray:
    """Re-space the rows of the last span of ``P`` (n_along, n_across, 3) along each fibre line: the
    penultimate row ``tendon_length`` from the insertion, the rows between the span's first row and it
    evenly (arc length along the polylines)."""
    n_along = P.shape[0]
    k0 = int(np.flatnonzero(fixed[:-1])[-1])  # last held row before the insertion (origin or via)
    if n_along - 1 - k0 < 2:
        raise ValueError(f"{name}: a tendon row needs at least one free row before the insertion "
                         f"(n_along = {n_along} with the via-lines)")
    seg = np.linalg.norm(np.diff(P[k0:], axis=0), axis=2)  # (m, n_across)
    s = np.concatenate([np.zeros((1, P.shape[1])), np.cumsum(seg, axis=0)])
    total = s[-1]
    if np.any(total - tendon_length <= 0.25 * total):
        raise ValueError(f"{name}: tendon_length {tendon_length * 1e3:.1f} mm is too long for its fibre lines "
                         f"({total.min() * 1e3:.1f} mm from the last via-line or the origin)")
    m = n_along - 1 - k0  # intervals in the span; the last one is the tendon
    targets = np.vstack([np.linspace(0.0, 1.0, m)[:, None] * (total - tendon_length)[None], total[None]])
    out = P.copy()
    for j in range(P.shape[1]):
        for r in range(1, m):
            k = int(np.clip(np.searchsorted(s[:, j], targets[r, j]) - 1, 0, m - 1))
            t = (targets[r, j] - s[k, j]) / max(seg[k, j], 1e-300)
            out[k0 + r, j] = (1.0 - t) * P[k0 + k, j] + t * P[k0 + k + 1, j]
    return out


def loft_segment(origin_line: ArrayLike, insertion_line: ArrayLike, n_across: int, n_along: int,
                 via_lines: Sequence[ArrayLike] = (), surfaces: WrapSet | None = None,
                 surface_ids: Sequence[int] = (), R_WS: ArrayLike | None = None,
                 p_WS: ArrayLike | None = None, clearance: float = DRAPE_CLEARANCE,
                 name: str = "segment", tendon_length: float = 0.0, compiled_drape: bool = False) -> SegmentMesh:
    """Structured membrane mesh of one segment, lofted and draped at the rest pose.

    Args:
        origin_line: (k, 3) ordered points across the width at the origin, world [m].
        insertion_line: (k', 3) the same at the insertion, in matching order.
        n_across: nodes across the width (>= 2).
        n_along: nodes from origin to insertion (>= 2 + number of via-lines).
        via_lines: optional (k'', 3) lines the mesh passes through, in order.
        surfaces: wrap surfaces (a :class:`WrapSet`), or None for no draping.
        surface_ids: indices of the surfaces this segment wraps over.
        R_WS, p_WS: poses of all ``surfaces`` at the rest pose (world).
        clearance: distance kept between draped nodes and the surfaces [m].
        name: segment name for error messages.
        tendon_length: > 0: the last node row before the insertion is placed this far [m] (along each
            draped fibre line) from the insertion and is attached with it (``insertion_nodes`` = the
            last two rows): a tendon end held on the insertion bone. The rows between the last via-line
            (or the origin) and it are spread evenly again.
        compiled_drape: drape with :func:`drape_compiled` (numba; the same mesh bit for bit, much faster)
            instead of :func:`drape`.

    Returns:
        :class:`SegmentMesh`.

    Raises:
        ValueError: on bad lines or resolution, or if an interior node stays inside a surface.
    """
    if int(n_across) < 2 or int(n_along) < 2:
        raise ValueError(f"{name}: n_across and n_along must be >= 2, got {n_across}, {n_along}")
    n_across, n_along = int(n_across), int(n_along)
    lines = [_check_line(origin_line, f"{name}.origin_line")]
    lines += [_check_line(v, f"{name}.via_lines[{k}]") for k, v in enumerate(via_lines)]
    lines.append(_check_line(insertion_line, f"{name}.insertion_line"))
    control = np.stack([resample_polyline(L, n_across) for L in lines])  # (n_ctrl, n_across, 3)
    counts = _span_counts(control, n_along)
    rows = [control[0:1]]
    fixed = [True]
    for k, c in enumerate(counts):
        t = (np.arange(1, c + 1) / c)[:, None, None]
        rows.append((1.0 - t) * control[k][None] + t * control[k + 1][None])
        fixed += [False] * (c - 1) + [True]
    P = np.concatenate(rows, axis=0)  # (n_along, n_across, 3)
    fixed_arr = np.array(fixed)

    ids = list(surface_ids)
    if ids:
        if surfaces is None or R_WS is None or p_WS is None:
            raise ValueError(f"{name}: surface_ids given without surfaces and their poses")
        P = (drape_compiled if compiled_drape else drape)(P, fixed_arr, surfaces, ids, R_WS, p_WS, clearance)
        inner = P[1:-1].reshape(-1, 3)
        for s in ids:
            d, _ = penetration(inner, np.full(len(inner), s), surfaces, R_WS, p_WS)
            if np.any(d > 0.0):
                raise ValueError(f"{name}: draping left {int(np.sum(d > 0))} node(s) inside wrap "
                                 f"surface {surfaces.names[s]!r} (overlapping surfaces or a via-line "
                                 f"inside a surface?)")

    if tendon_length > 0:
        P = _place_tendon_row(P, fixed_arr, float(tendon_length), name)
        if ids:  # the moved rows lie on chords of the draped lines: out of the surfaces again
            rows = np.flatnonzero(~fixed_arr)
            pts = P[rows].reshape(-1, 3)
            for _ in range(2 if len(ids) > 1 else 1):
                for sid in ids:
                    pts = project_outside(pts, np.full(len(pts), sid), surfaces, R_WS, p_WS, clearance)
            P[rows] = pts.reshape(len(rows), n_across, 3)

    nodes = P.reshape(-1, 3)
    grid = np.arange(n_along * n_across, dtype=np.int64).reshape(n_along, n_across)
    tris = triangulate_grid(n_along, n_across)
    # Fibre direction of each triangle: along its own longitudinal edge (every triangle of the
    # structured grid has exactly one; see triangulate_grid: the first triangle of quad (i, j) holds
    # the edge of line j, the second that of line j + 1). The fibre part of each element is then a
    # string between two consecutive nodes of one fibre line: it pulls exactly along the line. With
    # one direction per quad (the mean of its two edges) the fibre stress of a fan-shaped quad pulls
    # its nodes sideways, which the very soft matrix (E = 1.5 kPa) cannot resist: measured, the
    # membranes crumpled within a few ms at a = 0.2 (fibre stretch 0.6-1.7 with the bones held).
    long_edges = P[1:] - P[:-1]  # (n_along-1, n_across, 3)
    fibre = np.stack([long_edges[:, :-1].reshape(-1, 3), long_edges[:, 1:].reshape(-1, 3)], axis=1).reshape(-1, 3)
    edge_length = np.linalg.norm(fibre, axis=1)
    fibre = fibre / edge_length[:, None]
    cols = np.broadcast_to(np.arange(n_across - 1), (n_along - 1, n_across - 1))
    element_line = np.stack([cols, cols + 1], axis=2).reshape(-1).astype(np.int64)
    basis, normal = element_basis(nodes, tris)
    a2 = np.einsum("eka,ek->ea", basis, fibre)
    na = np.linalg.norm(a2, axis=1)
    if np.any(na < 1e-3):
        raise ValueError(f"{name}: a fibre direction is normal to its element (folded mesh)")
    a2 /= na[:, None]
    fibre_in_plane = np.einsum("eka,ea->ek", basis, a2)
    seg_len = np.linalg.norm(long_edges, axis=2)
    s = np.concatenate([np.zeros((1, n_across)), np.cumsum(seg_len, axis=0)], axis=0)
    s_along = (s / s[-1]).ravel()
    return SegmentMesh(nodes=nodes, triangles=tris, fibre_dirs=fibre_in_plane, fibre_2d=a2,
                       grid=grid, origin_nodes=grid[0].copy(),
                       insertion_nodes=(grid[-2:] if tendon_length > 0 else grid[-1:]).ravel().copy(),
                       s_along=s_along, element_line=element_line, element_edge_length=edge_length)
