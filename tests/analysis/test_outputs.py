"""The output table: it drives the loggers and ``timeseries.csv``; the README's column list is made from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shoulder_drake.analysis import outputs
from shoulder_drake.analysis.study_io import TIMESERIES_COLUMNS
from shoulder_drake.control.settings import ControllerSettings
from shoulder_drake.study.diagram import build_scenario_diagram
from shoulder_drake.study.runner import _timeseries, simulate_scenario
from shoulder_drake.study.scenario import Scenario

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_lists_the_columns_of_the_table():
    text = README.read_text()
    assert outputs.markdown_table() in text, "README's timeseries.csv columns differ from analysis/outputs.py " \
                                             "(regenerate with outputs.markdown_table())"


def test_the_readers_required_columns_are_written_in_order():
    names = outputs.column_names()
    assert [c for c in names if c in TIMESERIES_COLUMNS] == list(TIMESERIES_COLUMNS)


def test_every_output_names_logged_ports():
    logs = {log.name for log in outputs.LOGS}
    assert len(logs) == len(outputs.LOGS)
    for out in outputs.OUTPUTS:
        assert set(out.logs) <= logs, out.columns[0].name


@pytest.mark.parametrize("stability, scapula", [(False, "qp"), (True, "qp"), (False, "springs")],
                         ids=["study", "stability-constraint", "scapula-springs"])
def test_a_short_run_writes_exactly_the_tables_columns(stability, scapula):
    """The loggers come from LOGS (the stability constraint's predicted reaction only with it on, the
    scapula's springs only with them) and the columns from OUTPUTS, expanded per segment and landmark, in
    order."""
    scenario = Scenario.from_name("intact", resolution="test", hold_before_s=0.03, raise_duration_s=0.02,
                                  peak_flexion_deg=20.0, controller=ControllerSettings(
                                      stability_constraint=stability, scapula_tracking=scapula))
    sd = build_scenario_diagram(scenario)
    assert ("predicted_jrf_G" in sd.logs) == stability
    assert ("scapula_springs" in sd.logs) == (scapula == "springs")
    context, error, _, _ = simulate_scenario(sd)
    assert error is None, error
    table = _timeseries(sd, context)
    expected = []
    for name in outputs.column_names():
        if (name.startswith("predicted_") or name.startswith("stability_")) and not stability:
            continue
        if name.startswith("scapula_springs") and scapula != "springs":
            continue
        if "{segment}" in name:
            expected += [name.format(segment=s) for s in sd.muscles.segment_names]
        elif "{landmark}" in name:
            expected += [name.format(landmark=n) for n in sd.landmark_names]
        else:
            expected.append(name)
    assert list(table.columns) == expected
    assert np.isfinite(table.drop(columns=["stable"]).to_numpy(float)).all()
