"""The uniaxial patch test shared by the membrane tests: a flat strip held at stretch lambda between its
rigid ends, settled, must transmit sigma_max t w (f_p + a f_a) / lambda_ofl (DESIGN §4)."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.muscles.blemker import fibre_stress
from shoulder_drake.muscles.corotated import MATRIX_YOUNG
from shoulder_drake.muscles.integrator import settle
from shoulder_drake.muscles.loads import membrane_loads
from shoulder_drake.muscles.membranes import MembraneState, rest_state
from shoulder_drake.muscles.mesh import loft_segment
from shoulder_drake.muscles.wrap import WrapSet

NO_SURF = WrapSet.from_surfaces([])
NO_POSE = (np.zeros((0, 3, 3)), np.zeros((0, 3)))
THICK = 0.01  # membrane thickness [m] (DESIGN §2 default)


def strip_mesh(L=0.08, w=0.04, n_across=5, n_along=9):
    """A flat strip along x (width along z): 4 x 8 quads by default."""
    return loft_segment([[0, 0, 0], [0, 0, w]], [[L, 0, 0], [L, 0, w]], n_across, n_along)


def hold_and_settle(model, lam, a, amp, seed=1):
    """Ends held at stretch lambda along x, interior perturbed by ``amp`` [m], settled."""
    st = rest_state(model)
    x = st.x * np.array([lam, 1.0, 1.0])
    rng = np.random.default_rng(seed)
    x[model.interior] += rng.normal(scale=amp, size=(len(model.interior), 3))
    st, n = settle(model, MembraneState(x, np.zeros_like(x)), *NO_POSE, np.array([a]), v_tol=1e-10)
    assert n < 5000, "did not settle"
    return st


def assert_uniaxial_transmission(model, st, lam, a, w):
    """The settled strip ``st`` of width ``w`` transmits the fibre law's force along x at both ends."""
    f = membrane_loads(model, st, *NO_POSE).attached_force(np.array([a]))
    F_ins = -f[model.attached_end == 1].sum(axis=0)  # the insertion end is pulled towards -x
    F_org = f[model.attached_end == 0].sum(axis=0)
    expected = fibre_stress(lam, a) * THICK * w  # sigma_max t w (f_p + a f_a) / lambda_ofl
    assert F_ins[0] == pytest.approx(expected, rel=0.01)
    assert F_org[0] == pytest.approx(expected, rel=0.01)
    # the isotropic matrix adds about E (lambda - 1) t w; with it the agreement is much tighter
    assert F_ins[0] == pytest.approx(expected + MATRIX_YOUNG * (lam - 1.0) * THICK * w, rel=2e-3)
    assert np.abs(F_ins[1:]).max() < 1e-6 * expected


def three_strips():
    """Three strips, each draped over its own surface: a sphere, a tilted ellipsoid and a cylinder.

    Returns (segment specs (muscles m0, m1, m2), surfaces, R_WS (3, 3, 3), p_WS (3, 3))."""
    from scipy.spatial.transform import Rotation

    from shoulder_drake.muscles.membranes import SegmentSpec
    from shoulder_drake.muscles.wrap import WrapSurface

    surf = WrapSet.from_surfaces([WrapSurface("sphere", (0.035,), "ball"),
                                  WrapSurface("ellipsoid", (0.05, 0.035, 0.04), "egg"),
                                  WrapSurface("cylinder", (0.03, 0.05), "drum")])
    R = np.stack([np.eye(3), Rotation.from_rotvec([0.2, 0.1, 0.3]).as_matrix(),
                  Rotation.from_rotvec([0.0, 0.3, 0.0]).as_matrix()])
    p = np.array([[0.0, 0.0, 0.0], [0.01, 0.2, 0.0], [0.0, 0.4, 0.0]])
    specs = []
    for k, (y0, sid) in enumerate([(0.03, 0), (0.23, 1), (0.42, 2)]):
        mesh = loft_segment([[-0.1, y0, -0.01], [-0.1, y0 - 0.005, 0.01]],
                            [[0.09, y0, -0.008], [0.1, y0 + 0.004, 0.012]], 4, 16,
                            surfaces=surf, surface_ids=[sid], R_WS=R, p_WS=p)
        specs.append(SegmentSpec(f"seg{k}", mesh, thickness=THICK, wrap_surfaces=(sid,), muscle=f"m{k}"))
    return specs, surf, R, p
