"""Implant design sweeps (issue 21): cases from a file, stable ids, resumable after a dead worker or a killed
command with the same final table, and the Dask engine giving the same table as the local one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from shoulder_drake.study.sweep import SWEEP_CSV, SweepError, case_id, load_sweep, run_sweep

GRID = """
[base]
reverse = true
resolution = "test"
raise_duration_s = 0.2
peak_flexion_deg = 30.0
hold_before_s = 0.05
[grid]
"implant.cor_medial_m" = [0.01, 0.019]
"implant.cor_inferior_m" = [0.0, 0.0037]
"""


def _config(tmp_path, text=GRID):
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return path


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.sort_values("case").reset_index(drop=True)


def test_cases_ids_and_errors(tmp_path):
    cases, _ = load_sweep(_config(tmp_path))
    assert len(cases) == 4 and len({c.id for c in cases}) == 4
    first = cases[0]
    assert first.table["implant"]["cor_offset_G_m"][:2] == [-0.01, -0.0]  # medial = -x of G, inferior = -y
    from pathlib import Path

    from shoulder_drake.skeleton.model import ReverseImplant
    from shoulder_drake.study.scenario import scenario_from_table

    implant = scenario_from_table(first.table, "case", Path(".")).implant
    assert implant.humerus_offset_G_m == ReverseImplant.default().humerus_offset_G_m  # not swept: the base's
    assert first.table["name"] == f"case-{first.id}"
    # the id is the settings' hash: the same case in another file's order has the same id
    again, _ = load_sweep(_config(tmp_path, GRID.replace('"implant.cor_medial_m" = [0.01, 0.019]',
                                                         '"implant.cor_medial_m" = [0.019, 0.01]')))
    assert {c.id for c in again} == {c.id for c in cases}
    assert case_id({"a": 1, "b": [1, 2]}) == case_id({"b": [1, 2], "a": 1})
    for text, match in (("[bases]\nx = 1\n", "unknown section"), ("[grid]\ntorn = []\n", "non-empty list"),
                        ("[grid]\nresolution = [\"fine\"]\n", r"sweep\.toml case 1.*resolution"),
                        ('[grid]\n"implant.cor_medial_m" = ["a"]\n', "must be numbers")):
        with pytest.raises(SweepError, match=match):
            load_sweep(_config(tmp_path, text))


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The uninterrupted sweep: its config and table."""
    folder = tmp_path_factory.mktemp("sweep")
    config = _config(folder)
    table = run_sweep(config, folder / "out", workers=2)
    return config, table


def test_a_sweep_writes_its_table_maps_and_summary(uninterrupted):
    config, table = uninterrupted
    out = config.parent / "out"
    assert list(table["status"]) == ["ok"] * 4
    assert {"case", "implant.cor_medial_m", "implant.cor_inferior_m", "rom_deg", "mean_jrf_bw_pct",
            "stable_fraction", "peak_jsf_N", "max_upward_rotation_deg"} <= set(table.columns)
    assert table["mean_jrf_N"].notna().all() and (table["rom_deg"] > 20).all()
    assert pd.read_csv(out / SWEEP_CSV).shape == table.shape
    assert len(list((out / "maps").glob("*.png"))) == 8  # one per outcome: two numeric parameters, no other
    assert (out / "summary.json").is_file()
    # started again: nothing to run, the same table
    again = run_sweep(config, out, workers=2)
    pd.testing.assert_frame_equal(_comparable(again), _comparable(table))
    # another configuration in the same folder is an error, not a mix
    (config.parent / "other").mkdir()
    other = _config(config.parent / "other", GRID.replace("0.0037", "0.002"))
    with pytest.raises(SweepError, match="another configuration"):
        run_sweep(other, out)


@pytest.mark.slow
def test_a_dead_worker_fails_its_case_only_and_resume_reruns_it(uninterrupted, tmp_path, monkeypatch):
    config, table = uninterrupted
    cases, _ = load_sweep(config)
    monkeypatch.setenv("SHOULDER_DRAKE_INJECT_ABORT", f"case-{cases[1].id}")
    first = run_sweep(config, tmp_path / "out", workers=2)
    status = dict(zip(first["case"], first["status"]))
    assert status[cases[1].id] == "failed" and sum(s == "ok" for s in status.values()) == 3
    assert "died" in first.set_index("case").loc[cases[1].id, "error"]
    monkeypatch.delenv("SHOULDER_DRAKE_INJECT_ABORT")
    resumed = run_sweep(config, tmp_path / "out", workers=2)
    pd.testing.assert_frame_equal(_comparable(resumed), _comparable(table))


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_same_table(uninterrupted, tmp_path):
    config, table = uninterrupted
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "shoulder_drake.cli", "sweep", "--config", str(config), "--out", str(out),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and not list((out / "cases").glob("*/case.json")):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the command and its worker, mid-way
    proc.wait()
    done = list((out / "cases").glob("*/case.json"))
    assert 1 <= len(done) < 4, "the kill must come mid-way"
    assert not (out / SWEEP_CSV).exists()
    resumed = run_sweep(config, out, workers=2)
    pd.testing.assert_frame_equal(_comparable(resumed), _comparable(table))


@pytest.mark.slow
def test_the_dask_engine_gives_the_same_table(uninterrupted, tmp_path):
    pytest.importorskip("distributed", reason="the optional dask.distributed is not installed "
                                              "(pip install 'shoulder-drake[dask]')")
    config, table = uninterrupted
    dask = run_sweep(config, tmp_path / "out", dask_local=2)
    pd.testing.assert_frame_equal(_comparable(dask), _comparable(table))


def test_one_case_by_index_as_a_job_arrays_task(uninterrupted, tmp_path):
    config, table = uninterrupted
    out = tmp_path / "out"
    one = run_sweep(config, out, case_index=2)
    cases, _ = load_sweep(config)
    assert list(one["id"]) == [cases[1].id] and (out / "cases" / cases[1].id / "case.json").is_file()
    assert not (out / SWEEP_CSV).exists()  # a task writes its case only
    expected = table.set_index("case").loc[cases[1].id, "mean_jrf_N"]
    assert one["mean_jrf_N"].iloc[0] == expected
    with pytest.raises(SweepError, match=r"case index 9 out of 1\.\.4"):
        run_sweep(config, out, case_index=9)
