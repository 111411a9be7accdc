"""C3D in (issue 20, item 4): a C3D file the test writes itself with ezc3d reads as the TRC file of the same
markers, gives the same targets, and its errors name the file and what is wrong."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.motion.c3d import C3dFormatError, read_markers
from shoulder_drake.motion.trc import MarkerTrajectory, write_trc

ezc3d = pytest.importorskip("ezc3d", reason="the optional C3D reader ezc3d is not installed "
                                            "(pip install 'shoulder-drake[c3d]')")

RATE = 100.0
#: The lab's frame is not the model's: markers shifted (m), as a real trial's are.
LAB_OFFSET = np.array([0.4, 1.1, -0.2])


def write_c3d(path, names, positions_m, *, rate=RATE, units="mm", missing=()):
    """A C3D file of marker positions (T, L, 3) in metres; ``missing``: (frame, marker) pairs left out."""
    scale = {"mm": 1e3, "m": 1.0, "cm": 1e2}.get(units, 1e3)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    points = np.ones((4, len(names), positions_m.shape[0]))
    points[:3] = np.transpose(positions_m * scale, (2, 1, 0))
    for f, m in missing:
        points[:3, m, f] = np.nan
    c3d["data"]["points"] = points
    c3d.write(str(path))
    return path


@pytest.fixture(scope="module")
def markers():
    """ISB-named landmarks of a short synthetic raise on the model, in a lab frame (T, L, 3) m."""
    from pydrake.systems.framework import DiagramBuilder

    from shoulder_drake.motion.synthetic import FlexionSpec, synthetic_flexion
    from shoulder_drake.motion.targets import rest_skeleton
    from shoulder_drake.skeleton.model import build_model
    from shoulder_drake.study.scenario import Scenario

    model = build_model(DiagramBuilder(), Scenario.from_name("intact"))
    times = np.arange(41) / RATE
    motion = synthetic_flexion(times, rest_skeleton(model), FlexionSpec(peak_elevation=np.radians(40.0),
                                                                        duration=0.3, start_time=0.05))
    names = tuple(motion.landmarks)
    positions = np.stack([motion.landmarks[n] for n in names], axis=1) + LAB_OFFSET
    return model, times, names, positions


def test_a_c3d_reads_as_the_trc_of_the_same_markers(markers, tmp_path):
    _, times, names, positions = markers
    write_trc(tmp_path / "t.trc", MarkerTrajectory(times, names, positions, RATE), units="mm")
    write_c3d(tmp_path / "t.c3d", names, positions)
    trc, c3d = read_markers(tmp_path / "t.trc"), read_markers(tmp_path / "t.c3d")
    assert c3d.names == trc.names and c3d.rate == RATE
    np.testing.assert_allclose(c3d.time, trc.time, atol=1e-12)
    np.testing.assert_allclose(c3d.positions, trc.positions, atol=1e-6)  # C3D stores float32 (mm)


def test_it_gives_the_same_targets(markers, tmp_path):
    from shoulder_drake.motion.targets import marker_target_motion

    model, times, names, positions = markers
    write_trc(tmp_path / "t.trc", MarkerTrajectory(times, names, positions, RATE), units="mm")
    write_c3d(tmp_path / "t.c3d", names, positions)
    a = marker_target_motion(model, tmp_path / "t.trc")
    b = marker_target_motion(model, tmp_path / "t.c3d")
    np.testing.assert_allclose(b.times, a.times, atol=1e-12)
    assert set(b.landmarks) == set(a.landmarks)
    for name in a.landmarks:
        np.testing.assert_allclose(b.landmarks[name], a.landmarks[name], atol=1e-5, err_msg=name)
    assert "t.c3d" in b.source


def test_a_marker_map_from_the_scenario_file(markers, tmp_path):
    """Lab marker names mapped to the landmarks in the scenario file; a map naming a marker the file lacks,
    or an unknown landmark, is an error naming it."""
    from shoulder_drake.motion.targets import marker_target_motion
    from shoulder_drake.study.scenario import ScenarioError, load_scenarios

    model, times, names, positions = markers
    lab = tuple(f"M_{n}" for n in names)
    write_c3d(tmp_path / "lab.c3d", lab, positions)
    f = tmp_path / "s.toml"
    f.write_text('[[scenario]]\nname = "lab"\nmotion = "lab.c3d"\n[scenario.markers]\n'
                 + "".join(f'{n} = "M_{n}"\n' for n in names))
    (scenario,) = load_scenarios(f)
    assert scenario.motion.name == "lab.c3d" and scenario.markers["GH"] == {"M_GH": 1.0}
    motion = marker_target_motion(model, scenario.motion, scenario.markers)
    reference = marker_target_motion(model, write_c3d(tmp_path / "isb.c3d", names, positions))
    np.testing.assert_allclose(motion.landmarks["EL"], reference.landmarks["EL"], atol=1e-9)
    f.write_text('[[scenario]]\nname = "lab"\n[scenario.markers]\nELBOW = "M_EL"\n')
    with pytest.raises(ScenarioError, match=r"s\.toml.*'markers'.*ELBOW"):
        load_scenarios(f)
    with pytest.raises(ValueError, match=r"lab\.c3d"):  # markers named neither as landmarks nor mapped
        marker_target_motion(model, tmp_path / "lab.c3d")
    with pytest.raises(ValueError, match=r"lab\.c3d: the marker map names marker\(s\) the file does not have: "
                                         r"NOPE \(for GH\)"):
        marker_target_motion(model, tmp_path / "lab.c3d", {**scenario.markers, "GH": "NOPE"})


def test_units_gaps_and_suffix_errors(markers, tmp_path):
    _, _, names, positions = markers
    with pytest.raises(C3dFormatError, match=r"inch\.c3d: POINT:UNITS is 'in'"):
        read_markers(write_c3d(tmp_path / "inch.c3d", names, positions, units="in"))
    metres = read_markers(write_c3d(tmp_path / "m.c3d", names, positions, units="m"))
    np.testing.assert_allclose(metres.positions, positions, atol=1e-6)
    gap = write_c3d(tmp_path / "gap.c3d", names, positions, missing=[(10, 3), (11, 3)])
    with pytest.raises(C3dFormatError, match=rf"gap\.c3d: marker {names[3]} missing at frame 10"):
        read_markers(gap)
    filled = read_markers(gap, gaps="interpolate")
    np.testing.assert_allclose(filled.positions[10:12, 3], positions[10:12, 3], atol=2e-4)  # linear over 30 ms
    assert np.isnan(read_markers(gap, gaps="keep").positions[10, 3]).all()
    edge = write_c3d(tmp_path / "edge.c3d", names, positions, missing=[(0, 2)])
    with pytest.raises(C3dFormatError, match="start or end of the record"):
        read_markers(edge, gaps="interpolate")
    with pytest.raises(ValueError, match=r"\.csv"):
        read_markers(tmp_path / "x.csv")
    (tmp_path / "bad.c3d").write_bytes(b"not a c3d file at all")
    with pytest.raises(C3dFormatError, match=r"bad\.c3d: not a readable C3D file"):
        read_markers(tmp_path / "bad.c3d")
