"""Controller targets from a motion: the synthetic flexion or a motion-capture file, made feasible.

Two entry points give a :class:`TargetMotion` (landmark paths the model can
reach, their humerothoracic flexion angle, ISB angles per frame):

* :func:`synthetic_target_motion` — the study's default motion: a minimum-jerk
  anterior flexion with the Ludewig 2009 scapulohumeral rhythm
  (:mod:`~shoulder_drake.motion.synthetic`), made feasible by per-frame IK.
* :func:`marker_target_motion` — an OpenSim ``.trc`` file: read
  (:mod:`~shoulder_drake.motion.trc`), mapped to ISB landmarks, morphed to the model
  (:mod:`~shoulder_drake.motion.morphing`, the study's steps 1–4), registration
  refined and made feasible (:mod:`~shoulder_drake.motion.feasible`).

The target flexion angle is the humerothoracic elevation (ISB, Wu et al.
2005) of the feasible landmark paths: what the controller is asked to track.

>>> from pydrake.systems.framework import DiagramBuilder
>>> from shoulder_drake.skeleton.model import build_model
>>> from shoulder_drake.motion.synthetic import FlexionSpec
>>> import numpy as np
>>> model = build_model(DiagramBuilder())
>>> motion = synthetic_target_motion(model, FlexionSpec(peak_elevation=np.radians(60), duration=0.5),
...                                  sample_rate=20)
>>> round(float(np.degrees(motion.flexion.max())), 1)
60.0
"""

from __future__ import annotations

import dataclasses

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shoulder_drake.motion.c3d import read_markers
from shoulder_drake.motion.feasible import FeasiblePaths, SkeletonIK, feasible_paths, register_feasible_paths
from shoulder_drake.motion.morphing import morph_trajectory
from shoulder_drake.motion.synthetic import FlexionSpec, RestSkeleton, synthetic_flexion
from shoulder_drake.skeleton import isb
from shoulder_drake.skeleton.landmarks import normalise_map

#: Landmark weights of the synthetic motion's IK: the humerus carries the prescribed flexion; the girdle
#: follows the published rhythm as far as the ligaments and the thorax allow.
SYNTHETIC_IK_WEIGHTS = {"GH": 10.0, "EM": 10.0, "EL": 10.0}


@dataclass
class TargetMotion:
    """Feasible landmark targets over time.

    Attributes:
        times: (T,) s.
        landmarks: name -> (T, 3) world positions (m) of every model landmark along the feasible path.
        flexion: (T,) humerothoracic elevation of those landmarks (rad).
        angles: ISB angles of those landmarks (rad), :func:`shoulder_drake.skeleton.isb.isb_angles`.
        paths: the :class:`~shoulder_drake.motion.feasible.FeasiblePaths` (q, residuals, ...).
        source: where the motion came from.
        notes: what was derived, skipped or corrected, in words.
    """

    times: np.ndarray
    landmarks: dict[str, np.ndarray]
    flexion: np.ndarray
    angles: dict[str, np.ndarray]
    paths: FeasiblePaths
    source: str
    notes: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def summary(self) -> str:
        by = ", ".join(f"{k} {v:.1f}" for k, v in self.paths.rms_by_landmark_mm().items())
        return (f"{self.source}: {len(self.times)} frames over {self.duration:.2f} s, flexion "
                f"{np.degrees(self.flexion.min()):.1f}-{np.degrees(self.flexion.max()):.1f} deg; landmark "
                f"residual RMS {self.paths.rms_residual_mm:.1f} mm ({by})")


def rest_skeleton(model, plant_context=None) -> RestSkeleton:
    """The model's rest landmarks and joint centres for the synthetic chain."""
    context = plant_context if plant_context is not None else model.plant.CreateDefaultContext()
    centres = [model.joints[k].frame_on_child().CalcPoseInWorld(context).translation() for k in ("SC", "AC", "GH")]
    return RestSkeleton(model.landmark_positions(context), *centres)


def _finish(paths: FeasiblePaths, source: str, notes: list[str]) -> TargetMotion:
    angles = isb.isb_angles(paths.landmarks)
    return TargetMotion(paths.times, paths.landmarks, angles["humerothoracic_elevation"], angles, paths, source,
                        notes + paths.notes)


