"""The study's figures (PNG, headless): joint loads with unstable ranges, scapular rotation, ROM.

All figures are drawn on ``matplotlib.figure.Figure`` with the Agg canvas, never through ``pyplot``, so they
need no screen and leave the global backend alone (a notebook's inline backend keeps working). Curves are
against the achieved humerothoracic flexion over the raising phase (``tables.flexion_curve``). Unstable
ranges — where the JRF ray-cast falls outside the glenoid outline (``skeleton.glenoid.ray_cast_on_glenoid``) —
are drawn as bars under the curves, one row per scenario in the scenario's colour. A failed scenario's
partial log is labelled "(failed, partial)". Each function takes loaded data and a path, writes a PNG
atomically and returns the path.

>>> import tempfile, pathlib
>>> from shoulder_drake.analysis.study_io import load_study
>>> from shoulder_drake.analysis.synthetic import write_synthetic_study
>>> from shoulder_drake.analysis.figures import plot_tears, unstable_ranges
>>> unstable_ranges([0.0, 1.0, 2.0, 3.0, 4.0], [True, False, False, True, True])
[(0.5, 2.5)]
>>> tmp = tempfile.TemporaryDirectory()
>>> study_dir = pathlib.Path(tmp.name) / "study"
>>> _ = write_synthetic_study(study_dir, scenarios=("intact", "ssp"))
>>> plot_tears(load_study(study_dir), study_dir / "figures" / "joint_loads_tears.png").name
'joint_loads_tears.png'
>>> tmp.cleanup()
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from shoulder_drake.analysis.references import BERGMANN_2011_MAX_FORCE_BW_PCT
from shoulder_drake.analysis.study_io import REVERSE_SUFFIX, Study, write_figure_atomic
from shoulder_drake.analysis.tables import flexion_curve

__all__ = [
    "DPI",
    "native_scenarios",
    "plot_joint_loads",
    "plot_reverse",
    "plot_rom",
    "plot_scapular_rotation",
    "plot_tears",
    "reverse_scenarios",
    "scenario_color",
    "unstable_ranges",
]

DPI = 120
# One colour per tear, shared by the native and +rev figures (matplotlib's tab10).
_TEAR_COLORS = {"intact": "#1f77b4", "ssp": "#ff7f0e", "ssp-ssc": "#2ca02c", "ssp-isp-tmi": "#d62728"}
_EXTRA_COLORS = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
_LOAD_PANELS = (
    ("jrf_N", "|JRF| (N)"),
    ("jcf_N", "JCF, compressive (N)"),
    ("jsf_N", "JSF, shear (N)"),
)


def _base(name: str) -> str:
    return name[: -len(REVERSE_SUFFIX)] if name.endswith(REVERSE_SUFFIX) else name


def scenario_color(name: str, others: Sequence[str] = ()) -> str:
    """Colour of a scenario: fixed per tear (native and +rev alike); custom scenarios by their index in others."""
    base = _base(name)
    if base in _TEAR_COLORS:
        return _TEAR_COLORS[base]
    extra = [n for n in dict.fromkeys(_base(o) for o in others) if n not in _TEAR_COLORS]
    idx = extra.index(base) if base in extra else 0
    return _EXTRA_COLORS[idx % len(_EXTRA_COLORS)]


def _label(study: Study, name: str) -> str:
    return f"{name} (failed, partial)" if study[name].partial else name


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def unstable_ranges(flexion_deg: ArrayLike, stable: ArrayLike) -> list[tuple[float, float]]:
    """Flexion ranges over which consecutive samples are unstable.

    Each sample stands for the flexion interval between the midpoints to its neighbours (the first and last
    samples reach to their own flexion), so stable and unstable ranges tile the curve and a single unstable
    sample still gets a visible width.

    Args:
        flexion_deg: strictly increasing flexion of the samples, degrees (e.g. from ``flexion_curve``).
        stable: stable flag per sample (bool, or 0/1).

    Returns:
        list of (start, end) flexion in degrees, in increasing order.
    """
    x = np.asarray(flexion_deg, dtype=float)
    unstable = ~np.asarray(stable, dtype=bool)
    if x.ndim != 1 or unstable.shape != x.shape:
        raise ValueError(
            f"flexion_deg and stable: expected 1-D arrays of equal length, got {x.shape}, {unstable.shape}"
        )
    if len(x) == 0:
        return []
    mids = 0.5 * (x[1:] + x[:-1])
    lo = np.concatenate(([x[0]], mids))
    hi = np.concatenate((mids, [x[-1]]))
    edges = np.diff(np.concatenate(([0], unstable.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(float(lo[i]), float(hi[j])) for i, j in zip(starts, ends)]


def body_weight_N(timeseries: pd.DataFrame) -> float:
    """The model's body weight [N] a log's |JRF| columns imply (``jrf_N`` over ``jrf_bw_pct`` / 100); NaN
    without loads."""
    ok = (timeseries["jrf_bw_pct"] > 0) & np.isfinite(timeseries["jrf_N"])
    if not ok.any():
        return float("nan")
    return float(np.median(timeseries.loc[ok, "jrf_N"] / timeseries.loc[ok, "jrf_bw_pct"] * 100.0))


def plot_joint_loads(
    study: Study,
    scenarios: Sequence[str],
    path: str | os.PathLike,
    *,
    title: str | None = None,
    envelope: bool = False,
) -> Path:
    """|JRF|, JCF and JSF against flexion for the given scenarios, unstable ranges as bars under the curves
    (each row labelled with its scenario); the |JRF| panel also in %BW (right axis).

    Args:
        study: the loaded study.
        scenarios: names to draw (those absent from the study are skipped; at least one must be present).
        path: PNG to write.
        title: figure title.
        envelope: draw the in-vivo envelope on the |JRF| panel: Bergmann et al. 2011's highest GH force,
            238 %BW (instrumented prostheses; :data:`~shoulder_drake.analysis.references.BERGMANN_2011_MAX_FORCE_BW_PCT`).

    Returns:
        the path written.
    """
    names = study.present(scenarios)
    if not names:
        raise ValueError(f"{study.directory}: none of the scenarios {list(scenarios)} is in the study")
    fig = _new_figure(7.0, 9.0)
    axes = fig.subplots(len(_LOAD_PANELS), 1, sharex=True)
    for ax, (column, ylabel) in zip(axes, _LOAD_PANELS):
        lows, highs = [0.0], [1.0]
        curves = {}
        for name in names:
            x, y = flexion_curve(study[name].timeseries, column)
            curves[name] = (x, y)
            if len(y):
                lows.append(float(np.min(y)))
                highs.append(float(np.max(y)))
            ax.plot(x, y, color=scenario_color(name, study.names), lw=1.6, label=_label(study, name))
        # Bars under the curves: one row per scenario, below the lowest curve value.
        span = max(highs) - min(lows)
        h = 0.04 * span
        top = min(lows) - 0.5 * h
        for k, name in enumerate(names):
            x, stable = flexion_curve(study[name].timeseries, "stable")
            ranges = unstable_ranges(x, stable > 0.5)
            y0 = top - (k + 1) * 1.3 * h
            if ranges:
                ax.broken_barh([(a, max(b - a, 0.2)) for a, b in ranges], (y0, h),
                               facecolors=scenario_color(name, study.names))
                ax.text(ranges[0][0], y0 + 0.5 * h, f" {name} ", color=scenario_color(name, study.names),
                        fontsize=6.5, ha="right", va="center")
        ylim = (top - (len(names) + 0.5) * 1.3 * h, max(highs) + 0.05 * span)
        if column == "jrf_N":
            bw = body_weight_N(study[names[0]].timeseries)
            if envelope and np.isfinite(bw):
                limit = BERGMANN_2011_MAX_FORCE_BW_PCT / 100.0 * bw
                ax.axhline(limit, color="0.25", lw=1.0, ls="--")
                ax.text(ax.get_xlim()[1], limit, f"in vivo, highest (Bergmann 2011): "
                        f"{BERGMANN_2011_MAX_FORCE_BW_PCT:.0f} %BW  ", fontsize=7, ha="right", va="bottom", color="0.25")
                ylim = (ylim[0], max(ylim[1], 1.08 * limit))
            if np.isfinite(bw):
                right = ax.secondary_yaxis("right", functions=(lambda n, bw=bw: 100.0 * n / bw,
                                                               lambda pct, bw=bw: pct * bw / 100.0))
                right.set_ylabel("|JRF| (%BW)")
        # Ticks only over the curves' range: the band below holds the bars, not values.
        ax.set_yticks([t for t in ax.get_yticks() if min(lows) - 1e-9 * span <= t <= ylim[1]])
        ax.set_ylim(*ylim)
        ax.axhline(top, color="0.7", lw=0.6)
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3, alpha=0.6)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("humerothoracic flexion (deg)")
    fig.suptitle(title or "GH joint load against flexion")
    fig.supxlabel("bars under the curves: unstable (JRF ray-cast outside the glenoid outline)", fontsize=8)
    return write_figure_atomic(fig, path)


def native_scenarios(study: Study) -> list[str]:
    """The study's scenarios with the native joint, in report order (the study's tears first, then custom)."""
    return [n for n in study.names if not study[n].reverse]


def reverse_scenarios(study: Study) -> list[str]:
    """The study's scenarios with the reverse implant, in report order."""
    return [n for n in study.names if study[n].reverse]


