"""What a scenario logs and what ``timeseries.csv`` holds: one table from ports to columns.

Each :class:`Log` is a vector output port of one of the scenario's systems, logged at every plant step
(:mod:`shoulder_drake.study.diagram`). Each :class:`Output` makes columns of ``timeseries.csv`` from the logs,
averaged over the log period (:mod:`shoulder_drake.study.runner`): its column names (``{segment}`` and
``{landmark}`` expand per muscle segment and tracked landmark), unit, description, and the function that
computes them. The README's column list is tested against :data:`OUTPUTS`.

To add a logged output: give its system the port, then add a :class:`Log` and an :class:`Output` here.

>>> column_names()[:3]
['time', 'flexion_deg', 'target_flexion_deg']
>>> [name for name in column_names() if "{" in name]
['activation_{segment}', 'tracking_error_{landmark}_mm']
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from shoulder_drake.skeleton.glenoid import joint_load_columns


@dataclass(frozen=True)
class Log:
    """A logged port.

    Attributes:
        name: the log's name (a key of ``ScenarioDiagram.logs``).
        system: which of the scenario's systems has the port: "monitor", "controller", "targets" or
            "springs".
        port: the output port's name.
        when: the scenario setting that switches the log on (a dotted attribute path, e.g.
            "controller.stability_constraint"), or None: always.
    """

    name: str
    system: str
    port: str
    when: str | None = None

    def active(self, scenario) -> bool:
        if self.when is None:
            return True
        value = scenario
        for part in self.when.split("."):
            value = getattr(value, part)
        return bool(value)


#: The logged ports.
LOGS: tuple[Log, ...] = (
    Log("jrf_G", "monitor", "jrf_G"),
    Log("p_GoH_G", "monitor", "p_GoH_G"),
    Log("landmarks", "monitor", "landmarks_W"),  # not a column: landmarks.trc (analysis/opensim_files.py)
    Log("flexion", "monitor", "flexion"),
    Log("upward_rotation", "monitor", "scapula_upward_rotation"),
    Log("plane_of_elevation", "monitor", "plane_of_elevation"),
    Log("target_flexion", "targets", "target_flexion"),
    Log("activations", "controller", "activations"),
    Log("tracking_error", "controller", "tracking_error"),
    Log("solve_time", "controller", "solve_time"),
    Log("solver_status", "controller", "solver_status"),
    Log("predicted_jrf_G", "controller", "predicted_jrf_G", when="controller.stability_constraint"),
    Log("stability_infeasible", "controller", "stability_infeasible", when="controller.stability_constraint"),
    Log("scapula_springs", "springs", "forces", when="controller.scapula_springs"),
)


@dataclass(frozen=True)
class Sample:
    """The logs averaged over each log period, and what the columns need to know of the scenario.

    Attributes:
        time: (n,) end of each sample's period [s].
        means: log name -> (k, n) means.
        segments, landmarks: the scenario's muscle segments and tracked landmarks, in the logs' order.
        glenoid_outline: (m, 2) the glenoid outline in the glenoid frame's (y, z) plane [m].
        body_weight_N: the model's body weight [N].
    """

    time: np.ndarray
    means: Mapping[str, np.ndarray]
    segments: Sequence[str]
    landmarks: Sequence[str]
    glenoid_outline: np.ndarray
    body_weight_N: float


@dataclass(frozen=True)
class Column:
    """A column (or, with ``{segment}`` / ``{landmark}``, one per segment / landmark)."""

    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class Output:
    """Columns made from logs by one function ``make(sample) -> {column: (n,) values}``."""

    columns: tuple[Column, ...]
    logs: tuple[str, ...]
    make: Callable[[Sample], dict]


def _joint_load(s: Sample) -> dict:
    return joint_load_columns(s.means["jrf_G"].T, s.means["p_GoH_G"].T, s.glenoid_outline,
                              body_weight_N=s.body_weight_N)


DEGREES = "degrees"


def _scalar(column: str, log: str, scale: float | str = 1.0) -> Callable[[Sample], dict]:
    """The column from a one-value log, scaled (or converted from radians to degrees)."""
    def make(s: Sample) -> dict:
        x = s.means[log][0]
        return {column: np.degrees(x) if scale == DEGREES else x * scale}
    return make


def _springs(s: Sample) -> dict:
    f = s.means["scapula_springs"].reshape(-1, 3, s.means["scapula_springs"].shape[-1])  # (n, 3, samples)
    total = f.sum(axis=0)
    return {"scapula_springs_x_N": total[0], "scapula_springs_y_N": total[1], "scapula_springs_z_N": total[2],
            "scapula_springs_N": np.linalg.norm(total, axis=0),
            "scapula_springs_max_N": np.linalg.norm(f, axis=1).max(axis=0)}


def _per(pattern: str, names: Sequence[str], rows: np.ndarray, scale: float = 1.0) -> dict:
    return {pattern.format(segment=n, landmark=n): rows[k] * scale for k, n in enumerate(names)}


#: The columns of ``timeseries.csv``, in order.
OUTPUTS: tuple[Output, ...] = (
    Output((Column("time", "s", "end of the sample's log period (10 ms by default; values are means over it)"),), (), lambda s: {"time": s.time}),
    Output((Column("flexion_deg", "deg", "achieved humerothoracic elevation (ISB YXY), in whatever plane the "
                                          "arm is"),), ("flexion",),
           _scalar("flexion_deg", "flexion", DEGREES)),
    Output((Column("target_flexion_deg", "deg", "the motion's humerothoracic elevation at that time"),),
           ("target_flexion",), _scalar("target_flexion_deg", "target_flexion", DEGREES)),
    Output((Column("jrf_x_N", "N", "GH reaction: force of the humerus on the glenoid, glenoid frame x "
                                    "(outward normal)"),
            Column("jrf_y_N", "N", "the same, y (superior)"),
            Column("jrf_z_N", "N", "the same, z"),
            Column("jrf_N", "N", "magnitude |JRF|"),
            Column("jrf_bw_pct", "%BW", "magnitude in percent of body weight"),
            Column("jcf_N", "N", "compressive part, along the glenoid normal (> 0: compression)"),
            Column("jsf_N", "N", "shear magnitude in the glenoid plane"),
            Column("stable", "bool", "the JRF ray-cast onto the glenoid plane falls inside the glenoid outline")),
           ("jrf_G", "p_GoH_G"), _joint_load),
    Output((Column("scapula_upward_rotation_deg", "deg", "scapular upward rotation (ISB)"),), ("upward_rotation",),
           _scalar("scapula_upward_rotation_deg", "upward_rotation", DEGREES)),
    Output((Column("plane_of_elevation_deg", "deg", "plane of elevation: 90 = forward flexion, 0 = abduction "
                                                     "(undefined with the arm hanging)"),), ("plane_of_elevation",),
           _scalar("plane_of_elevation_deg", "plane_of_elevation", DEGREES)),
    Output((Column("activation_{segment}", "-", "activation of each muscle segment, in [0, 1] (19 segments in the default model)"),), ("activations",),
           lambda s: _per("activation_{segment}", s.segments, s.means["activations"])),
    Output((Column("tracking_error_{landmark}_mm", "mm", "distance of each tracked landmark from its target"),),
           ("tracking_error",), lambda s: _per("tracking_error_{landmark}_mm", s.landmarks,
                                                s.means["tracking_error"], 1e3)),
    Output((Column("qp_solve_time_ms", "ms", "the controller's QP solve time (wall clock)"),), ("solve_time",),
           _scalar("qp_solve_time_ms", "solve_time", 1e3)),
    Output((Column("qp_failed_fraction", "-", "fraction of the period's QPs that failed (the last activations "
                                               "kept)"),), ("solver_status",),
           _scalar("qp_failed_fraction", "solver_status")),
    Output((Column("predicted_jrf_x_N", "N", "with the stability constraint: the controller's predicted GH "
                                              "reaction on the glenoid, glenoid frame x"),
            Column("predicted_jrf_y_N", "N", "the same, y"),
            Column("predicted_jrf_z_N", "N", "the same, z")), ("predicted_jrf_G",),
           lambda s: {f"predicted_jrf_{c}_N": s.means["predicted_jrf_G"][k] for k, c in enumerate("xyz")}),
    Output((Column("stability_infeasible_fraction", "-", "with the stability constraint: fraction of the period's "
                                                          "steps at which no activation met it (solved without "
                                                          "it)"),), ("stability_infeasible",),
           _scalar("stability_infeasible_fraction", "stability_infeasible")),
    Output((Column("scapula_springs_x_N", "N", "with scapula_tracking = \"springs\": the tracking springs' "
                                                "total force on the scapula, world x (anterior)"),
            Column("scapula_springs_y_N", "N", "the same, y (superior)"),
            Column("scapula_springs_z_N", "N", "the same, z (lateral)"),
            Column("scapula_springs_N", "N", "its magnitude (a non-muscle load on the scapula)"),
            Column("scapula_springs_max_N", "N", "the largest force of one scapular landmark's spring")),
           ("scapula_springs",), _springs),
)


def markdown_table(outputs: Sequence[Output] = OUTPUTS) -> str:
    """The columns as the README's markdown table (column, unit, description)."""
    rows = ["| column | unit | description |", "|---|---|---|"]
    for c in (c for out in outputs for c in out.columns):
        name = c.name.replace("{segment}", "<segment>").replace("{landmark}", "<landmark>")
        rows.append(f"| `{name}` | {c.unit} | {c.description.replace('|', chr(92) + '|')} |")
    return "\n".join(rows)


def column_names(outputs: Sequence[Output] = OUTPUTS) -> list[str]:
    """Every column name (patterns unexpanded), in order."""
    return [c.name for out in outputs for c in out.columns]


def timeseries_columns(sample: Sample, outputs: Sequence[Output] = OUTPUTS) -> dict:
    """The columns of the outputs whose logs are all present in ``sample``, in order."""
    table = {}
    for out in outputs:
        if all(name in sample.means for name in out.logs):
            table.update({k: np.atleast_1d(v) for k, v in out.make(sample).items()})
    return table