def synthetic_target_motion(
    model,
    spec: FlexionSpec | None = None,
    *,
    sample_rate: float = 50.0,
    hold_before_s: float = 0.0,
    hold_after_s: float = 0.0,
    contact_spheres: tuple[str, ...] | None = None,
) -> TargetMotion:
    """The study's default motion, feasible for ``model``.

    The chain's peak elevation is corrected (two fixed-point steps) so that the *feasible* path reaches
    ``spec.peak_elevation``: the girdle constraints move GH slightly, which costs about 1 deg of elevation.

    Args:
        model: the :class:`~shoulder_drake.skeleton.model.ShoulderModel`.
        spec: the flexion (default: rest to 150 deg in 2.5 s, Ludewig 2009 rhythm).
        sample_rate: frames per second of the IK (the target source interpolates with splines).
        hold_before_s: seconds at rest before the raise.
        hold_after_s: seconds at the peak after it.
        contact_spheres: the contact spheres the IK keeps on the thorax (default all; a diagnostic,
            :class:`~shoulder_drake.motion.feasible.SkeletonIK`).
    """
    spec = spec or FlexionSpec()
    rest = rest_skeleton(model)
    start = spec.start_time + hold_before_s
    end = start + spec.duration + hold_after_s
    n = max(int(round((end - spec.start_time) * sample_rate)) + 1, 2)
    times = np.linspace(spec.start_time, end, n)
    ik = SkeletonIK(model, weights=SYNTHETIC_IK_WEIGHTS, contact_spheres=contact_spheres)
    peak = spec.peak_elevation
    notes = []
    for _ in range(3):
        chain_spec = dataclasses.replace(spec, peak_elevation=peak, start_time=start)
        chain = synthetic_flexion(times, rest, chain_spec)
        paths = feasible_paths(ik, times, chain.landmarks)
        reached = isb.isb_angles(paths.landmarks)["humerothoracic_elevation"].max()
        if abs(reached - spec.peak_elevation) < np.radians(0.05):
            break
        peak = peak + (spec.peak_elevation - reached)
    notes.append(f"chain peak {np.degrees(peak):.2f} deg gives the feasible peak "
                 f"{np.degrees(reached):.2f} deg (requested {np.degrees(spec.peak_elevation):.2f})")
    begin = "" if spec.start_elevation is None else f"from {np.degrees(spec.start_elevation):.1f} deg "
    source = (f"synthetic anterior flexion {begin}to {np.degrees(spec.peak_elevation):.0f} deg in {spec.duration:g} s "
              f"({spec.rhythm.citation.split(';')[0] if hasattr(spec.rhythm, 'citation') else 'rhythm'})")
    return _finish(paths, source, notes)


def marker_target_motion(
    model,
    path: str | Path,
    mapping=None,
    *,
    sample_rate: float | None = 50.0,
    refine_registration: bool = True,
    thorax_alignment: str = "subject",
    gaps: str = "raise",
) -> TargetMotion:
    """Targets from a motion-capture file (OpenSim ``.trc`` or ``.c3d``), feasible for ``model``.

    Args:
        model: the :class:`~shoulder_drake.skeleton.model.ShoulderModel`.
        path: the ``.trc`` or ``.c3d`` file (mm, cm or m; :func:`shoulder_drake.motion.c3d.read_markers`).
        mapping: ISB name -> file marker (or affine combination), added to the built-in map of the
            reference trial's names (:func:`shoulder_drake.skeleton.landmarks.map_markers`).
        sample_rate: resample the IK to this rate (frames/s; None: every frame of the file).
        refine_registration: refine the morph by one rigid translation for the whole trial
            (:func:`shoulder_drake.motion.feasible.register_feasible_paths`).
        thorax_alignment: the morph's step 2 ("subject" or "lab", :func:`shoulder_drake.motion.morphing.morph_model`).
        gaps: missing marker values, as :func:`shoulder_drake.motion.trc.read_trc` ("raise", "interpolate", "keep").

    Raises:
        ValueError: naming the file, for a malformed file or markers the morph cannot use.
    """
    markers = read_markers(path, gaps=gaps)
    if mapping:
        absent = {name: m for name, expr in normalise_map(mapping, source=f"{path}: marker map").items()
                  for m in expr if m not in markers.names}
        if absent:
            raise ValueError(f"{path}: the marker map names marker(s) the file does not have: "
                             + ", ".join(f"{m} (for {name})" for name, m in absent.items())
                             + f"; the file has {', '.join(markers.names)}")
    trajectory = markers.to_isb(mapping)
    notes = list(trajectory.notes)
    context = model.plant.CreateDefaultContext()
    try:
        morph, targets = morph_trajectory(model.landmark_positions(context), trajectory.as_dict(),
                                          thorax_alignment=thorax_alignment)
    except ValueError as err:
        raise ValueError(f"{path}: {err} (markers mapped to ISB landmarks: {sorted(trajectory.as_dict()) or 'none'}; "
                         f"give a mapping for other marker names)") from None
    notes += [f"morph: {line}" for line in morph.skipped] + [f"morph: {line}" for line in morph.notes]
    times = trajectory.time
    if sample_rate is not None and trajectory.rate and trajectory.rate > sample_rate:
        step = max(int(round(trajectory.rate / sample_rate)), 1)
        keep = np.arange(0, len(times), step)
        if keep[-1] != len(times) - 1:
            keep = np.append(keep, len(times) - 1)
        times = times[keep]
        targets = {k: v[keep] for k, v in targets.items()}
        notes.append(f"IK on every {step}th frame ({trajectory.rate / step:g} frames/s)")
    ik = SkeletonIK(model)
    if refine_registration:
        registered = register_feasible_paths(ik, times, targets)
        paths = registered.paths
        notes.append(f"registration refined by a translation of {np.round(registered.correction.t * 1e3, 1)} mm "
                     f"(subsample RMS {registered.history_mm[0]:.1f} -> {registered.history_mm[1]:.1f} mm)")
    else:
        paths = feasible_paths(ik, times, targets)
    return _finish(paths, f"motion capture {Path(path).name}", notes)
