"""ISB segment frames from landmarks and the shoulder's ISB Euler angles (Wu et al. 2005).

Everything is vectorised: landmarks are arrays (..., 3) (e.g. (T, 3) over frames), rotations
(..., 3, 3) with the segment axes as **columns** (``R_WS[..., :, 0]`` = X axis of S in W), angles
in radians. Frames for a right arm (Wu et al. 2005, J Biomech 38:981, sections 2.3-2.4):

* thorax T: origin IJ; Y from mid(PX, T8) to mid(IJ, C7); Z normal to the plane (IJ, C7,
  mid(PX, T8)) pointing right; X = Y × Z (forward).
* clavicle C: origin SC; Z from SC to AC; X ⟂ Z and Y_T, forward (X = Y_T × Z); Y = Z × X.
* scapula S: origin AA; Z from TS to AA; X normal to the plane (AI, AA, TS) pointing forward
  (X ∝ (TS − AI) × (AA − AI)); Y = Z × X.
* humerus H: origin GH; Y from mid(EL, EM) to GH; X normal to the plane (EL, EM, GH) pointing
  forward (X ∝ Y × (EL − EM)); Z = X × Y (right).

Joint angles, all of the distal frame relative to the thorax frame, ``R_TS = R_WT^T R_WS``, with
right-handed rotations (this fixes every sign below for a right arm):

* scapulothoracic, YXZ (``R_TS = Ry(α) Rx(β) Rz(γ)``): α about Y_T, + = protraction (AA moves
  forward; "internal rotation"); β about the floating X, + = medial (downward) rotation, so
  **upward rotation is −β** (:func:`scapular_upward_rotation`); γ about Z_S, + = posterior tilt.
* sternoclavicular, YXZ: α + = protraction (− = retraction); β + = depression (− = elevation);
  γ + = posterior (backward) axial rotation. With landmarks only (SC, AC) the clavicle frame has
  no axial information: γ is 0 by construction (X_C ⟂ Y_T).
* humerothoracic, YXY (``R_TH = Ry(β) Rx(α) Ry(γ)``): β = plane of elevation (0 = abduction,
  +π/2 = forward flexion); α = elevation, **negative** when the arm is raised (ISB), chosen in
  [−π, 0]; γ = axial rotation, + = internal rotation. :func:`humerothoracic_elevation` = −α ∈
  [0, π], the angle between Y_H and Y_T. At α = 0 or −π (gimbal lock) β is set to 0 and γ takes
  the whole rotation about Y.

>>> import numpy as np
>>> ij, c7, pxt8 = np.zeros(3), np.array([-0.1, 0.0, 0.0]), np.array([-0.05, -0.17, 0.0])
>>> R_WT, o_T = thorax_frame(ij, c7, pxt8)
>>> gh = np.array([-0.03, -0.02, 0.17])
>>> # arm raised forward 90°: elbow in front of GH, epicondyles side by side
>>> em, el = gh + [0.28, 0.0, -0.03], gh + [0.28, 0.0, 0.03]
>>> R_WH, o_H = humerus_frame(gh, em, el)
>>> plane, elev, axial = humerothoracic_angles(R_WT, R_WH)
>>> np.degrees([plane, elev, axial]).round(6).tolist()
[90.0, -90.0, -90.0]
>>> float(np.degrees(humerothoracic_elevation(R_WT, R_WH)))
90.0
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from shoulder_drake.skeleton.vectors import cross3

# Below this |sin| of the middle YXY angle the decomposition is treated as gimbal-locked
# (numerical guard only; 1e-9 rad of elevation).
_GIMBAL_EPS = 1e-9


class LandmarkGeometryError(ValueError):
    """Landmarks that cannot define a frame (coincident or collinear points)."""


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))  # np.linalg.norm's arithmetic, without its checks
    if (n < 1e-12).any():
        raise LandmarkGeometryError(f"{what}: zero-length axis (coincident or collinear landmarks)")
    return v / n


def _frame(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.stack([x, y, z], axis=-1)


def thorax_frame(ij: np.ndarray, c7: np.ndarray, pxt8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ISB thorax frame.

    Args:
        ij: IJ (..., 3), m.
        c7: C7 (..., 3), m.
        pxt8: mid(PX, T8) (..., 3), m.

    Returns:
        ``(R_WT, p_WoTo)``: rotation (..., 3, 3) and origin (= IJ) (..., 3), in the landmarks'
        frame W.
    """
    ij, c7, pxt8 = (np.asarray(a, dtype=float) for a in (ij, c7, pxt8))
    ijc7 = 0.5 * (ij + c7)
    y = _unit(ijc7 - pxt8, "thorax Y (mid(PX,T8) -> mid(IJ,C7))")
    z = _unit(cross3(c7 - ij, pxt8 - ij), "thorax Z (normal to IJ, C7, mid(PX,T8))")
    x = _unit(cross3(y, z), "thorax X")
    z = cross3(x, y)
    return _frame(x, y, z), ij.copy()


