"""OpenSim files out (issue 20, item 3): Storage (.mot/.sto) and TRC per scenario, read back by the project's
readers and, where the optional ``opensim`` package is installed, by OpenSim itself."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from shoulder_drake.analysis.opensim_files import (
    JOINT_REACTION_COLUMNS,
    KINEMATICS_COLUMNS,
    StorageFormatError,
    increasing,
    read_storage,
    write_storage,
)
from shoulder_drake.motion.trc import read_trc

FILES = ("landmarks.trc", "kinematics.mot", "activations.sto", "joint_reaction.sto")


def test_storage_header_is_opensims_version_1(tmp_path):
    path = write_storage(tmp_path / "k.mot", {"time": [0.0, 0.01, 0.02], "a_deg": [1.0, 2.0, 3.5]},
                         name="trial", in_degrees=True)
    lines = path.read_text().splitlines()
    assert lines[:7] == ["trial", "version=1", "nRows=3", "nColumns=2", "inDegrees=yes", "endheader", "time\ta_deg"]
    assert lines[7].split("\t") == ["0", "1"]
    back = read_storage(path)
    assert back.in_degrees and back.name == "trial"
    np.testing.assert_array_equal(back.table["a_deg"], [1.0, 2.0, 3.5])
    with pytest.raises(ValueError, match="first column must be 'time'"):
        write_storage(tmp_path / "x.sto", {"a": [1.0]}, name="x")


def test_storage_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.sto"
    bad.write_text("x\nversion=1\nnRows=2\nnColumns=2\ntime\ta\n0\t1\n")
    with pytest.raises(StorageFormatError, match=r"bad\.sto.*endheader"):
        read_storage(bad)
    bad.write_text("x\nversion=1\nnRows=3\nnColumns=2\nendheader\ntime\ta\n0\t1\n")
    with pytest.raises(StorageFormatError, match=r"bad\.sto: nRows=3 but the table has 1 rows"):
        read_storage(bad)


def test_increasing_drops_a_repeated_last_time():
    np.testing.assert_array_equal(increasing([0.01, 0.02, 0.03, 0.03]), [True, True, True, False])
    # as written (10 significant digits): 0.15000000000000002 is 0.15 again
    np.testing.assert_array_equal(increasing([0.14, 0.15, 0.15000000000000002]), [True, True, False])


@pytest.fixture
def run_folder(short_intact_run):
    return short_intact_run


def test_a_run_writes_its_opensim_files_and_they_agree_with_the_log(run_folder):
    assert all((run_folder / f).is_file() for f in FILES)
    ts = pd.read_csv(run_folder / "timeseries.csv")
    ts = ts[increasing(ts["time"])].reset_index(drop=True)
    kin = read_storage(run_folder / "kinematics.mot")
    assert kin.in_degrees and list(kin.table.columns) == ["time", *KINEMATICS_COLUMNS]
    np.testing.assert_allclose(kin.table["time"], ts["time"])
    # the same angles as the monitor's, from the landmarks averaged over each log period (not the angles
    # averaged): equal to a few hundredths of a degree
    np.testing.assert_allclose(kin.table["humerothoracic_elevation"], ts["flexion_deg"], atol=0.05)
    np.testing.assert_allclose(kin.table["scapular_upward_rotation"], ts["scapula_upward_rotation_deg"], atol=0.05)
    assert kin.table["humerothoracic_elevation"].max() > 35.0  # the raise is in it
    jrf = read_storage(run_folder / "joint_reaction.sto")
    for column, source in JOINT_REACTION_COLUMNS.items():
        np.testing.assert_allclose(jrf.table[column], ts[source], rtol=1e-9, atol=1e-9)
    act = read_storage(run_folder / "activations.sto")
    segments = [c.removeprefix("activation_") for c in ts.columns if c.startswith("activation_")]
    assert list(act.table.columns) == ["time", *segments]
    np.testing.assert_allclose(act.table[segments].to_numpy(), ts[[f"activation_{s}" for s in segments]].to_numpy(),
                               rtol=1e-9, atol=1e-12)
    trc = read_trc(run_folder / "landmarks.trc")
    assert set(trc.names) >= {"IJ", "C7", "AC", "AA", "TS", "AI", "GH", "EM", "EL"}
    np.testing.assert_allclose(trc.time, ts["time"])
    thorax = trc.positions[:, trc.names.index("IJ")]
    np.testing.assert_allclose(thorax, np.broadcast_to(thorax[0], thorax.shape), atol=1e-9)  # the thorax is fixed
    gh = trc.positions[:, trc.names.index("GH")]
    assert 0.1 < np.linalg.norm(gh[0] - thorax[0]) < 0.3  # metres: read back from mm


def test_export_makes_them_again(run_folder, capsys):
    from shoulder_drake.cli import main

    (run_folder / "kinematics.mot").unlink()
    assert main(["export", str(run_folder.parent)]) == 0
    assert (run_folder / "kinematics.mot").is_file()
    assert main(["export", str(run_folder.parent / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_opensim_reads_them(run_folder):
    opensim = pytest.importorskip("opensim", reason="the optional opensim package is not installed")
    for name in ("kinematics.mot", "activations.sto", "joint_reaction.sto"):
        storage = opensim.Storage(str(run_folder / name))
        assert storage.getSize() == int(read_storage(run_folder / name).header["nRows"])
        table = opensim.TimeSeriesTable(str(run_folder / name))
        assert table.getNumColumns() == len(read_storage(run_folder / name).table.columns) - 1
    markers = opensim.TimeSeriesTableVec3(str(run_folder / "landmarks.trc"))
    assert markers.getNumColumns() == len(read_trc(run_folder / "landmarks.trc").names)