def plot_tears(study: Study, path: str | os.PathLike) -> Path:
    """Joint loads of the native-joint scenarios (intact, ssp, ssp-ssc, ssp-isp-tmi and any custom tear)
    against flexion, with the in-vivo envelope."""
    return plot_joint_loads(study, native_scenarios(study), path, title="GH joint load, rotator cuff tears",
                            envelope=True)


def plot_reverse(study: Study, path: str | os.PathLike) -> Path:
    """Joint loads of the reverse-arthroplasty scenarios (the four ``+rev`` and any custom one) against
    flexion."""
    return plot_joint_loads(study, reverse_scenarios(study), path, title="GH joint load, reverse shoulder arthroplasty")


def plot_scapular_rotation(
    study: Study, path: str | os.PathLike, *, scenarios: Sequence[str] | None = None
) -> Path:
    """Scapular upward rotation (ISB) against flexion; ``+rev`` dashed. Default: every scenario present."""
    names = study.present(scenarios) if scenarios is not None else study.names
    if not names:
        raise ValueError(f"{study.directory}: none of the scenarios {list(scenarios or [])} is in the study")
    return _plot_against_flexion(study, names, "scapula_upward_rotation_deg", path, "scapular upward rotation (deg)",
                                 "Scapular upward rotation (ISB) against flexion")


