"""report.html (issue 20, item 6): one self-contained page per study with the verdict, tables, figures and
links to the replays that exist."""

from __future__ import annotations

import json

from shoulder_drake.analysis.report import make_report
from shoulder_drake.analysis.report_html import write_report_html
from shoulder_drake.analysis.synthetic import write_synthetic_study


def test_the_page_holds_the_study(tmp_path):
    d = tmp_path / "study"
    write_synthetic_study(d, scenarios=("intact", "ssp", "intact+rev"))
    make_report(d)
    (d / "summary.json").write_text(json.dumps({
        "created_utc": "2026-12-22T07:00:00Z", "versions": {"drake": "1.51.1"},
        "scenarios": {"intact": {"status": "ok", "simulated_s": 2.2, "wall_time_s": 44.0, "stopped": "tracking lost"},
                      "ssp": {"status": "failed", "simulated_s": 0.5, "wall_time_s": 9.0, "error": "boom\ntrace"}}}))
    (d / "validation.md").write_text("# Validation\n\nvalidation of 'intact': NOT PASSED (2 pass, 3 fail)\n")
    (d / "intact" / "replay.html").write_text("<html></html>")
    page = write_report_html(d).read_text()
    assert "validation of 'intact': NOT PASSED (2 pass, 3 fail)" in page and "verdict fail" in page
    assert page.count("data:image/png;base64,") == len(list((d / "figures").glob("*.png"))) >= 3
    assert "<a href='intact/replay.html'>replay</a>" in page  # made: linked
    assert "ssp/replay.html" not in page  # not made: no dead link
    assert "boom" in page and "trace" not in page and "drake 1.51.1" in page
    assert "Range of motion" in page and "intact+rev" in page
