"""Benchmark of the whole study: wall time, real-time factor and time per step per scenario, QP solve times,
peak memory per worker.

    python benchmarks/bench_study.py --out /tmp/bench-study          # runs the default study, then reports
    python benchmarks/bench_study.py --study results                  # reports on an existing study folder
    python benchmarks/bench_study.py --out /tmp/b --resolution test   # the coarse test meshes

The numbers come from the study's own records: ``summary.json`` (wall time per scenario and in all,
simulated time, peak RSS of the worker) and each ``timeseries.csv`` (the QP solve time of every logged
sample, column ``qp_solve_time_ms``). Time per step = scenario wall time / (simulated time / plant step);
it includes building the scenario's diagram and settling its membranes under the controller's activations
(listed apart too: ``build_s``, ``settle_s``, ``simulate_s``, ``write_s``, and ``sim_ms_per_step`` of the
simulation alone), not the set-up its scenario group shares (meshing, the motion's IK, the passive membranes at the first
posture: :mod:`shoulder_drake.study.preparation`), which is listed apart (``setup_s``, once per group).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd


def report(study: Path) -> str:
    summary = json.loads((study / "summary.json").read_text())
    rows = []
    for name, s in summary["scenarios"].items():
        steps = s.get("simulated_s", 0.0) / s.get("settings", {}).get("time_step_s", 1e-3)
        qp = np.array([])
        ts = study / name / "timeseries.csv"
        if ts.is_file():
            col = pd.read_csv(ts, usecols=lambda c: c == "qp_solve_time_ms")
            qp = col["qp_solve_time_ms"].to_numpy() if "qp_solve_time_ms" in col else qp
        rows.append({
            "scenario": name,
            "status": s["status"],
            "simulated_s": s.get("simulated_s", float("nan")),
            "wall_s": s["wall_time_s"],
            "setup_s": s.get("preparation_wall_time_s", float("nan")),
            "real_time_factor": s.get("real_time_factor", float("nan")),
            "ms_per_step": 1e3 * s["wall_time_s"] / steps if steps else float("nan"),
            # the scenario's own parts (runner.run_scenario): diagram, settle under control, simulation, writing
            **{f"{k}": v for k, v in s.get("phase_wall_s", {}).items()},
            "sim_ms_per_step": (1e3 * s["phase_wall_s"]["simulate_s"] / steps
                                if steps and "phase_wall_s" in s else float("nan")),
            "qp_median_ms": float(np.median(qp)) if len(qp) else float("nan"),
            "qp_p95_ms": float(np.percentile(qp, 95)) if len(qp) else float("nan"),
            "peak_rss_mib": s.get("peak_rss_mib", float("nan")),
            "nodes": s.get("nodes"),
            "elements": s.get("elements"),
        })
    table = pd.DataFrame(rows)
    lines = [f"study {study}: {len(rows)} scenarios, {summary['workers']} worker(s), "
             f"whole study {summary['wall_time_s']:.1f} s wall ({summary['wall_time_s'] / 60:.2f} min); "
             f"machine: {summary['versions'].get('platform')}, {summary['versions'].get('cpu_count')} CPUs",
             table.to_string(index=False, float_format=lambda x: f"{x:.3g}")]
    for p in summary.get("preparations", []):
        what = f"{p['wall_time_s']:.1f} s" if p.get("error") is None else f"FAILED: {p['error']}"
        lines.append(f"shared set-up of {', '.join(p['scenarios'])}: {what}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--study", type=Path, help="report on this existing study folder")
    group.add_argument("--out", type=Path, help="run the default study into this folder, then report")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--resolution", default="default", help="mesh resolution: default, test or NxM")
    args = ap.parse_args(argv)
    study = args.study
    if args.out is not None:
        from shoulder_drake.study.scenario import parse_resolution, study_scenarios
        from shoulder_drake.study.runner import run_study

        run_study(study_scenarios(resolution=parse_resolution(args.resolution)), args.out, workers=args.workers)
        study = args.out
    print(report(study))
    return 0


if __name__ == "__main__":
    sys.exit(main())
