"""An offline HTML replay of a scenario, from its recorded ``replay.npz`` (:mod:`shoulder_drake.study.recording`).

``shoulder-drake replay RUN_DIR`` (or ``study``/``run --replay``) writes ``<scenario>/replay.html``: one
self-contained file (Drake's Meshcat ``StaticHtml``, three.js embedded) that opens in any browser, offline.
It shows the bones (the model's shapes, or the bone meshes where the scenario has a mesh folder), the
membranes coloured by activation (blue 0 → red 1), the glenoid outline, the GH reaction on the glenoid as
an arrow at the head centre (green where it points inside the outline, red outside; length 10 cm per kN),
the target landmarks (small yellow spheres), and Meshcat's animation controls (play, pause, the time
slider, in the panel's "Animations" folder).

Drake 1.51's recordings animate transforms and properties, not changing meshes (Drake issue 23206): the
membranes are one triangle mesh per recorded frame (20 frames/s; at most :data:`MAX_MEMBRANE_FRAMES`, so
a long trial shows every n-th), each visible until the next one (its ``visible`` property animated). A
default-study scenario (9 × 17, 2.7 s) makes a file of ~12 MB. The file opens at ``#t=SECONDS`` paused
at that time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from shoulder_drake.analysis.study_io import write_text_atomic
from shoulder_drake.study.recording import REPLAY_DATA_FILE, ReplayData

REPLAY_FILE = "replay.html"
#: Frames per second of the recording (:data:`shoulder_drake.study.runner.CHECK_PERIOD` = 50 ms).
FRAMES_PER_SECOND = 20.0
#: Arrow length per newton of GH reaction (m/N): 10 cm per kN.
ARROW_M_PER_N = 1e-4
#: At most this many membrane meshes (one per shown frame; ~130 kB each at the default mesh): a longer run
#: shows the membranes of every second, third, ... frame, each until the next (the bones move at every frame).
MAX_MEMBRANE_FRAMES = 80

#: Opens the replay paused at the time given as ``#t=SECONDS`` in the address (for screenshots and links).
_SEEK_SCRIPT = """
<script>
(function () {
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  if (!m) { return; }
  var t = parseFloat(m[1]);
  var tries = 0;
  var timer = setInterval(function () {
    var a = (typeof viewer !== "undefined") ? viewer.animator : null;
    if ((a && a.actions.length) || ++tries > 400) {
      clearInterval(timer);
      if (a && a.actions.length) {
        a.pause(); a.seek(t); a.display_progress(t); viewer.set_dirty();
        document.title = "replay t=" + t;
      }
    }
  }, 25);
})();
</script>
"""


def activation_colours(activation: np.ndarray) -> np.ndarray:
    """(..., 3) RGB in [0, 1] for activations in [0, 1]: blue (0) through violet to red (1)."""
    a = np.clip(np.asarray(activation, dtype=float), 0.0, 1.0)[..., None]
    return (1.0 - a) * np.array([0.15, 0.35, 0.95]) + a * np.array([0.95, 0.1, 0.1])


def _arrow_pose(p_W: np.ndarray, f_W: np.ndarray):
    """The pose of a z-axis cylinder from ``p_W`` along ``f_W`` (its centre halfway), and its length."""
    from pydrake.math import RigidTransform, RotationMatrix

    length = float(np.linalg.norm(f_W)) * ARROW_M_PER_N
    z = f_W / np.linalg.norm(f_W) if np.linalg.norm(f_W) > 0 else np.array([0.0, 0.0, 1.0])
    return RigidTransform(RotationMatrix.MakeFromOneVector(z, 2), p_W + 0.5 * length * z), max(length, 1e-6)


def _stage(meshcat, model, plant_context, data) -> None:
    """Meshcat's world is z-up, the model's ISB frame y-up: the scene is turned so the thorax stands, the
    grid and axes hidden, and the camera put in front of and lateral to the shoulder."""
    from pydrake.math import RigidTransform, RollPitchYaw

    R = RollPitchYaw(np.pi / 2, 0.0, 0.0)  # ISB y (superior) -> Meshcat z; ISB z (lateral) -> -y
    meshcat.SetTransform("/drake", RigidTransform(R, np.zeros(3)))
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    model.plant.SetPositions(plant_context, data.q[0])
    p_W = model.glenoid_frame.CalcPoseInWorld(plant_context).translation() + np.array([0.0, -0.12, 0.0])
    target = R.ToRotationMatrix().multiply(p_W)
    meshcat.SetCameraPose(target + np.array([0.42, -0.5, 0.1]), target)


def make_replay(folder: str | os.PathLike, *, meshcat=None) -> Path:
    """Write ``folder/replay.html`` from ``folder/replay.npz``; returns its path.

    Args:
        folder: a scenario folder of a run.
        meshcat: a Drake ``Meshcat`` to use (default: a new one, on a free local port; only its recording
            and scene are used, nothing needs to connect).
    """
    from pydrake.geometry import Cylinder, Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role, Sphere
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import DiagramBuilder

    from shoulder_drake.skeleton.model import build_model

    folder = Path(folder)
    data = ReplayData.load(folder / REPLAY_DATA_FILE)
    scenario = data.scenario
    meshcat = meshcat or Meshcat()
    meshcat.Delete()
    meshcat.DeleteRecording()
    builder = DiagramBuilder()
    model = build_model(builder, scenario, time_step=scenario.time_step_s, mesh_dir=scenario.mesh_dir)
    params = MeshcatVisualizerParams()
    params.role = Role.kIllustration
    params.prefix = "bones"
    visualizer = MeshcatVisualizer.AddToBuilder(builder, model.scene_graph, meshcat, params)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = model.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    visualizer_context = visualizer.GetMyContextFromRoot(context)

    meshcat.StartRecording(frames_per_second=FRAMES_PER_SECOND, set_visualizations_while_recording=False)
    animation = meshcat.get_mutable_recording()
    frames = np.rint(np.asarray(data.time) * FRAMES_PER_SECOND).astype(int)
    faces = np.asarray(data.tris, dtype=np.int64).T
    outline = np.asarray(data.glenoid_outline)
    ring = np.column_stack([np.zeros(len(outline)), outline])
    meshcat.SetLine("glenoid/outline", np.vstack([ring, ring[:1]]).T, 3.0, Rgba(1.0, 0.85, 0.1, 1.0))
    meshcat.SetObject("jrf/inside", Cylinder(0.005, 1.0), Rgba(0.1, 0.75, 0.2, 1.0))
    meshcat.SetObject("jrf/outside", Cylinder(0.005, 1.0), Rgba(0.9, 0.1, 0.1, 1.0))
    for name in data.target_names:
        meshcat.SetObject(f"targets/{name}", Sphere(0.004), Rgba(1.0, 0.9, 0.0, 0.8))
    stride = max(1, -(-len(frames) // MAX_MEMBRANE_FRAMES))
    shown = list(range(0, len(frames), stride))
    for i, k in enumerate(shown):  # the membranes of frame k: visible until the next shown frame
        path = f"membranes/f{k:04d}"
        colours = activation_colours(data.activations[k][data.node_segment]).T
        meshcat.SetTriangleColorMesh(path, data.nodes[k].astype(float).T, faces, colours)
        if frames[k] > 0:
            animation.SetProperty(0, path, "visible", False)
        animation.SetProperty(int(frames[k]), path, "visible", True)
        if i + 1 < len(shown):
            animation.SetProperty(int(frames[shown[i + 1]]), path, "visible", False)
    for k, (frame, t) in enumerate(zip(frames, data.time)):
        context.SetTime(float(t))
        plant.SetPositions(plant_context, data.q[k])
        visualizer.ForcedPublish(visualizer_context)  # the bones' poses into the recording at this time
        X_WG = model.glenoid_frame.CalcPoseInWorld(plant_context)
        animation.SetTransform(int(frame), "glenoid", X_WG)
        f_W = X_WG.rotation().multiply(data.jrf_G[k])
        X_arrow, length = _arrow_pose(X_WG.multiply(data.p_GoH_G[k]), f_W)
        for which, show in (("inside", bool(data.stable[k])), ("outside", not bool(data.stable[k]))):
            animation.SetTransform(int(frame), f"jrf/{which}", X_arrow)
            animation.SetProperty(int(frame), f"jrf/{which}", "scale", [1.0, 1.0, length])
            animation.SetProperty(int(frame), f"jrf/{which}", "visible", show)
        for j, name in enumerate(data.target_names):
            animation.SetTransform(int(frame), f"targets/{name}", RigidTransform(data.targets[k, j]))
    meshcat.StopRecording()
    meshcat.PublishRecording()
    _stage(meshcat, model, plant_context, data)
    html = meshcat.StaticHtml()
    html = html.replace("</body>", _SEEK_SCRIPT + "</body>", 1)
    return write_text_atomic(html, folder / REPLAY_FILE)


def make_replays(run_dir: str | os.PathLike) -> dict[str, Path]:
    """A replay for every scenario folder of ``run_dir`` (or ``run_dir`` itself) that has ``replay.npz``;
    returns scenario -> path.

    Raises:
        FileNotFoundError: no recorded scenario in ``run_dir`` (named).
    """
    from pydrake.geometry import Meshcat

    root = Path(run_dir)
    folders = [root] if (root / REPLAY_DATA_FILE).is_file() else sorted(p.parent for p in root.glob(f"*/{REPLAY_DATA_FILE}"))
    if not folders:
        raise FileNotFoundError(f"{root}: no {REPLAY_DATA_FILE} here or in its scenario folders (run the scenarios first)")
    meshcat = Meshcat()
    return {folder.name: make_replay(folder, meshcat=meshcat) for folder in folders}
