"""Segment mesh: counts, fibre directions, draping over wrap surfaces (no node inside, taut
path), via-lines, input checks."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.muscles.drape import DRAPE_CLEARANCE
from shoulder_drake.muscles.mesh import loft_segment, resample_polyline, triangulate_grid
from shoulder_drake.muscles.wrap import WrapSet, WrapSurface, penetration

ORIGIN = np.array([[-0.1, 0.02, -0.01], [-0.1, 0.02, 0.0], [-0.1, 0.02, 0.01]])
INSERTION = np.array([[0.1, 0.02, -0.008], [0.1, 0.02, 0.008]])
SURF = WrapSet.from_surfaces([
    WrapSurface("sphere", (0.03,), "ball"),
    WrapSurface("cylinder", (0.025, 0.05), "drum"),
    WrapSurface("ellipsoid", (0.04, 0.03, 0.035), "egg"),
])
I3 = np.stack([np.eye(3)] * 3)
ORIGINS = np.zeros((3, 3))


def test_counts_and_attachment_nodes():
    m = loft_segment(ORIGIN, INSERTION, n_across=4, n_along=7)
    assert m.nodes.shape == (28, 3)
    assert m.triangles.shape == (2 * 6 * 3, 3)
    assert m.grid.shape == (7, 4)
    np.testing.assert_array_equal(m.origin_nodes, [0, 1, 2, 3])
    np.testing.assert_array_equal(m.insertion_nodes, [24, 25, 26, 27])
    # attachment lines resampled by arc length to n_across points, ends kept
    np.testing.assert_allclose(m.nodes[m.origin_nodes], resample_polyline(ORIGIN, 4))
    np.testing.assert_allclose(m.nodes[m.origin_nodes][[0, -1]], ORIGIN[[0, -1]])
    np.testing.assert_allclose(np.diff(m.nodes[m.insertion_nodes][:, 2]), 16e-3 / 3)
    np.testing.assert_allclose(m.s_along[m.origin_nodes], 0.0)
    np.testing.assert_allclose(m.s_along[m.insertion_nodes], 1.0)
    # every triangle has positive area and the same orientation
    X = m.nodes
    t = m.triangles
    nrm = np.cross(X[t[:, 1]] - X[t[:, 0]], X[t[:, 2]] - X[t[:, 0]])
    assert np.all(nrm @ nrm[0] > 0)


def test_resample_is_by_arc_length():
    pts = resample_polyline(np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.3, 0]]), 5)
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), 0.1, atol=1e-15)


def test_triangulation_alternates_diagonals_and_covers_grid():
    t = triangulate_grid(3, 3)
    assert len(t) == 8
    assert len(np.unique(np.sort(t, axis=1), axis=0)) == 8
    # quads (0,0) (nodes 0,1,3,4) and (0,1) (nodes 1,2,4,5) use different diagonals
    assert set(t[0]) & set(t[1]) == {0, 4}
    assert set(t[2]) & set(t[3]) == {2, 4}


@pytest.mark.parametrize("sid", [0, 1, 2])
def test_fibres_unit_in_plane_and_origin_to_insertion(sid):
    m = loft_segment(ORIGIN, INSERTION, 4, 15, surfaces=SURF, surface_ids=[sid], R_WS=I3, p_WS=ORIGINS)
    np.testing.assert_allclose(np.linalg.norm(m.fibre_dirs, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(m.fibre_2d, axis=1), 1.0, rtol=1e-12)
    X, t = m.nodes, m.triangles
    nrm = np.cross(X[t[:, 1]] - X[t[:, 0]], X[t[:, 2]] - X[t[:, 0]])
    assert np.abs(np.einsum("ek,ek->e", nrm, m.fibre_dirs)).max() < 1e-12 * np.abs(nrm).max()
    # along each quad's longitudinal edges (grid i -> i+1 is origin -> insertion)
    g = m.grid
    long_edge = (X[g[1:, :-1]] - X[g[:-1, :-1]]).reshape(-1, 3)
    per_quad = m.fibre_dirs[0::2]
    assert np.all(np.einsum("ek,ek->e", per_quad, long_edge) > 0.9 * np.linalg.norm(long_edge, axis=1))


@pytest.mark.parametrize("sid", [0, 1, 2])
def test_draped_nodes_are_outside_the_surface(sid):
    m = loft_segment(ORIGIN, INSERTION, 5, 21, surfaces=SURF, surface_ids=[sid], R_WS=I3, p_WS=ORIGINS)
    d, _ = penetration(m.nodes, np.full(len(m.nodes), sid), SURF, I3, ORIGINS)
    assert np.all(d < 0.0)
    # and actually wrapped: the straight loft passes through the surface, the drape touches it
    straight = loft_segment(ORIGIN, INSERTION, 5, 21)
    d0, _ = penetration(straight.nodes, np.full(len(m.nodes), sid), SURF, I3, ORIGINS)
    assert d0.max() > 0.004
    assert d.max() > -3 * DRAPE_CLEARANCE


def test_drape_is_the_taut_string_over_a_sphere():
    # Centre fibre line in the plane z = 0 from (-0.1, 0.02) to (0.1, 0.02) over a ball of
    # radius r = 0.03 (+ clearance): length = 2 sqrt(d^2 - r^2) + r (pi - 2 acos(r/d) - 2 phi)
    # with d = |end| and phi = atan(0.02/0.1) the ends' elevation.
    insertion = np.array([[0.1, 0.02, -0.01], [0.1, 0.02, 0.01]])
    m = loft_segment(ORIGIN, insertion, 3, 41, surfaces=SURF, surface_ids=[0], R_WS=I3, p_WS=ORIGINS)
    line = m.nodes[m.grid[:, 1]]
    assert np.abs(line[:, 2]).max() < 1e-12
    r = 0.03 + DRAPE_CLEARANCE
    end = np.array([-0.1, 0.02])
    d = np.linalg.norm(end)
    phi = np.arctan2(0.02, 0.1)
    arc = np.pi - 2 * np.arccos(r / d) - 2 * phi
    expected = 2 * np.sqrt(d * d - r * r) + r * arc
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    assert length == pytest.approx(expected, rel=2e-3)
    # evenly spaced nodes (the relaxation minimises sum of squared edge lengths)
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    assert seg.max() / seg.min() < 1.05


def test_via_lines_are_node_rows():
    via = np.array([[0.0, 0.06, -0.01], [0.0, 0.06, 0.01]])
    m = loft_segment(ORIGIN, INSERTION, 3, 11, via_lines=[via])
    rows = np.linalg.norm(m.nodes[m.grid] - resample_polyline(via, 3)[None], axis=2).max(axis=1)
    assert rows.min() < 1e-14
    assert m.nodes[:, 1].max() == pytest.approx(0.06)


def test_bad_input():
    with pytest.raises(ValueError, match="origin_line"):
        loft_segment(np.zeros((1, 3)), INSERTION, 3, 5, name="seg")
    with pytest.raises(ValueError, match="insertion_line: the line has zero length"):
        loft_segment(ORIGIN, np.zeros((2, 3)), 3, 5)
    with pytest.raises(ValueError, match="n_across"):
        loft_segment(ORIGIN, INSERTION, 1, 5)
    with pytest.raises(ValueError, match="NaN"):
        loft_segment(ORIGIN * np.nan, INSERTION, 3, 5)
    with pytest.raises(ValueError, match="too small"):
        loft_segment(ORIGIN, INSERTION, 3, 2, via_lines=[ORIGIN + [0.05, 0, 0]])


def test_tendon_row_is_attached_and_at_its_length():
    # Straight lines 0.2 m long: the penultimate row 15 mm from the insertion (along each line), the rows
    # before it evenly spread over the other 185 mm, and both rows attached at the insertion.
    m = loft_segment(ORIGIN, INSERTION, 3, 6, tendon_length=0.015)
    np.testing.assert_array_equal(m.insertion_nodes, np.concatenate([m.grid[-2], m.grid[-1]]))
    for j in range(3):
        line = m.nodes[m.grid[:, j]]
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        assert seg[-1] == pytest.approx(0.015, rel=1e-9)
        np.testing.assert_allclose(seg[:-1], (seg.sum() - 0.015) / 4, rtol=1e-9)
    # over a wrap surface the moved rows stay outside it, and the tendon row sits at 15 mm (chord)
    w = loft_segment(ORIGIN, INSERTION, 3, 9, surfaces=SURF, surface_ids=[0], R_WS=I3, p_WS=ORIGINS,
                     tendon_length=0.015)
    d, _ = penetration(w.nodes, np.full(len(w.nodes), 0), SURF, I3, ORIGINS)
    assert np.all(d < 1e-9)
    gap = np.linalg.norm(w.nodes[w.grid[-1]] - w.nodes[w.grid[-2]], axis=1)
    np.testing.assert_allclose(gap, 0.015, rtol=0.05)
    # without a tendon: only the insertion line is attached
    assert len(loft_segment(ORIGIN, INSERTION, 3, 6).insertion_nodes) == 3
    with pytest.raises(ValueError, match="too long"):
        loft_segment(ORIGIN, INSERTION, 3, 6, tendon_length=0.19)
    with pytest.raises(ValueError, match="free row"):
        loft_segment(ORIGIN, INSERTION, 3, 2, tendon_length=0.015)
