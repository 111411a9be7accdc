"""The ``shoulder-drake`` command line.

    shoulder-drake study --out DIR           the 8 study scenarios (built-in flexion), tables, figures, report
    shoulder-drake run NAME --out DIR        one scenario (study name, or from --scenario-file), --motion FILE.trc|.c3d
    shoulder-drake validate --study DIR      the intact model against in-vivo data, from DIR's existing intact run
    shoulder-drake validate [--out DIR]      the same, running the intact scenario into DIR first if it has none
    shoulder-drake model-info                bodies, masses, joints, landmarks, rest-pose landmark positions
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def model_info(args: argparse.Namespace) -> int:
    from pydrake.systems.framework import DiagramBuilder

    from shoulder_drake.skeleton.model import LANDMARKS_BY_BODY, ReverseImplant, build_model

    builder = DiagramBuilder()
    implant = ReverseImplant.default() if args.reverse else None
    model = build_model(builder, reverse_implant=implant, mesh_dir=args.mesh_dir)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = model.plant
    pc = plant.GetMyContextFromRoot(context)
    out = sys.stdout
    out.write(f"shoulder-drake model: {model.sdf_path}\n")
    out.write(f"  {plant.num_positions()} positions, {plant.num_velocities()} velocities, time step "
              f"{plant.time_step() * 1e3:g} ms, gravity {plant.gravity_field().gravity_vector()} m/s^2\n")
    out.write(f"  reverse implant: {model.reverse_implant if model.reverse_implant else 'none (native joint)'}\n")
    out.write(f"  subject body mass {model.body_mass:.1f} kg (body weight {model.body_weight:.0f} N)\n\n")
    out.write("Bodies (mass kg, COM in the body frame m)\n")
    for name, body in model.bodies.items():
        out.write(f"  {name:13s} {body.default_mass():8.4f}  COM {np.array2string(body.default_com(), precision=4)}\n")
    out.write("\nJoints\n")
    for short, joint in model.joints.items():
        p = joint.frame_on_parent().CalcPoseInWorld(pc).translation()
        out.write(f"  {short} {joint.name():18s} {type(joint).__name__}  {joint.parent_body().name()} -> "
                  f"{joint.child_body().name()}  centre (world) {np.array2string(p, precision=4)}\n")
    for lig in model.parameters.ligaments:
        out.write(f"  ligament {lig.name}: {lig.frame_a} - {lig.frame_b}, {lig.stiffness:.0e} N/m\n")
    out.write("\nLandmarks at the rest pose (world = thorax frame, m)\n")
    positions = model.landmark_positions(pc)
    for body, names in LANDMARKS_BY_BODY.items():
        for name in names:
            x, y, z = positions[name]
            out.write(f"  {name:3s} {body:9s} {x:+.4f} {y:+.4f} {z:+.4f}\n")
    X_WG = model.X_WG(pc)
    out.write(f"\nGlenoid frame origin (world) {np.array2string(X_WG.translation(), precision=4)}, normal "
              f"{np.array2string(X_WG.rotation().col(0), precision=3)}; outline of {len(model.glenoid_outline)} "
              f"points; GH centre in the glenoid frame {np.array2string(model.p_GoH_G(pc) * 1e3, precision=1)} mm\n")
    return 0


def _scenario_settings(args: argparse.Namespace) -> dict:
    from shoulder_drake.study.scenario import parse_resolution

    settings = {}
    if getattr(args, "resolution", None):
        settings["resolution"] = parse_resolution(args.resolution)
    for key in ("peak_flexion_deg", "start_flexion_deg", "raise_duration_s", "hold_before_s"):
        if getattr(args, key, None) is not None:
            settings[key] = getattr(args, key)
    if getattr(args, "muscles", None):
        from shoulder_drake.study.scenario import muscle_file_names

        muscle_file_names(args.muscles, "--muscles")  # the whole file checked before any scenario runs
        settings["muscles"] = Path(args.muscles)
    return settings


def _controller_options(scenario, args: argparse.Namespace):
    """``scenario`` with the controller options of the command line (its other controller settings kept)."""
    import dataclasses

    changes = {}
    if getattr(args, "scapula_tracking", None):
        changes["scapula_tracking"] = args.scapula_tracking
    if getattr(args, "gh_stability", False):
        changes["stability_constraint"] = True
    return scenario.replace(controller=dataclasses.replace(scenario.controller, **changes)) if changes else scenario


def study(args: argparse.Namespace) -> int:
    from shoulder_drake.study.runner import run_study
    from shoulder_drake.study.scenario import Scenario, load_scenarios, study_scenarios

    settings = _scenario_settings(args)
    if args.scenario_file:
        scenarios = [s.replace(**settings) for s in load_scenarios(args.scenario_file)]
    else:
        names = args.scenarios.split(",") if args.scenarios else None
        scenarios = [Scenario.from_name(n, **settings) for n in names] if names else study_scenarios(**settings)
    scenarios = [_controller_options(s, args) for s in scenarios]
    print(f"shoulder-drake study: {len(scenarios)} scenario(s) -> {args.out} ({args.workers} worker(s))", flush=True)
    summary = run_study(scenarios, args.out, workers=args.workers, validate=not args.no_validate)
    if args.replay:
        _replays(args.out)
    failed = [n for n, s in summary["scenarios"].items() if s["status"] != "ok"]
    _print_tables(summary.get("report", {}))
    if "validation_md" in summary.get("report", {}):
        print(Path(summary["report"]["validation_md"]).read_text(), end="")
    for key in ("report_error", "validation_error"):
        if key in summary:
            print(f"{key.replace('_', ' ')}: {summary[key]}", flush=True)
    print(f"done in {summary['wall_time_s']:.1f} s; {len(scenarios) - len(failed)} ok"
          + (f", failed: {', '.join(failed)}" if failed else ""), flush=True)
    return 1 if failed else 0


def _print_tables(report: dict) -> None:
    """The ROM and JRF-difference tables of a study's report, as plain text."""
    import pandas as pd

    for key, title in (("rom", "Range of motion (deg)"), ("jrf_difference", "Mean |JRF| difference from intact (%)")):
        if key in report:
            table = pd.read_csv(report[key])
            table["torn"] = table["torn"].fillna("")  # intact: no torn muscle, not a missing value
            print(f"\n{title} ({report[key]}):\n{table.to_string(index=False, float_format=lambda v: f'{v:.1f}')}\n")