def _plot_against_flexion(study: Study, names: Sequence[str], column: str, path: str | os.PathLike, ylabel: str,
                          title: str) -> Path:
    """One logged column against flexion (:func:`flexion_curve`), one line per scenario, ``+rev`` dashed."""
    fig = _new_figure(7.0, 4.5)
    ax = fig.subplots()
    for name in names:
        x, y = flexion_curve(study[name].timeseries, column)
        ax.plot(x, y, color=scenario_color(name, study.names), lw=1.5,
                ls="--" if study[name].reverse else "-", label=_label(study, name))
    ax.set_xlabel("humerothoracic flexion (deg)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, lw=0.3, alpha=0.6)
    ax.legend(fontsize=8, ncols=2)
    return write_figure_atomic(fig, path)


#: The column of the scapula's tracking springs' total force (``scapula_tracking = "springs"``).
SPRINGS_COLUMN = "scapula_springs_N"


def sprung_scenarios(study: Study) -> list[str]:
    """The scenarios whose scapula was tracked by springs (their logs have the springs' force)."""
    return [n for n in study.names if SPRINGS_COLUMN in study[n].timeseries.columns]


def plot_scapula_springs(study: Study, path: str | os.PathLike) -> Path:
    """The tracking springs' total force on the scapula against flexion, per sprung scenario (a non-muscle
    load on the scapula: what the muscles did not do to follow the scapular targets); ``+rev`` dashed."""
    names = sprung_scenarios(study)
    if not names:
        raise ValueError(f"{study.directory}: no scenario has the column '{SPRINGS_COLUMN}' "
                         "(scapula_tracking = \"springs\")")
    return _plot_against_flexion(study, names, SPRINGS_COLUMN, path, "springs' total force on the scapula (N)",
                                 "Scapular tracking springs: non-muscle load on the scapula")


def plot_rom(rom: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Bar chart of the ROM per tear, native and ``+rev`` side by side.

    Args:
        rom: the ROM table (``tables.rom_table``: columns ``scenario, reverse, rom_deg``, degrees).
        path: PNG to write.

    Returns:
        the path written.
    """
    for col in ("scenario", "reverse", "rom_deg"):
        if col not in rom.columns:
            raise ValueError(f"ROM table: missing column '{col}'")
    if rom.empty:
        raise ValueError("ROM table: no rows")
    bases = list(dict.fromkeys(_base(s) for s in rom["scenario"]))
    by_name = dict(zip(rom["scenario"], rom["rom_deg"].astype(float)))
    fig = _new_figure(7.0, 4.5)
    ax = fig.subplots()
    width = 0.38
    x = np.arange(len(bases))
    bar_sets = ((-width / 2, "", None, "native"), (width / 2, REVERSE_SUFFIX, "//", "+rev"))
    for offset, suffix, hatch, label in bar_sets:
        vals = np.array([by_name.get(b + suffix, np.nan) for b in bases])
        present = np.array([(b + suffix) in by_name for b in bases])
        if not present.any():
            continue
        colors = [scenario_color(b, bases) for b in bases]
        ax.bar(x[present] + offset, np.nan_to_num(vals[present]), width, color=np.array(colors)[present],
               hatch=hatch, edgecolor="black", lw=0.6, label=label)
        for xi, v in zip(x[present] + offset, vals[present]):
            ax.text(xi, (v if np.isfinite(v) else 0.0) + 1.0, f"{v:.0f}°" if np.isfinite(v) else "n/a",
                    ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, bases)
    ax.set_ylabel("range of motion (deg)")
    ax.set_title("Range of motion in flexion")
    finite = rom["rom_deg"].astype(float)
    ax.set_ylim(0.0, 1.12 * max(float(np.nanmax(finite)) if finite.notna().any() else 0.0, 10.0))
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", lw=0.3, alpha=0.6)
    return write_figure_atomic(fig, path)
