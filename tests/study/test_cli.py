"""``shoulder-drake validate --study DIR`` only reads an existing intact run (issue 16): no simulation here.

A missing or mistyped ``--study`` folder, or one without ``intact/timeseries.csv``, is an error (exit 2,
message naming the folder and what is missing) that creates nothing; running belongs to ``--out`` only.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from shoulder_drake.analysis.synthetic import write_synthetic_study
from shoulder_drake.cli import main


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty current folder, so a folder created by mistake (e.g. the default ``--out``) shows."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_mistyped_study_folder_is_an_error_and_creates_nothing(workdir, capsys):
    missing = workdir / "resluts"  # mistyped "results"
    assert main(["validate", "--study", str(missing)]) == 2
    err = capsys.readouterr().err
    assert f"--study {missing}: no such folder" in err
    assert "--out" in err  # says where running belongs
    assert not missing.exists()
    assert _tree(workdir) == []


def test_relative_mistyped_study_folder_creates_no_top_level_folder(workdir, capsys):
    assert main(["validate", "--study", "resluts"]) == 2
    assert "--study resluts: no such folder" in capsys.readouterr().err
    assert _tree(workdir) == []


def test_study_folder_without_intact_run_is_an_error(workdir, capsys):
    study = workdir / "study"
    write_synthetic_study(study, scenarios=("ssp",))
    before = _tree(workdir)
    assert main(["validate", "--study", str(study)]) == 2
    err = capsys.readouterr().err
    assert f"--study {study}: no intact run" in err
    assert str(study / "intact" / "timeseries.csv") in err
    assert "present: ssp" in err
    assert _tree(workdir) == before  # no intact run, no validation.md written


def test_empty_study_folder_is_an_error(workdir, capsys):
    (workdir / "empty").mkdir()
    assert main(["validate", "--study", "empty"]) == 2
    assert "no intact run in this folder" in capsys.readouterr().err
    assert _tree(workdir) == ["empty"]


def test_study_given_a_file_is_an_error(workdir, capsys):
    (workdir / "notes.txt").write_text("x")
    assert main(["validate", "--study", "notes.txt"]) == 2
    assert "--study notes.txt: not a folder" in capsys.readouterr().err
    assert _tree(workdir) == ["notes.txt"]


def test_run_options_with_study_are_an_error(workdir, capsys):
    study = workdir / "study"
    write_synthetic_study(study, scenarios=("intact",))
    before = _tree(workdir)
    assert main(["validate", "--study", str(study), "--resolution", "test"]) == 2
    assert "--resolution: only for running the intact scenario into --out" in capsys.readouterr().err
    assert _tree(workdir) == before


def test_study_and_out_together_are_a_usage_error(workdir, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["validate", "--study", "a", "--out", "b"])
    assert exit_info.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert _tree(workdir) == []


def test_study_with_intact_run_is_validated_in_place(workdir, capsys):
    study = workdir / "study"
    write_synthetic_study(study, scenarios=("intact",))
    assert main(["validate", "--study", str(study)]) == 0
    assert "# Validation of the intact model" in capsys.readouterr().out
    assert (study / "validation.md").is_file() and (study / "validation.csv").is_file()
    assert _tree(workdir) == sorted(["study", *(f"study/{p}" for p in _tree(study))])  # nothing outside it


def test_command_line_exit_code(workdir):
    """The installed command, not only ``main``: non-zero exit, message on stderr, nothing created."""
    command = Path(sys.executable).with_name("shoulder-drake")
    argv = [str(command)] if command.is_file() else [sys.executable, "-m", "shoulder_drake.cli"]
    done = subprocess.run([*argv, "validate", "--study", "resluts"], cwd=workdir, capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"}, timeout=120)
    assert done.returncode == 2
    assert "--study resluts: no such folder" in done.stderr
    assert done.stdout == ""
    assert _tree(workdir) == []


def test_scapula_tracking_option_keeps_the_scenario_files_controller_settings(tmp_path):
    from shoulder_drake.cli import _controller_options, build_parser
    from shoulder_drake.study.scenario import load_scenarios

    f = tmp_path / "s.toml"
    f.write_text('[[scenario]]\nname = "x"\n[scenario.controller]\nactivation_weight = 2e-3\n')
    (scenario,) = load_scenarios(f)
    args = build_parser().parse_args(["run", "x", "--out", str(tmp_path), "--scapula-tracking", "springs"])
    changed = _controller_options(scenario, args)
    assert changed.controller.scapula_tracking == "springs" and changed.controller.activation_weight == 2e-3
    plain = build_parser().parse_args(["run", "x", "--out", str(tmp_path)])
    assert _controller_options(scenario, plain) is scenario
    with pytest.raises(SystemExit):
        build_parser().parse_args(["study", "--out", str(tmp_path), "--scapula-tracking", "spring"])


def test_gh_stability_option_turns_the_constraint_on(tmp_path):
    from shoulder_drake.cli import _controller_options, build_parser
    from shoulder_drake.study.scenario import Scenario

    args = build_parser().parse_args(["study", "--out", str(tmp_path), "--gh-stability"])
    s = _controller_options(Scenario.from_name("intact"), args)
    assert s.controller.stability_constraint and s.controller.scapula_tracking == "qp"
