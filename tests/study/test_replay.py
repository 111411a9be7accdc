"""The HTML replay (issue 20, items 1-2): recorded during the run, made afterwards without a simulation, and
drawn by a real browser (headless Chromium) where one can start."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from shoulder_drake.study.recording import REPLAY_DATA_FILE, ReplayData
from shoulder_drake.study.replay import REPLAY_FILE, activation_colours, make_replay


@pytest.fixture
def run_folder(short_intact_run):
    return short_intact_run


def test_the_run_records_what_the_replay_needs(run_folder):
    data = ReplayData.load(run_folder / REPLAY_DATA_FILE)
    n = len(data.time)
    assert n >= 9 and np.allclose(np.diff(data.time), 0.05)  # 20 frames/s
    assert data.nodes.shape[0] == n and data.nodes.dtype == np.float32
    assert data.q.shape[0] == n and data.activations.shape == (n, len(data.segments))
    assert data.node_segment.max() == len(data.segments) - 1 and data.tris.shape[1] == 3
    assert data.scenario.name == "intact" and data.targets.shape == (n, len(data.target_names), 3)
    with pytest.raises(FileNotFoundError, match="no replay data"):
        ReplayData.load(run_folder / "missing.npz")


def test_activation_colours_run_blue_to_red():
    c = activation_colours(np.array([0.0, 1.0, 2.0]))
    assert c[0, 2] > c[0, 0] and c[1, 0] > c[1, 2] and np.allclose(c[1], c[2])


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no headless Chromium on this machine (Debian's 'chromium' package; .ci/run installs it)")


def _screenshot(chromium, html, t, out):
    """A headless screenshot of the replay paused at time t (its #t= address)."""
    cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--no-first-run", f"--user-data-dir={out.parent / ('profile-' + out.stem)}",
           "--window-size=900,700", "--virtual-time-budget=20000", f"--screenshot={out}", f"{html.as_uri()}#t={t}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    if not out.is_file():
        pytest.skip(f"headless Chromium could not take a screenshot (exit {proc.returncode}): {proc.stderr[-300:]}")
    import matplotlib.image

    return matplotlib.image.imread(out)[..., :3]


def test_the_replay_is_drawn_and_its_time_moves_the_model(run_folder):
    html = make_replay(run_folder)
    assert html.name == REPLAY_FILE and html.stat().st_size < 25e6
    text = html.read_text()
    data = ReplayData.load(run_folder / REPLAY_DATA_FILE)
    # self-contained: every scene command embedded (one membrane mesh per frame among them), no server
    assert text.count("data:application/octet-binary;base64") > len(data.time)
    chromium = _chromium()
    start = _screenshot(chromium, html, 0.05, run_folder / "start.png")
    end = _screenshot(chromium, html, float(data.time[-1]), run_folder / "end.png")
    # the model is drawn: far from the background colour (the image's corners) in the middle of the view
    background = np.median(np.concatenate([start[:20, :20].reshape(-1, 3), start[-20:, :20].reshape(-1, 3)]), axis=0)
    middle = start[150:550, 250:650]
    drawn = np.abs(middle - background).max(axis=2) > 0.15
    assert drawn.mean() > 0.02, f"only {drawn.mean():.1%} of the middle of the view differs from the background"
    # the time moves it: the arm raised by 40 degrees changes the picture
    changed = np.abs(end - start).max(axis=2) > 0.15
    assert changed.mean() > 0.005, f"the replay at {data.time[-1]:.2f} s looks like at 0.05 s ({changed.mean():.2%})"
