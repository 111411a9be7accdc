"""A scenario's set-up that its tears do not change, computed once for all scenarios that share it.

Most of a scenario's set-up does not depend on which muscles are torn:

* meshing every segment: the membranes are meshed at the *native* rest pose, torn ones too
  (:func:`~shoulder_drake.muscles.assembly.mesh_segments`; 7-11 s at 9 x 17);
* the motion's inverse kinematics for the scenario's skeleton (4-9 s);
* where the motion's first posture is not the rest pose where the membranes were meshed (a
  reverse implant displaces the humerus; a motion-capture trial starts elsewhere), moving the
  attachments there and settling the passive membranes (2100 membrane steps, ~40 s at 9 x 17).

A :class:`Preparation` holds all three; :func:`prepare` computes it and
:func:`preparation_key` says which scenarios share one: those that differ only in name, torn
muscles, controller settings and log period. The study (:func:`shoulder_drake.study.runner.run_study`)
prepares each key once, in its own worker process, and hands the result to its scenarios; a
single scenario (:func:`shoulder_drake.study.diagram.build_scenario_diagram` without one) prepares
its own, with the same code, so the two give the same numbers bit for bit.

The passive settling is done on *all* segments and each scenario takes its present segments'
nodes (:func:`~shoulder_drake.muscles.membranes.join_segment_states`). Segments do not act on one
another (each node belongs to one segment's elements and touches only rigid wrap surfaces), so
this is the state the present segments reach settled alone, as long as the settling runs its
whole step budget (it does in the study: the slowest membranes still creep at its speed
tolerance; measured bit-identical to settling the present segments alone for ``ssp+rev`` at
3 x 5 and ``ssp-ssc+rev`` at 9 x 17). Were it to stop early on that tolerance, a torn muscle's
membranes could keep the others settling a few steps longer than they would alone.

>>> from shoulder_drake.study.scenario import Scenario
>>> preparation_key(Scenario.from_name("ssp")) == preparation_key(Scenario.from_name("ssp-isp-tmi"))
True
>>> preparation_key(Scenario.from_name("ssp")) == preparation_key(Scenario.from_name("ssp+rev"))
False
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.motion.synthetic import FlexionSpec
from shoulder_drake.motion.targets import TargetMotion, marker_target_motion, synthetic_target_motion
from shoulder_drake.muscles.assembly import assemble_muscles, body_poses, mesh_segments
from shoulder_drake.muscles.membranes import MembraneState, SegmentSpec, split_segment_states
from shoulder_drake.skeleton.model import build_model
from shoulder_drake.study.scenario import Scenario


def _exact(value):
    """``value`` as nested tuples of exact, comparable parts: floats to the last bit (numpy scalars as Python
    floats, whose repr round-trips; numpy arrays as nested tuples of them, as a tuple of the same numbers
    gives), dataclasses field by field."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,) + tuple((f.name, _exact(getattr(value, f.name))) for f in dataclasses.fields(value))
    if isinstance(value, np.ndarray):  # as the nested tuples of its values
        return _exact(value.tolist())
    if isinstance(value, (list, tuple)):
        return tuple(_exact(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((str(k), _exact(v)) for k, v in value.items()))
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, Path):
        return str(value)
    return value


def preparation_key(scenario: Scenario) -> str:
    """What a scenario's :class:`Preparation` depends on, as a string: every field of the scenario but its
    name, torn muscles, controller settings, log period and the form of the coupling lines, exactly
    (scenarios with equal keys share one preparation)."""
    neutral = scenario.replace(name="prepared", torn=(), controller=ControllerSettings(), log_period_s=1.0,
                               coupling_lines="body")
    return repr(_exact(neutral))


@dataclass(frozen=True)
class Preparation:
    """The tear-independent set-up of the scenarios of one :func:`preparation_key`.

    Attributes:
        key: their :func:`preparation_key`.
        specs: every segment of the muscle data file, meshed (:func:`~shoulder_drake.muscles.assembly.mesh_segments`).
        motion: the feasible targets (:func:`prepare_motion`).
        initial_segments: segment name -> its membranes' state at the motion's first posture, attachments
            held there, passive, settled (world frame; positions m, velocities m/s).
        wall_time_s: what computing it took (s).
    """

    key: str
    specs: tuple[SegmentSpec, ...]
    motion: TargetMotion
    initial_segments: dict[str, MembraneState]
    wall_time_s: float


def prepare_motion(model, scenario: Scenario) -> TargetMotion:
    """The scenario's feasible targets for ``model`` (:class:`~shoulder_drake.skeleton.model.ShoulderModel`)."""
    if scenario.motion is not None:
        return marker_target_motion(model, scenario.motion, scenario.markers, gaps=scenario.motion_gaps)
    start = None if scenario.start_flexion_deg is None else np.radians(scenario.start_flexion_deg)
    spec = FlexionSpec(peak_elevation=np.radians(scenario.peak_flexion_deg), duration=scenario.raise_duration_s,
                       start_elevation=start)
    return synthetic_target_motion(model, spec, hold_before_s=scenario.hold_before_s, hold_after_s=scenario.hold_after_s)


def prepare(scenario: Scenario, *, motion: TargetMotion | None = None) -> Preparation:
    """Mesh the segments, make the motion and settle the passive membranes at its first posture.

    Args:
        scenario: any scenario of the key (its tears are ignored).
        motion: the targets to use (default: :func:`prepare_motion`).
    """
    start = time.perf_counter()
    model = build_model(DiagramBuilder(), scenario, time_step=scenario.time_step_s)
    specs = mesh_segments(model, resolution=scenario.mesh_resolution, muscles_path=scenario.muscles,
                          settings=scenario.membranes)
    motion = motion if motion is not None else prepare_motion(model, scenario)
    every = assemble_muscles(model, resolution=scenario.mesh_resolution, muscles_path=scenario.muscles, specs=specs,
                             settings=scenario.membranes)
    state = every.initial_state(body_poses(model.plant, motion.paths.q[0]), h=model.plant.time_step())
    return Preparation(preparation_key(scenario), specs, motion, split_segment_states(every.membranes, state),
                       time.perf_counter() - start)