def clavicle_frame(sc: np.ndarray, ac: np.ndarray, R_WT: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ISB clavicle frame (needs the thorax Y axis).

    Args:
        sc: SC (..., 3), m.
        ac: AC (..., 3), m.
        R_WT: thorax rotation (..., 3, 3) from :func:`thorax_frame`.

    Returns:
        ``(R_WC, p_WoCo)``: rotation (..., 3, 3) and origin (= SC) (..., 3).
    """
    sc, ac = np.asarray(sc, dtype=float), np.asarray(ac, dtype=float)
    z = _unit(ac - sc, "clavicle Z (SC -> AC)")
    x = _unit(cross3(np.asarray(R_WT)[..., :, 1], z), "clavicle X (Y_thorax × Z)")
    y = cross3(z, x)
    return _frame(x, y, z), sc.copy()


def scapula_frame(aa: np.ndarray, ts: np.ndarray, ai: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ISB scapula frame.

    Args:
        aa: AA (..., 3), m.
        ts: TS (..., 3), m.
        ai: AI (..., 3), m.

    Returns:
        ``(R_WS, p_WoSo)``: rotation (..., 3, 3) and origin (= AA) (..., 3).
    """
    aa, ts, ai = (np.asarray(a, dtype=float) for a in (aa, ts, ai))
    z = _unit(aa - ts, "scapula Z (TS -> AA)")
    x = _unit(cross3(ts - ai, aa - ai), "scapula X (normal to AI, AA, TS)")
    x = _unit(x - np.sum(x * z, axis=-1, keepdims=True) * z, "scapula X")
    y = cross3(z, x)
    return _frame(x, y, z), aa.copy()


def humerus_frame(gh: np.ndarray, em: np.ndarray, el: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ISB humerus frame (option 1, with the epicondyles).

    Args:
        gh: GH rotation centre (..., 3), m.
        em: EM (..., 3), m.
        el: EL (..., 3), m.

    Returns:
        ``(R_WH, p_WoHo)``: rotation (..., 3, 3) and origin (= GH) (..., 3).
    """
    gh, em, el = (np.asarray(a, dtype=float) for a in (gh, em, el))
    y = _unit(gh - 0.5 * (em + el), "humerus Y (mid(EL,EM) -> GH)")
    x = _unit(cross3(y, el - em), "humerus X (normal to EL, EM, GH)")
    z = cross3(x, y)
    return _frame(x, y, z), gh.copy()


def segment_frames(landmarks: Mapping[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """All ISB frames the given landmarks define.

    Uses C7 or, where C7 is absent, 2·IJC7 − IJ; PXT8 or mid(PX, T8). A segment whose landmarks
    are absent is left out (the clavicle also needs the thorax).

    Args:
        landmarks: ISB name -> position (..., 3), m.

    Returns:
        ``{"thorax" | "clavicle" | "scapula" | "humerus": (R_WB, origin)}``.
    """
    lm = landmarks
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    c7 = lm.get("C7")
    if c7 is None and "IJC7" in lm and "IJ" in lm:
        c7 = 2.0 * np.asarray(lm["IJC7"]) - np.asarray(lm["IJ"])
    pxt8 = lm.get("PXT8")
    if pxt8 is None and "PX" in lm and "T8" in lm:
        pxt8 = 0.5 * (np.asarray(lm["PX"]) + np.asarray(lm["T8"]))
    if "IJ" in lm and c7 is not None and pxt8 is not None:
        out["thorax"] = thorax_frame(lm["IJ"], c7, pxt8)
        if "SC" in lm and "AC" in lm:
            out["clavicle"] = clavicle_frame(lm["SC"], lm["AC"], out["thorax"][0])
    if all(k in lm for k in ("AA", "TS", "AI")):
        out["scapula"] = scapula_frame(lm["AA"], lm["TS"], lm["AI"])
    if all(k in lm for k in ("GH", "EM", "EL")):
        out["humerus"] = humerus_frame(lm["GH"], lm["EM"], lm["EL"])
    return out


# --- elementary rotations and Euler sequences ---------------------------------------------------

def rot_x(a: np.ndarray) -> np.ndarray:
    """Right-handed rotation about x by ``a`` rad; (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([i, o, o], -1), np.stack([o, c, -s], -1), np.stack([o, s, c], -1)], -2)


def rot_y(a: np.ndarray) -> np.ndarray:
    """Right-handed rotation about y by ``a`` rad; (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, o, s], -1), np.stack([o, i, o], -1), np.stack([-s, o, c], -1)], -2)


def rot_z(a: np.ndarray) -> np.ndarray:
    """Right-handed rotation about z by ``a`` rad; (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, o], -1), np.stack([s, c, o], -1), np.stack([o, o, i], -1)], -2)


