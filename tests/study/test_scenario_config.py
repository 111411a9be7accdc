"""One configuration: the scenario, controller and membrane settings have the same names in TOML, Python and
``summary.json``, every membrane option is settable from a scenario file, and a default is defined once."""

from __future__ import annotations

import dataclasses

import pytest

from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.skeleton.model import ReverseImplant
from shoulder_drake.study.runner import _settings
from shoulder_drake.study.scenario import Scenario, ScenarioError, load_scenarios


def _names(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def test_every_setting_round_trips_through_a_scenario_file(tmp_path):
    """A file that sets every field of the controller, membrane and implant tables (to a non-default value
    where it can) gives exactly those settings; the summary's record of the scenario uses the same names."""
    membranes = dict(density=1000.0, k_wrap=2e5, k_wrap_max=3e5, wrap_stiffness_scales_with_thickness=True,
                     alpha=150.0, beta=2e-3, contact_dissipation_time=5e-4, recheck_depth=1e-3, fibre_lines=False,
                     solver="sparse", kernel="numba", thickness_rule="design")
    assert set(membranes) == _names(MembraneSettings), "the test must set every membrane setting"
    text = ['[[scenario]]', 'name = "custom"', 'reverse = true', 'resolution = "test"', 'raise_duration_s = 1.5',
            'hold_before_s = 0.1', 'hold_after_s = 0.05', 'time_step_s = 0.001', 'log_period_s = 0.02',
            '[scenario.membranes]']
    text += [f"{k} = {str(v).lower() if isinstance(v, bool) else (repr(v) if isinstance(v, str) else v)}"
             .replace("'", '"') for k, v in membranes.items()]
    text += ['[scenario.implant]', 'cor_offset_G_m = [-0.01, 0.0, 0.0]', 'humerus_offset_G_m = [0.0, -0.01, 0.0]',
             '[scenario.controller]', 'solver = "osqp"', 'activation_weight = 2e-3']
    f = tmp_path / "s.toml"
    f.write_text("\n".join(text) + "\n")
    (s,) = load_scenarios(f)
    assert s.membranes == MembraneSettings(**membranes)
    assert s.implant == ReverseImplant((-0.01, 0.0, 0.0), (0.0, -0.01, 0.0))
    assert s.controller == ControllerSettings(solver="osqp", activation_weight=2e-3)
    assert (s.raise_duration_s, s.hold_before_s, s.hold_after_s, s.log_period_s) == (1.5, 0.1, 0.05, 0.02)
    record = _settings(s)
    assert set(record) == _names(Scenario)
    assert set(record["membranes"]) == _names(MembraneSettings)
    assert set(record["controller"]) == _names(ControllerSettings)
    assert set(record["implant"]) == _names(ReverseImplant)


@pytest.mark.parametrize("line, hint", [("cor_offset_G_m = [0.0, 0.0, 0.0]", "implant.cor_offset_G_m"),
                                        ("raise_duration = 2.0", "raise_duration_s")])
def test_an_old_field_name_says_its_new_one(tmp_path, line, hint):
    f = tmp_path / "old.toml"
    f.write_text(f'[[scenario]]\nname = "x"\n{line}\n')
    with pytest.raises(ScenarioError, match=rf"old.toml.*is now '{hint}'"):
        load_scenarios(f)


@pytest.mark.parametrize("table, message", [
    ('[scenario.membranes]\nalpha = "fast"', r"membranes.alpha.*a number"),
    ('[scenario.membranes]\nsolver = "lu"', r"'membranes'.*solver"),
    ('[scenario.membranes]\nbogus = 1', r"membranes field\(s\) bogus unknown"),
    ('[scenario.implant]\ncor_offset_G_m = [0.0, 0.0]', r"implant.cor_offset_G_m.*3 numbers"),
    ('coupling_lines = "nodes"', r"'coupling_lines' must be 'body' or 'patch'"),
    ('coupling_lines = 6', r"'coupling_lines' must be a string"),
])
def test_a_bad_setting_names_the_file_scenario_and_field(tmp_path, table, message):
    f = tmp_path / "bad.toml"
    f.write_text(f'[[scenario]]\nname = "x"\n{table}\n')
    with pytest.raises(ScenarioError, match=rf"bad.toml: scenario\[0\] 'x'.*{message}"):
        load_scenarios(f)


def test_defaults_table_applies_to_every_scenario(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text('[defaults.membranes]\nalpha = 100.0\n[[scenario]]\nname = "a"\n[[scenario]]\nname = "b"\n'
                 '[scenario.membranes]\nbeta = 0.002\n')
    a, b = load_scenarios(f)
    assert a.membranes == MembraneSettings(alpha=100.0)
    assert b.membranes == MembraneSettings(alpha=100.0, beta=0.002)


def test_implants_and_weights_as_a_user_means_them(tmp_path):
    """A default implant applies to the reverse scenarios only; a scenario's own implant needs reverse; a
    partial body_weights table adds to the defaults; integer settings are the same as their floats."""
    f = tmp_path / "i.toml"
    f.write_text('[defaults.implant]\ncor_offset_G_m = [-0.01, 0.0, 0.0]\n[[scenario]]\nname = "ssp"\n'
                 '[[scenario]]\nname = "ssp+rev"\n[[scenario]]\nname = "w"\n[scenario.controller]\n'
                 'body_weights = { scapula = 0.1 }\n[scenario.membranes]\nalpha = 200\n')
    native, rev, w = load_scenarios(f)
    assert native.implant is None and rev.implant.cor_offset_G_m == (-0.01, 0.0, 0.0)
    assert w.controller.body_weights["scapula"] == 0.1 and w.controller.body_weights["clavicle"] == 0.03
    assert w.membranes == MembraneSettings() and isinstance(w.membranes.alpha, float)
    f.write_text('[[scenario]]\nname = "x"\n[scenario.implant]\ncor_offset_G_m = [0.0, 0.0, 0.0]\n')
    with pytest.raises(ScenarioError, match="'implant' needs reverse"):
        load_scenarios(f)
    f.write_text('[[scenario]]\nname = "x"\nreverse = true\n[scenario.implant]\ncor = [0.0, 0.0, 0.0]\n')
    with pytest.raises(ScenarioError, match=r"implant field\(s\) cor unknown"):
        load_scenarios(f)
    f.write_text('[[defaults]]\nresolution = "test"\n[[scenario]]\nname = "x"\n')
    with pytest.raises(ScenarioError, match=r"i.toml: \[defaults\] must be one table"):
        load_scenarios(f)


def test_start_flexion_from_a_scenario_file_and_its_errors(tmp_path):
    from shoulder_drake.study.preparation import preparation_key
    from shoulder_drake.study.scenario import RELAXED_START_DEG

    f = tmp_path / "s.toml"
    f.write_text(f'[[scenario]]\nname = "relaxed"\nstart_flexion_deg = {RELAXED_START_DEG}\n')
    (s,) = load_scenarios(f)
    assert s.start_flexion_deg == RELAXED_START_DEG
    assert preparation_key(s) != preparation_key(s.replace(start_flexion_deg=None))  # another motion
    for bad, match in (("200.0", "start_flexion_deg"), ('"low"', "start_flexion_deg.*number")):
        f.write_text(f'[[scenario]]\nname = "relaxed"\nstart_flexion_deg = {bad}\n')
        with pytest.raises(ScenarioError, match=rf"s\.toml.*{match}"):
            load_scenarios(f)
