"""Study scenarios: which muscles are torn, whether a reverse implant is fitted, the motion, the settings.

The study's 8 scenarios are ``intact``, ``ssp`` (supraspinatus torn), ``ssp-ssc``
(+ subscapularis), ``ssp-isp-tmi`` (+ infraspinatus and teres minor), and each of
them with ``+rev`` (reverse shoulder arthroplasty). A torn muscle is removed
entirely. Custom scenarios come from a TOML file (:func:`load_scenarios`).

>>> s = Scenario.from_name("ssp-isp-tmi+rev")
>>> s.torn, s.reverse
(('supraspinatus', 'infraspinatus', 'teres_minor'), True)
>>> [sc.name for sc in study_scenarios()][:4]
['intact', 'ssp', 'ssp-ssc', 'ssp-isp-tmi']
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shoulder_drake.analysis.study_io import REVERSE_SUFFIX, STUDY_SCENARIOS, TEAR_ABBREVIATIONS, parse_scenario_name
from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.motion.trc import GAP_POLICIES
from shoulder_drake.muscles.assembly import DEFAULT_RESOLUTION
from shoulder_drake.muscles.data import MuscleDataError, muscle_names
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.paths import read_toml
from shoulder_drake.skeleton.landmarks import LandmarkMapError, normalise_map
from shoulder_drake.skeleton.model import DEFAULT_TIME_STEP, ReverseImplant

#: Membrane mesh resolutions (nodes across the width, nodes from origin to insertion). "default":
#: :data:`shoulder_drake.muscles.assembly.DEFAULT_RESOLUTION` (9 x 17, chosen by mesh convergence there);
#: "test" 3 x 5: the coarsest mesh that keeps every segment's wraps (for tests).
RESOLUTIONS = {"default": DEFAULT_RESOLUTION, "test": (3, 5)}


#: A scenario name is the name of its output folder.
#: A measured relaxed-arm posture (deg): the humerothoracic elevation (ISB, from the markers) of the first frame
#: of the Seth et al. 2019 flexion trial FLX01, where the subject stands with the arm still at the side for
#: 0.87 s before the raise (shoulder_drake.motion.synthetic). ``start_flexion_deg = 8.3`` starts the synthetic
#: flexion there.
RELAXED_START_DEG = 8.3
_NAME = re.compile(r"[A-Za-z0-9_+\-][A-Za-z0-9_+.\-]*")


def parse_resolution(text: str) -> str | tuple[int, int]:
    """A mesh resolution from the command line: a name of :data:`RESOLUTIONS` or "NxM" (nodes across x
    along).

    >>> parse_resolution("9x17"), parse_resolution("test")
    ((9, 17), 'test')
    """
    if text in RESOLUTIONS:
        return text
    try:
        across, along = (int(n) for n in text.lower().split("x"))
    except ValueError:
        raise ScenarioError(f"resolution {text!r}: expected one of {', '.join(RESOLUTIONS)} or NxM, e.g. 9x17"
                            ) from None
    return across, along


class ScenarioError(ValueError):
    """A scenario is ill-defined; the message names the file and the field."""


@dataclass(frozen=True)
class Scenario:
    """One simulation of the study.

    Attributes:
        name: scenario name (a study name, or any for custom scenarios).
        torn: muscles removed entirely (muscle names of the muscle data file).
        reverse: reverse shoulder arthroplasty.
        implant: the implant's offsets (None: the study's, Boileau et al. 2005).
        motion: None for the built-in synthetic flexion, or a motion-capture ``.trc`` or ``.c3d`` file (C3D
            needs the optional ``ezc3d``: ``pip install shoulder-drake[c3d]``).
        markers: the motion file's marker names for the model's ISB landmarks (landmark -> marker, or an affine
            combination ``{marker: coefficient}``), added to the built-in map: markers named as ISB landmarks
            (IJ, C7, ..., EL) and those of the Seth 2019 trials need none
            (:func:`shoulder_drake.skeleton.landmarks.map_markers`).
        motion_gaps: missing marker values in ``motion``: "raise" (an error naming the first),
            "interpolate" (interior gaps linearly in time) or "keep" (:func:`shoulder_drake.motion.trc.read_trc`).
        peak_flexion_deg: peak humerothoracic flexion of the synthetic motion (deg).
        start_flexion_deg: humerothoracic elevation the synthetic motion starts and holds at (deg); None:
            the reference model's default pose (17.5°, held actively). :data:`RELAXED_START_DEG` is a
            measured relaxed posture (the FLX01 trial's first frame).
        raise_duration_s: duration of the synthetic raise (s).
        hold_before_s: time at rest before the raise (s): the controller settles the muscles.
        hold_after_s: time at the peak after the raise (s).
        resolution: membrane mesh (nodes across, nodes along) or a name of :data:`RESOLUTIONS`.
        time_step_s: plant, muscle and control step (s).
        log_period_s: sampling period of the logged time series (s).
        controller: the controller settings (:class:`~shoulder_drake.control.settings.ControllerSettings`).
        membranes: the membranes' numerics (:class:`~shoulder_drake.muscles.settings.MembraneSettings`).
        mesh_dir: optional folder of bone meshes for visualisation.
        implicit_coupling: the bones feel the membranes' stiffness within their step
            (:mod:`shoulder_drake.muscles.coupling`); False leaves the membrane forces explicit over the
            plant's step, which is unstable for meshes refined along the fibres (for comparison only).
        coupling_lines: how the plant carries the implicit coupling: "body" (at most six constraints per
            bone, the same stiffness exactly; :func:`shoulder_drake.muscles.coupling.per_body_lines`) or
            "patch" (one per direction of each lumped half patch, ~210 at the default mesh; slower).
        muscles: a muscle data file (the format of ``sdf/muscles.toml``: segments, lines, fibre
            parameters, wrap surfaces) in place of the built-in one, e.g. for a sensitivity study or
            subject-specific data; None for ``sdf/muscles.toml``.
    """

    name: str = "intact"
    torn: tuple[str, ...] = ()
    reverse: bool = False
    implant: ReverseImplant | None = None
    motion: Path | None = None
    markers: dict | None = None
    motion_gaps: str = "raise"
    peak_flexion_deg: float = 150.0
    start_flexion_deg: float | None = None
    raise_duration_s: float = 2.5
    hold_before_s: float = 0.2
    hold_after_s: float = 0.0
    resolution: tuple[int, int] | str = "default"
    time_step_s: float = DEFAULT_TIME_STEP
    log_period_s: float = 0.01
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    membranes: MembraneSettings = field(default_factory=MembraneSettings)
    mesh_dir: Path | None = None
    implicit_coupling: bool = True
    coupling_lines: str = "body"
    muscles: Path | None = None

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name):
            raise ScenarioError(f"scenario {self.name!r}: field 'name' must be a folder name: letters, digits "
                                f"and '+-_.', not starting with '.'")
        if self.motion_gaps not in GAP_POLICIES:
            raise ScenarioError(f"scenario '{self.name}': field 'motion_gaps' must be 'raise', 'interpolate' or "
                                f"'keep', got {self.motion_gaps!r}")
        if isinstance(self.resolution, str) and self.resolution not in RESOLUTIONS:
            raise ScenarioError(f"scenario '{self.name}': field 'resolution': unknown name {self.resolution!r} "
                                f"(known: {', '.join(RESOLUTIONS)})")
        for attr in ("raise_duration_s", "time_step_s", "log_period_s"):
            if not getattr(self, attr) > 0:
                raise ScenarioError(f"scenario '{self.name}': field '{attr}' must be positive")
        for attr in ("hold_before_s", "hold_after_s"):
            if not getattr(self, attr) >= 0:
                raise ScenarioError(f"scenario '{self.name}': field '{attr}' must be non-negative")
        if self.coupling_lines not in ("body", "patch"):
            raise ScenarioError(f"scenario '{self.name}': field 'coupling_lines' must be 'body' or 'patch', "
                                f"got {self.coupling_lines!r}")
        if not 0 < self.peak_flexion_deg < 180:
            raise ScenarioError(f"scenario '{self.name}': field 'peak_flexion_deg' must be in (0, 180)")
        if self.start_flexion_deg is not None and not 0 <= self.start_flexion_deg < self.peak_flexion_deg:
            raise ScenarioError(f"scenario '{self.name}': field 'start_flexion_deg' must be in [0, "
                                f"peak_flexion_deg = {self.peak_flexion_deg:g})")

    @property
    def mesh_resolution(self) -> tuple[int, int]:
        return RESOLUTIONS[self.resolution] if isinstance(self.resolution, str) else tuple(self.resolution)

    @property
    def torn_label(self) -> str:
        return "+".join(self.torn)

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_name(cls, name: str, **settings) -> "Scenario":
        """A study scenario by name (``intact``, ``ssp``, ``ssp-ssc``, ``ssp-isp-tmi``, each ± ``+rev``)."""
        try:
            torn, reverse = parse_scenario_name(name)
        except ValueError as err:
            raise ScenarioError(f"unknown scenario {name!r}: {err} (study scenarios: {', '.join(STUDY_SCENARIOS)})"
                                ) from None
        return cls(name=name, torn=tuple(torn), reverse=reverse, **settings)


def study_scenarios(**settings) -> list[Scenario]:
    """The study's 8 scenarios (with the same settings)."""
    return [Scenario.from_name(name, **settings) for name in STUDY_SCENARIOS]


#: The scenario file's field names: those of :class:`Scenario` (the same names in TOML, Python and
#: ``summary.json``); ``controller``, ``membranes`` and ``implant`` are tables of their dataclasses' fields.
_TOP_FIELDS = {f.name for f in dataclasses.fields(Scenario)}
_TABLES = {"controller": ControllerSettings, "membranes": MembraneSettings}
_MOVED = {"cor_offset_G_m": "implant.cor_offset_G_m", "humerus_offset_G_m": "implant.humerus_offset_G_m",
          "raise_duration": "raise_duration_s", "hold_before": "hold_before_s", "hold_after": "hold_after_s",
          "time_step": "time_step_s", "log_period": "log_period_s", "torn_muscles": "torn"}


def muscle_file_names(path: Path | str | None, where: str) -> tuple[str, ...]:
    """The muscle names of a muscle data file (None: the built-in ``sdf/muscles.toml``), the whole file
    checked: a missing or malformed file is a :class:`ScenarioError` starting with ``where`` (then the file
    and its field)."""
    if path is not None and not Path(path).is_file():
        raise ScenarioError(f"{where}: no file {path}")
    try:
        return muscle_names(path)
    except MuscleDataError as err:
        raise ScenarioError(f"{where}: {err}") from None


def _scenario_from_table(table: dict[str, Any], where: str, base: Path) -> Scenario:
    unknown = set(table) - _TOP_FIELDS
    if unknown:
        hints = [f"'{k}' is now '{_MOVED[k]}'" for k in sorted(unknown) if k in _MOVED]
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}"
                            + (f" ({'; '.join(hints)})" if hints else f" (known: {', '.join(sorted(_TOP_FIELDS))})"))
    if "name" not in table or not isinstance(table["name"], str) or not table["name"]:
        raise ScenarioError(f"{where}: field 'name' (a non-empty string) is required")
    name = table["name"]
    where = f"{where} '{name}'"
    muscles_file = _path_field(table, "muscles", where, base, "a muscle data file path")
    muscles = muscle_file_names(muscles_file, f"{where}: field 'muscles'")
    if "torn" in table:
        torn = table["torn"]
        if not isinstance(torn, list) or not all(isinstance(m, str) for m in torn):
            raise ScenarioError(f"{where}: field 'torn' must be a list of muscle names")
        torn = [TEAR_ABBREVIATIONS.get(m, m) for m in torn]
        bad = [m for m in torn if m not in muscles]
        if bad:
            raise ScenarioError(f"{where}: field 'torn': unknown muscle(s) {bad} (known: {', '.join(muscles)})")
        reverse = False
    elif name.removesuffix(REVERSE_SUFFIX) in STUDY_SCENARIOS or name in STUDY_SCENARIOS:
        torn, reverse = parse_scenario_name(name)
    else:
        torn, reverse = [], False
    reverse = table.get("reverse", reverse)
    if not isinstance(reverse, bool):
        raise ScenarioError(f"{where}: field 'reverse' must be true or false, got {reverse!r}")
    fields: dict[str, Any] = {"implant": _implant(table, where)}
    if fields["implant"] is not None and not reverse:
        raise ScenarioError(f"{where}: field 'implant' needs reverse = true (a native shoulder has no implant)")
    for key, cls in _TABLES.items():
        if key in table:
            fields[key] = _settings_table(cls, table[key], key, where)
    resolution = table.get("resolution", "default")
    if isinstance(resolution, list) and len(resolution) == 2 and all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 2 for n in resolution):
        resolution = tuple(resolution)
    elif not isinstance(resolution, str):
        raise ScenarioError(f"{where}: field 'resolution' must be a name ({', '.join(map(repr, RESOLUTIONS))}) or "
                            f"[n_across, n_along] (integers >= 2), got {resolution!r}")
    for key in ("peak_flexion_deg", "start_flexion_deg", "raise_duration_s", "hold_before_s", "hold_after_s",
                "time_step_s", "log_period_s"):
        if key in table:
            if not _is_number(table[key]):
                raise ScenarioError(f"{where}: field '{key}' must be a number, got {table[key]!r}")
            fields[key] = float(table[key])
    for key in ("motion_gaps", "coupling_lines"):
        if key in table and not isinstance(table[key], str):
            raise ScenarioError(f"{where}: field '{key}' must be a string, got {table[key]!r}")
    if "implicit_coupling" in table and not isinstance(table["implicit_coupling"], bool):
        raise ScenarioError(f"{where}: field 'implicit_coupling' must be true or false, "
                            f"got {table['implicit_coupling']!r}")
    fields.update({k: table[k] for k in ("motion_gaps", "implicit_coupling", "coupling_lines") if k in table})
    if "markers" in table:
        if not isinstance(table["markers"], dict):
            raise ScenarioError(f"{where}: field 'markers' must be a table of landmark = marker name "
                                f"(or {{marker = coefficient, ...}}), got {table['markers']!r}")
        try:
            fields["markers"] = normalise_map(table["markers"], source=f"{where}: field 'markers'")
        except LandmarkMapError as err:
            raise ScenarioError(str(err)) from None
    try:
        return Scenario(name=name, torn=tuple(torn), reverse=reverse, resolution=resolution,
                        motion=_path_field(table, "motion", where, base, "a .trc or .c3d file path"),
                        mesh_dir=_path_field(table, "mesh_dir", where, base, "a folder path", folder=True),
                        muscles=muscles_file, **fields)
    except ScenarioError as err:
        raise ScenarioError(f"{where}: {str(err).removeprefix(f'scenario {name!r}: ')}") from None


