"""Every table and figure of a study folder in one call.

Writes (atomically) into the study folder: ``rom.csv``, ``jrf_difference.csv`` (needs ``intact``) and
``figures/joint_loads_tears.png`` (the native-joint scenarios), ``figures/joint_loads_reverse.png`` (the
reverse-implant ones; each only if there is one), ``figures/scapular_upward_rotation.png``,
``figures/rom.png``. A table or figure that this study does not make is removed, so none from an earlier
report into the same folder stays.

>>> import tempfile, pathlib
>>> from shoulder_drake.analysis.report import make_report
>>> from shoulder_drake.analysis.synthetic import write_synthetic_study
>>> tmp = tempfile.TemporaryDirectory()
>>> study_dir = pathlib.Path(tmp.name) / "study"
>>> _ = write_synthetic_study(study_dir, scenarios=("intact", "ssp+rev"))
>>> sorted(make_report(study_dir))
['joint_loads_reverse', 'joint_loads_tears', 'jrf_difference', 'rom', 'rom_figure', 'scapular_upward_rotation']
>>> tmp.cleanup()
"""

from __future__ import annotations

import os
from pathlib import Path

from shoulder_drake.analysis.figures import (
    native_scenarios,
    plot_reverse,
    plot_rom,
    plot_scapula_springs,
    plot_scapular_rotation,
    plot_tears,
    reverse_scenarios,
    sprung_scenarios,
)
from shoulder_drake.analysis.rom import DEFAULT_TOLERANCE_DEG
from shoulder_drake.analysis.study_io import load_study
from shoulder_drake.analysis.tables import rom_table, write_tables

__all__ = ["FIGURES_DIR", "FIGURE_FILES", "make_report"]

FIGURES_DIR = "figures"
#: The report's figures (key in :func:`make_report`'s result -> file in ``figures/``).
FIGURE_FILES = {"joint_loads_tears": "joint_loads_tears.png", "joint_loads_reverse": "joint_loads_reverse.png",
                "scapular_upward_rotation": "scapular_upward_rotation.png", "rom_figure": "rom.png",
                "scapula_springs": "scapula_springs.png"}


def make_report(
    study_dir: str | os.PathLike,
    *,
    out_dir: str | os.PathLike | None = None,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
) -> dict[str, Path]:
    """Load a study folder and write all its tables and figures.

    Args:
        study_dir: the study folder (``DIR/<scenario>/timeseries.csv``, optional ``DIR/summary.json``).
        out_dir: where to write (default: the study folder); figures go to ``out_dir/figures``.
        tolerance_deg: ROM tolerance, degrees (see ``rom``).

    Returns:
        name → path of every file written: ``rom``, ``jrf_difference`` (if ``intact`` is present),
        ``joint_loads_tears`` / ``joint_loads_reverse`` (if any of their scenarios is present),
        ``scapular_upward_rotation``, ``rom_figure``, ``scapula_springs`` (if a scenario tracked the scapula
        by springs).
    """
    study = load_study(study_dir)
    out = Path(out_dir) if out_dir is not None else study.directory
    figures = out / FIGURES_DIR
    written = write_tables(study, out, tolerance_deg=tolerance_deg)
    if native_scenarios(study):
        written["joint_loads_tears"] = plot_tears(study, figures / FIGURE_FILES["joint_loads_tears"])
    if reverse_scenarios(study):
        written["joint_loads_reverse"] = plot_reverse(study, figures / FIGURE_FILES["joint_loads_reverse"])
    written["scapular_upward_rotation"] = plot_scapular_rotation(
        study, figures / FIGURE_FILES["scapular_upward_rotation"])
    if sprung_scenarios(study):
        written["scapula_springs"] = plot_scapula_springs(study, figures / FIGURE_FILES["scapula_springs"])
    written["rom_figure"] = plot_rom(rom_table(study, tolerance_deg=tolerance_deg), figures / FIGURE_FILES["rom_figure"])
    for key, name in FIGURE_FILES.items():  # a figure of an earlier report into this folder must not stay
        if key not in written:
            (figures / name).unlink(missing_ok=True)
    return written