def run(args: argparse.Namespace) -> int:
    from shoulder_drake.study.runner import run_study
    from shoulder_drake.study.scenario import Scenario, ScenarioError, load_scenarios

    settings = _scenario_settings(args)
    if args.scenario_file:
        matches = [s for s in load_scenarios(args.scenario_file) if s.name == args.name]
        if not matches:
            raise ScenarioError(f"{args.scenario_file}: no scenario named {args.name!r}")
        scenario = matches[0].replace(**settings)
    else:
        scenario = Scenario.from_name(args.name, **settings)
    if args.motion:
        if not Path(args.motion).is_file():
            raise ScenarioError(f"--motion: no file {args.motion}")
        scenario = scenario.replace(motion=Path(args.motion), motion_gaps=args.motion_gaps)
    scenario = _controller_options(scenario, args)
    summary = run_study([scenario], args.out, workers=1)
    if args.replay:
        _replays(Path(args.out) / scenario.name)
    return 0 if summary["scenarios"][scenario.name]["status"] == "ok" else 1


def _validate_into(study_dir) -> int:
    from shoulder_drake.analysis.validation import validate_study, write_validation

    report = validate_study(study_dir)
    write_validation(report, study_dir)
    print(report.to_markdown())
    return 0 if report.passed else 1


_SCENARIO_OPTIONS = ("resolution", "peak_flexion_deg", "start_flexion_deg", "raise_duration_s", "hold_before_s",
                     "muscles", "scapula_tracking", "gh_stability")


def _intact_log(study_dir: Path) -> Path:
    return study_dir / "intact" / "timeseries.csv"


def _check_study_dir(study_dir: Path) -> None:
    """``--study DIR`` only reads an existing intact run: ValueError naming the folder and what is missing."""
    hint = "--study only validates an existing run; to run the intact scenario, use --out DIR instead"
    if not study_dir.exists():
        raise ValueError(f"--study {study_dir}: no such folder; {hint}")
    if not study_dir.is_dir():
        raise ValueError(f"--study {study_dir}: not a folder; {hint}")
    if not _intact_log(study_dir).is_file():
        present = sorted(p.parent.name for p in study_dir.glob("*/timeseries.csv"))
        raise ValueError(f"--study {study_dir}: no intact run in this folder: {_intact_log(study_dir)} does not "
                         f"exist (scenario runs present: {', '.join(present) if present else 'none'}); {hint}")