def scenario_from_table(table: dict[str, Any], where: str, base: Path) -> Scenario:
    """A scenario from one ``[[scenario]]`` table (the fields of a scenario file; paths relative to ``base``).

    Raises:
        ScenarioError: a bad field, named with ``where``.
    """
    return _scenario_from_table(table, where, base)


def _implant(table: dict[str, Any], where: str) -> ReverseImplant | None:
    """The ``implant`` table (its fields as :class:`~shoulder_drake.skeleton.model.ReverseImplant`'s; those
    not given are the study's), or None without one."""
    if "implant" not in table:
        return None
    tab = table["implant"]
    names = {f.name for f in dataclasses.fields(ReverseImplant)}
    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: field 'implant' must be a table of {', '.join(sorted(names))}")
    if set(tab) - names:
        raise ScenarioError(f"{where}: implant field(s) {', '.join(sorted(set(tab) - names))} unknown "
                            f"(known: {', '.join(sorted(names))})")
    default = ReverseImplant.default()
    values = {}
    for key in names:
        value = tab.get(key, getattr(default, key))
        if not (isinstance(value, (list, tuple)) and len(value) == 3 and all(_is_number(x) for x in value)):
            raise ScenarioError(f"{where}: field 'implant.{key}' must be a list of 3 numbers (m), got {value!r}")
        values[key] = tuple(float(x) for x in value)
    return ReverseImplant(**values)


