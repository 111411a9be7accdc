"""Compare logged runs of one scenario, e.g. a mesh-convergence study (README, "mesh convergence").

Prints, per run: the ROM, the unstable flexion ranges, the largest summed activation in the first 0.1 s;
the raising phase's |JRF| (%BW) binned by flexion (5° bins); and each run's mean and largest |JRF|
difference from the LAST run given (the reference, e.g. the finest mesh) below and above 90°.
(:mod:`shoulder_drake.analysis.convergence`.)

Usage::

    python tools/compare_runs.py 6x6=DIR1/intact 9x17=DIR2/intact 17x33=DIR3/intact

each DIR a scenario folder holding ``timeseries.csv`` (``shoulder-drake run`` / ``study`` output).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shoulder_drake.analysis.convergence import jrf_by_flexion, jrf_differences, run_summary  # noqa: E402
from shoulder_drake.analysis.study_io import load_timeseries  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+",
                        help="LABEL=FOLDER (a scenario folder with timeseries.csv); the last is the reference")
    args = parser.parse_args(argv)
    runs = {}
    for item in args.runs:
        label, sep, folder = item.partition("=")
        if not sep:
            parser.error(f"{item!r}: expected LABEL=FOLDER")
        runs[label] = load_timeseries(Path(folder) / "timeseries.csv", allow_nan=True)
    pd.set_option("display.width", 200)
    print(run_summary(runs).round(2).to_string())
    table = jrf_by_flexion(runs)
    print("\n|JRF| (%BW) by flexion (deg), tracked raise:")
    print(table.round(0).to_string())
    if len(runs) > 1:
        print(f"\n|JRF| difference from {list(runs)[-1]} (%BW):")
        print(jrf_differences(table, reference=list(runs)[-1]).round(0).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