def validate(args: argparse.Namespace) -> int:
    if args.study is not None:
        given = [f"--{k.replace('_', '-')}" for k in _SCENARIO_OPTIONS if getattr(args, k, None) is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: only for running the intact scenario into --out; "
                             f"--study {args.study} validates its existing run as it is")
        study_dir = Path(args.study)
        _check_study_dir(study_dir)  # before anything is written: a mistyped path must not become a folder
        return _validate_into(study_dir)

    from shoulder_drake.study.runner import run_study
    from shoulder_drake.study.scenario import Scenario

    out = Path(args.out)
    if not _intact_log(out).is_file():
        print(f"no intact run in {out}: running the intact scenario first", flush=True)
        run_study([_controller_options(Scenario.from_name("intact", **_scenario_settings(args)), args)], out,
                  workers=1, validate=False)
    return _validate_into(out)


def sweep(args: argparse.Namespace) -> int:
    from shoulder_drake.analysis.study_io import STATUS_OK
    from shoulder_drake.study.sweep import run_sweep

    table = run_sweep(args.config, args.out, workers=args.workers, dask_address=args.dask, dask_local=args.dask_local,
                      resume=not args.no_resume, case_index=args.case_index)
    return 0 if (table["status"] == STATUS_OK).all() else 1


def _replays(run_dir) -> None:
    """Write the replays of a run and say where (a failure is reported, the run stands)."""
    try:
        _write_replays(run_dir)
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"replay: {err}", flush=True)


def _write_replays(run_dir) -> None:
    """The replays of a run, and the study's report.html again (its links to them)."""
    from shoulder_drake.analysis.report_html import REPORT_HTML, write_report_html
    from shoulder_drake.study.replay import make_replays

    for name, path in make_replays(run_dir).items():
        print(f"replay {name}: {path} ({path.stat().st_size / 1e6:.1f} MB)", flush=True)
    if (Path(run_dir) / REPORT_HTML).is_file():
        print(f"report: {write_report_html(run_dir)}", flush=True)


def replay(args: argparse.Namespace) -> int:
    if not Path(args.run_dir).is_dir():
        raise ValueError(f"{args.run_dir}: no such folder")
    _write_replays(args.run_dir)
    return 0