def _settings_table(cls, tab, key: str, where: str):
    """A ``controller`` or ``membranes`` table as its settings dataclass, each field of its default's type."""
    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: field '{key}' must be a table")
    known = {f.name for f in dataclasses.fields(cls)}
    bad = set(tab) - known
    if bad:
        raise ScenarioError(f"{where}: {key} field(s) {', '.join(sorted(bad))} unknown (known: {', '.join(sorted(known))})")
    defaults = dataclasses.asdict(cls())
    values = {}
    for name, value in tab.items():
        _check_type(f"{key}.{name}", defaults[name], value, where)
        if isinstance(defaults[name], float) and _is_number(value):
            value = float(value)  # 200 and 200.0 are one setting (and one shared set-up)
        elif isinstance(defaults[name], dict):
            value = {**defaults[name], **{k: float(v) for k, v in value.items()}}  # a table adds to its default
        values[name] = value
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{where}: field '{key}': {err}") from None


def _path_field(table: dict[str, Any], key: str, where: str, base: Path, kind: str, folder: bool = False
                ) -> Path | None:
    """The existing file (or ``folder``) a scenario field names, relative to ``base`` (the scenario file's
    folder), or None without the field; ``kind`` says what the field must be, for the error."""
    if key not in table:
        return None
    if not isinstance(table[key], str):
        raise ScenarioError(f"{where}: field '{key}' must be {kind}, got {table[key]!r}")
    path = Path(table[key])
    path = path if path.is_absolute() else base / path
    if not (path.is_dir() if folder else path.is_file()):
        raise ScenarioError(f"{where}: field '{key}': no {'folder' if folder else 'file'} {path}")
    return path


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_type(key: str, default, value, where: str) -> None:
    """The TOML type of a setting: as its default (a number, a string, true or false, or a table of numbers
    by name; a setting whose default is None takes a number)."""
    if isinstance(default, dict):
        ok = isinstance(value, dict) and all(isinstance(k, str) and _is_number(v) for k, v in value.items())
        kind = "a table of numbers by name"
    elif isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    else:  # a number, or None for "the default" (TOML has no null: leave the field out)
        ok, kind = _is_number(value), "a number"
    if not ok:
        raise ScenarioError(f"{where}: field '{key}' must be {kind}, got {value!r}")


