"""``report.html``: a study on one page that a researcher can send to a colleague.

One self-contained file (the figures embedded as PNG): the validation's verdict, the ROM and mean |JRF|
difference tables, each scenario's status, every figure of ``figures/``, and links to the scenarios'
replays (``<scenario>/replay.html``, separate files beside it) where they were made. Written by the study
after its tables, figures and validation (:func:`shoulder_drake.study.runner.run_study`) and again by
``shoulder-drake replay`` (the links).

>>> import tempfile, pathlib
>>> from shoulder_drake.analysis.report import make_report
>>> from shoulder_drake.analysis.synthetic import write_synthetic_study
>>> d = pathlib.Path(tempfile.mkdtemp()) / "study"
>>> _ = write_synthetic_study(d, scenarios=("intact", "ssp"))
>>> _ = make_report(d)
>>> page = write_report_html(d).read_text()
>>> "Range of motion" in page and "data:image/png;base64," in page
True
"""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

import pandas as pd

from shoulder_drake.analysis.study_io import write_text_atomic

REPORT_HTML = "report.html"

_STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1000px; margin: 2em auto;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; } th { background: #f3f3f3; }
td:first-child, th:first-child, td.text { text-align: left; }
.verdict { font-weight: bold; padding: 0.4em 0.8em; display: inline-block; border-radius: 4px; }
.fail { background: #fde2e1; color: #8a1c14; } .pass { background: #e0f4e2; color: #1c5e22; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.5em 0; } .small { color: #666; font-size: 0.85em; }
"""


def _table(path: Path, value_format: str = "{:.1f}") -> str:
    if not path.is_file():
        return "<p class='small'>(not written)</p>"
    frame = pd.read_csv(path)
    for column in frame.columns:  # numbers formatted, missing values blank
        if pd.api.types.is_float_dtype(frame[column]):
            frame[column] = [("" if pd.isna(v) else value_format.format(v)) for v in frame[column]]
        else:
            frame[column] = frame[column].astype(object).where(frame[column].notna(), "")
    return frame.to_html(index=False, border=0, escape=True)


def _verdict(folder: Path) -> str:
    md = folder / "validation.md"
    if not md.is_file():
        return "<p>No validation (no intact run, or <code>--no-validate</code>).</p>"
    line = next((ln for ln in md.read_text().splitlines() if ln.startswith("validation of")), "")
    css = "pass" if " PASSED" in line and "NOT PASSED" not in line else "fail"
    return (f"<p><span class='verdict {css}'>{html.escape(line, quote=False)}</span></p>"
            f"<p class='small'>The checks, their references and what they compare: "
            f"<a href='validation.md'>validation.md</a>.</p>")


def _scenarios(summary: dict, folder: Path) -> str:
    rows = []
    for name, s in summary.get("scenarios", {}).items():
        replay = folder / name / "replay.html"
        link = (f"<a href='{html.escape(name)}/replay.html'>replay</a> ({replay.stat().st_size / 1e6:.1f} MB)"
                if replay.is_file() else "<span class='small'>(shoulder-drake replay DIR)</span>")
        status = s.get("status", "")
        why = s.get("stopped") or s.get("error") or ""
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(status)}</td>"
                    f"<td>{s.get('simulated_s', float('nan')):.2f}</td><td>{s.get('wall_time_s', float('nan')):.0f}</td>"
                    f"<td style='text-align:left'>{html.escape(str(why).splitlines()[0] if why else '')}</td>"
                    f"<td>{link}</td></tr>")
    return ("<table><tr><th>scenario</th><th>status</th><th>simulated (s)</th><th>wall (s)</th>"
            "<th>stopped</th><th>replay</th></tr>" + "".join(rows) + "</table>")


def write_report_html(study_dir: str | os.PathLike) -> Path:
    """Write ``study_dir/report.html`` from the study folder's files; returns its path."""
    folder = Path(study_dir)
    summary = json.loads((folder / "summary.json").read_text()) if (folder / "summary.json").is_file() else {}
    versions = summary.get("versions", {})
    meta = ", ".join(f"{k} {v}" for k, v in versions.items() if v)
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>shoulder-drake study {html.escape(folder.name)}"
             f"</title><style>{_STYLE}</style></head><body>",
             f"<h1>shoulder-drake study: {html.escape(folder.name)}</h1>",
             f"<p class='small'>{html.escape(summary.get('created_utc', ''))}"
             f"{' · commit ' + html.escape(str(summary['code_commit'])) if summary.get('code_commit') else ''}"
             f"{' · ' + html.escape(meta) if meta else ''}. Predictions of the model, whatever they are; "
             "nothing was adjusted to any result.</p>",
             "<h2>Validation of the intact model</h2>", _verdict(folder),
             "<h2>Range of motion (°)</h2>", _table(folder / "rom.csv"),
             "<h2>Mean |JRF| difference from intact (%)</h2>", _table(folder / "jrf_difference.csv"),
             "<h2>Scenarios</h2>", _scenarios(summary, folder), "<h2>Figures</h2>"]
    from shoulder_drake.analysis.report import FIGURE_FILES

    order = {name: k for k, name in enumerate(FIGURE_FILES.values())}
    for png in sorted((folder / "figures").glob("*.png"), key=lambda p: (order.get(p.name, len(order)), p.name)):
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        parts.append(f"<p class='small'>{html.escape(png.name)}</p><img alt='{html.escape(png.stem)}' "
                     f"src='data:image/png;base64,{data}'>")
    parts.append("</body></html>\n")
    return write_text_atomic("\n".join(parts), folder / REPORT_HTML)