def export(args: argparse.Namespace) -> int:
    from shoulder_drake.analysis.opensim_files import export_scenario
    from shoulder_drake.analysis.study_io import TIMESERIES_FILE

    root = Path(args.run_dir)
    if not root.is_dir():
        raise ValueError(f"{root}: no such folder")
    folders = [root] if (root / TIMESERIES_FILE).is_file() else sorted(p.parent for p in root.glob(f"*/{TIMESERIES_FILE}"))
    if not folders:
        raise ValueError(f"{root}: no scenario run here (no {TIMESERIES_FILE} in it or its subfolders)")
    for folder in folders:
        written = export_scenario(folder)
        print(f"{folder}: {', '.join(p.name for p in written.values())}", flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from shoulder_drake.control.settings import SCAPULA_TRACKINGS
    from shoulder_drake.motion.trc import GAP_POLICIES

    parser = argparse.ArgumentParser(prog="shoulder-drake", description="Musculoskeletal shoulder simulator (Drake).")
    sub = parser.add_subparsers(dest="command", required=True)

    def scenario_options(p):
        p.add_argument("--resolution", default=None,
                       help="membrane mesh: 'default', 'test' or NxM (nodes across x along)")
        p.add_argument("--peak-flexion-deg", dest="peak_flexion_deg", type=float, default=None,
                       help="peak of the synthetic flexion (deg, default 150)")
        p.add_argument("--start-flexion-deg", dest="start_flexion_deg", type=float, default=None,
                       help="elevation the synthetic flexion starts and holds at (deg; default: the reference "
                            "model's pose, 17.5; 8.3 = a relaxed arm, FLX01's first frame)")
        p.add_argument("--raise-duration", dest="raise_duration_s", type=float, default=None,
                       help="duration of the synthetic raise (s, default 2.5)")
        p.add_argument("--hold-before", dest="hold_before_s", type=float, default=None,
                       help="time at rest before the raise (s, default 0.2)")
        p.add_argument("--muscles", default=None,
                       help="muscle data file in place of sdf/muscles.toml (same format; e.g. a sensitivity study)")
        p.add_argument("--scapula-tracking", dest="scapula_tracking", choices=SCAPULA_TRACKINGS, default=None,
                       help="'qp' (default): the QP tracks the scapular landmarks; 'springs': springs on the plant "
                            "pull them to their targets, the muscles free to move the scapula away")
        p.add_argument("--gh-stability", dest="gh_stability", action="store_true", default=None,
                       help="the controller keeps the GH reaction inside the glenoid (its stability cone)")

    st = sub.add_parser("study", help="run the study's scenarios and write tables, figures and the report")
    st.add_argument("--out", required=True, help="output folder")
    st.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    st.add_argument("--scenarios", default=None, help="comma-separated study scenario names (default: all 8)")
    st.add_argument("--scenario-file", default=None, help="TOML file of scenarios (instead of the study's)")
    st.add_argument("--no-validate", action="store_true", help="skip the validation report")
    st.add_argument("--replay", action="store_true", help="then write each scenario's replay.html")
    scenario_options(st)
    st.set_defaults(func=study)

    rn = sub.add_parser("run", help="run one scenario")
    rn.add_argument("name", help="scenario name (a study name, or one in --scenario-file)")
    rn.add_argument("--out", required=True, help="output folder")
    rn.add_argument("--motion", default=None,
                    help="motion-capture .trc or .c3d file to track instead of the synthetic flexion "
                         "(C3D: pip install 'shoulder-drake[c3d]')")
    rn.add_argument("--motion-gaps", dest="motion_gaps", choices=GAP_POLICIES, default="raise",
                    help="missing marker values in --motion: an error (default), interpolate interior gaps, keep")
    rn.add_argument("--scenario-file", default=None, help="TOML file of scenarios")
    rn.add_argument("--replay", action="store_true", help="then write the scenario's replay.html")
    scenario_options(rn)
    rn.set_defaults(func=run)

    va = sub.add_parser("validate", help="validate the intact model against in-vivo data")
    where = va.add_mutually_exclusive_group()
    where.add_argument("--study", default=None, metavar="DIR",
                       help="an existing study folder with an intact run (DIR/intact/timeseries.csv) to validate; "
                            "nothing is run, a folder without one is an error")
    where.add_argument("--out", default="validation", metavar="DIR",
                       help="folder to run the intact scenario into (if it has no intact run yet) and validate "
                            "(default: validation)")
    scenario_options(va)
    va.set_defaults(func=validate)

    sw = sub.add_parser("sweep", help="run an implant design sweep (many scenarios from one file), resumable")
    sw.add_argument("--config", required=True, help="the sweep file (TOML: [base], [grid], [[cases]])")
    sw.add_argument("--out", required=True, help="the sweep folder (started again: runs only the missing or failed cases)")
    sw.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    engine = sw.add_mutually_exclusive_group()
    engine.add_argument("--dask", default=None, metavar="SCHEDULER_ADDRESS",
                        help="run the cases on a Dask distributed cluster (pip install 'shoulder-drake[dask]')")
    engine.add_argument("--dask-local", dest="dask_local", type=int, default=None, metavar="N",
                        help="run them on a local Dask cluster of N worker processes")
    sw.add_argument("--no-resume", action="store_true", help="run every case again")
    sw.add_argument("--case-index", dest="case_index", type=int, default=None, metavar="K",
                    help="run only case K (1-based; a job array's task), write nothing else")
    sw.set_defaults(func=sweep)

    rp = sub.add_parser("replay", help="write each scenario's replay.html (open offline in a browser) from its "
                                       "recorded replay.npz")
    rp.add_argument("run_dir", help="a study folder or one scenario folder")
    rp.set_defaults(func=replay)

    ex = sub.add_parser("export", help="write a run's OpenSim files again (kinematics.mot, activations.sto, "
                                       "joint_reaction.sto) from its timeseries.csv and landmarks.trc")
    ex.add_argument("run_dir", help="a study folder or one scenario folder")
    ex.set_defaults(func=export)

    info = sub.add_parser("model-info", help="print the model: bodies, masses, joints, landmarks")
    info.add_argument("--reverse", action="store_true", help="with the reverse implant")
    info.add_argument("--mesh-dir", default=None, help="folder of bone meshes (.obj) to load")
    info.set_defaults(func=model_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"shoulder-drake: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