def load_scenarios(path: str | Path) -> list[Scenario]:
    """Scenarios from a TOML file: ``[defaults]`` (optional, applied to all) and ``[[scenario]]`` tables.

    Example::

        [defaults]
        resolution = "test"
        [defaults.controller]
        solver = "osqp"

        [[scenario]]
        name = "ssp-isp"
        torn = ["ssp", "isp"]        # muscle names or the study's abbreviations
        reverse = true
        motion = "FLX01.trc"         # relative to this file
        muscles = "my_muscles.toml"  # optional: muscle data in place of sdf/muscles.toml (same format)
        [scenario.implant]           # the reverse implant's offsets, glenoid frame (m)
        cor_offset_G_m = [-0.015, -0.004, 0.0]
        [scenario.membranes]         # the membranes' numerics (MembraneSettings)
        alpha = 200.0

    The field names are those of :class:`Scenario`, :class:`~shoulder_drake.control.settings.ControllerSettings`,
    :class:`~shoulder_drake.muscles.settings.MembraneSettings` and
    :class:`~shoulder_drake.skeleton.model.ReverseImplant`, as in ``summary.json``.
    """
    path = Path(path)
    data = read_toml(path, ScenarioError, "scenario file")
    unknown = set(data) - {"defaults", "scenario"}
    if unknown:
        raise ScenarioError(f"{path}: unknown top-level table(s) {', '.join(sorted(unknown))} "
                            "(expected [defaults] and [[scenario]])")
    defaults = data.get("defaults", {})
    tables = data.get("scenario", [])
    if not isinstance(defaults, dict):
        raise ScenarioError(f"{path}: [defaults] must be one table of scenario fields")
    if not isinstance(tables, list) or not tables or not all(isinstance(s, dict) for s in tables):
        raise ScenarioError(f"{path}: no [[scenario]] table (each scenario is a [[scenario]] table)")
    scenarios = []
    for k, table in enumerate(tables):
        merged = {**defaults, **table}
        for key in (*_TABLES, "implant"):
            d, s = defaults.get(key), table.get(key)
            if d is not None and not isinstance(d, dict):
                raise ScenarioError(f"{path}: [defaults] field '{key}' must be a table")
            if isinstance(d, dict) and isinstance(s, dict):
                merged[key] = {**d, **s}
        # a default implant is for the scenarios that have one (a study name with +rev, or reverse = true)
        reverse = merged.get("reverse", "torn" not in merged and str(merged.get("name", "")).endswith(REVERSE_SUFFIX))
        if "implant" in defaults and "implant" not in table and reverse is not True:
            del merged["implant"]
        scenarios.append(_scenario_from_table(merged, f"{path}: scenario[{k}]", path.parent))
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{path}: duplicate scenario names in {names}")
    return scenarios