def rotation_yxz(alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """``Ry(α) Rx(β) Rz(γ)`` (intrinsic Y, X', Z''), (..., 3, 3)."""
    return rot_y(alpha) @ rot_x(beta) @ rot_z(gamma)


def rotation_yxy(beta: np.ndarray, alpha: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """``Ry(β) Rx(α) Ry(γ)`` (intrinsic Y, X', Y''), (..., 3, 3)."""
    return rot_y(beta) @ rot_x(alpha) @ rot_y(gamma)


def euler_yxz(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles of ``R = Ry(α) Rx(β) Rz(γ)``, β ∈ [−π/2, π/2], α, γ ∈ (−π, π].

    Args:
        R: rotations (..., 3, 3).

    Returns:
        ``(α, β, γ)``, each (...), rad.
    """
    R = np.asarray(R, dtype=float)
    beta = np.arcsin(np.clip(-R[..., 1, 2], -1.0, 1.0))
    alpha = np.arctan2(R[..., 0, 2], R[..., 2, 2])
    gamma = np.arctan2(R[..., 1, 0], R[..., 1, 1])
    return alpha, beta, gamma


def euler_yxy(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles of ``R = Ry(β) Rx(α) Ry(γ)`` with α ∈ [−π, 0] (ISB: elevation negative).

    Args:
        R: rotations (..., 3, 3).

    Returns:
        ``(β, α, γ)``, each (...), rad; at gimbal lock (α = 0 or −π) β = 0.
    """
    R = np.asarray(R, dtype=float)
    alpha = -np.arccos(np.clip(R[..., 1, 1], -1.0, 1.0))
    # With sin α < 0: column 1 = (sβ sα, cα, cβ sα), row 1 = (sα sγ, cα, −sα cγ).
    beta = np.arctan2(-R[..., 0, 1], -R[..., 2, 1])
    gamma = np.arctan2(-R[..., 1, 0], R[..., 1, 2])
    locked = np.abs(np.sin(alpha)) < _GIMBAL_EPS
    if np.any(locked):
        beta = np.where(locked, 0.0, beta)
        gamma = np.where(locked, np.arctan2(R[..., 0, 2], R[..., 0, 0]), gamma)
    return beta, alpha, gamma


def relative_rotation(R_WA: np.ndarray, R_WB: np.ndarray) -> np.ndarray:
    """``R_AB = R_WA^T R_WB`` (..., 3, 3)."""
    return np.swapaxes(np.asarray(R_WA), -1, -2) @ np.asarray(R_WB)


# --- joint angles ----------------------------------------------------------------------------

def scapulothoracic_angles(R_WT: np.ndarray, R_WS: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scapula relative to thorax, YXZ (ISB).

    Returns:
        ``(protraction, medial_rotation, posterior_tilt)`` (...), rad: + = protraction (internal
        rotation), + = medial (downward) rotation (upward rotation = −value), + = posterior tilt.
    """
    return euler_yxz(relative_rotation(R_WT, R_WS))


def clavicle_angles(R_WT: np.ndarray, R_WC: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clavicle relative to thorax, YXZ (ISB).

    Returns:
        ``(protraction, depression, posterior_rotation)`` (...), rad: + = protraction
        (retraction negative), + = depression (elevation negative), + = posterior axial rotation.
    """
    return euler_yxz(relative_rotation(R_WT, R_WC))


def humerothoracic_angles(R_WT: np.ndarray, R_WH: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Humerus relative to thorax, YXY (ISB).

    Returns:
        ``(plane_of_elevation, elevation, axial_rotation)`` (...), rad: plane 0 = abduction,
        +π/2 = forward flexion; elevation ∈ [−π, 0], negative when raised (ISB);
        axial + = internal rotation.
    """
    return euler_yxy(relative_rotation(R_WT, R_WH))


def humerothoracic_elevation(R_WT: np.ndarray, R_WH: np.ndarray) -> np.ndarray:
    """Humerothoracic elevation, + when the arm is raised: the angle between Y_H and Y_T, rad."""
    c = np.sum(np.asarray(R_WT)[..., :, 1] * np.asarray(R_WH)[..., :, 1], axis=-1)
    return np.arccos(np.clip(c, -1.0, 1.0))


def scapular_upward_rotation(R_WT: np.ndarray, R_WS: np.ndarray) -> np.ndarray:
    """Scapular upward rotation (+ = upward, i.e. −β of the ISB YXZ sequence), rad."""
    return -scapulothoracic_angles(R_WT, R_WS)[1]


#: Column names of :func:`isb_angles` and what + means (all angles in rad).
ANGLE_NAMES: dict[str, str] = {
    "sc_protraction": "clavicle YXZ α, + protraction / − retraction",
    "sc_depression": "clavicle YXZ β, + depression / − elevation",
    "sc_posterior_rotation": "clavicle YXZ γ, + posterior axial rotation (0 from landmarks)",
    "st_protraction": "scapula YXZ α, + protraction (internal rotation)",
    "st_medial_rotation": "scapula YXZ β, + medial (downward) / − lateral (upward) rotation",
    "st_posterior_tilt": "scapula YXZ γ, + posterior / − anterior tilt",
    "scapular_upward_rotation": "−st_medial_rotation, + upward rotation",
    "ht_plane_of_elevation": "humerus YXY β, 0 abduction, +π/2 forward flexion",
    "ht_elevation_isb": "humerus YXY α ∈ [−π, 0], negative when raised",
    "ht_axial_rotation": "humerus YXY γ, + internal rotation",
    "humerothoracic_elevation": "−ht_elevation_isb, + arm raised",
}


def isb_angles(landmarks: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """All ISB angles the landmarks define (see :data:`ANGLE_NAMES`), rad.

    Args:
        landmarks: ISB name -> position (..., 3), m (needs IJ, C7 or IJC7, and PXT8 or PX+T8 for
            the thorax; SC, AC; AA, TS, AI; GH, EM, EL for the others).

    Returns:
        ``{angle name: (...)}``; the angles of a segment whose landmarks are absent are left out.

    Raises:
        ValueError: the thorax frame cannot be made.
    """
    frames = segment_frames(landmarks)
    if "thorax" not in frames:
        raise ValueError("isb_angles: the thorax frame needs IJ, C7 (or IJC7) and PXT8 "
                         f"(or PX and T8); have {', '.join(landmarks)}")
    R_WT = frames["thorax"][0]
    out: dict[str, np.ndarray] = {}
    if "clavicle" in frames:
        a, b, g = clavicle_angles(R_WT, frames["clavicle"][0])
        out.update(sc_protraction=a, sc_depression=b, sc_posterior_rotation=g)
    if "scapula" in frames:
        a, b, g = scapulothoracic_angles(R_WT, frames["scapula"][0])
        out.update(st_protraction=a, st_medial_rotation=b, st_posterior_tilt=g,
                   scapular_upward_rotation=-b)
    if "humerus" in frames:
        b, a, g = humerothoracic_angles(R_WT, frames["humerus"][0])
        out.update(ht_plane_of_elevation=b, ht_elevation_isb=a, ht_axial_rotation=g,
                   humerothoracic_elevation=-a)
    return out
