"""What a replay needs, recorded while a scenario runs: ``<scenario>/replay.npz``.

At every divergence check of :func:`~shoulder_drake.study.runner.simulate_scenario` (every
``CHECK_PERIOD`` = 50 ms of simulated time: 20 frames/s) :class:`ReplayRecorder` keeps the plant's joint
positions, the membranes' node positions (float32), the activations, the GH reaction on the glenoid in G,
the head centre in G, the stability flag and the target landmarks. :meth:`ReplayRecorder.save` writes them,
compressed, with the membranes' triangles, each node's segment and the scenario itself, so a replay
(:mod:`shoulder_drake.study.replay`) can be made again later without re-running; a study worker needs no
Meshcat server. At the default mesh a 2.5 s raise is ~1.5 MB.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shoulder_drake.analysis.study_io import write_bytes_atomic
from shoulder_drake.skeleton.glenoid import ray_cast_on_glenoid

REPLAY_DATA_FILE = "replay.npz"


class ReplayRecorder:
    """Collects the frames of one scenario (:meth:`capture` at each check), then :meth:`save`."""

    def __init__(self, sd):
        self._sd = sd
        self._frames: list[tuple] = []

    def capture(self, context) -> None:
        """Keep the state of ``context`` (the scenario's root context) as one frame."""
        sd = self._sd
        plant = sd.model.plant
        q = plant.GetPositions(plant.GetMyContextFromRoot(context)).copy()
        x = sd.membranes.membrane_state(sd.membranes.GetMyContextFromRoot(context)).x.astype(np.float32)
        cc = sd.controller.GetMyContextFromRoot(context)
        a = sd.controller.GetOutputPort("activations").Eval(cc).copy()
        mc = sd.monitor.GetMyContextFromRoot(context)
        jrf = sd.monitor.GetOutputPort("jrf_G").Eval(mc).copy()
        p = sd.monitor.GetOutputPort("p_GoH_G").Eval(mc).copy()
        sc = sd.source.GetMyContextFromRoot(context)
        targets = sd.source.GetOutputPort("target_positions").Eval(sc).reshape(-1, 3).copy()
        self._frames.append((context.get_time(), q, x, a, jrf, p, targets))

    def __len__(self) -> int:
        return len(self._frames)

    def save(self, folder: str | os.PathLike) -> Path:
        """Write ``folder/replay.npz`` atomically; returns its path."""
        sd = self._sd
        m = sd.muscles.membranes
        t, q, x, a, jrf, p, targets = (np.array(z) for z in zip(*self._frames)) if self._frames else ([],) * 7
        stable = ray_cast_on_glenoid(jrf, p, sd.model.glenoid_outline).stable if len(self._frames) else []
        import io

        buffer = io.BytesIO()
        np.savez_compressed(
            buffer, time=np.asarray(t, float), q=np.asarray(q, float), nodes=np.asarray(x, np.float32),
            activations=np.asarray(a, float), jrf_G=np.asarray(jrf, float), p_GoH_G=np.asarray(p, float),
            stable=np.asarray(stable, bool), targets=np.asarray(targets, float),
            target_names=np.array(sd.landmark_names), tris=m.elements.tris.astype(np.int32),
            node_segment=m.node_segment.astype(np.int32), segments=np.array(sd.muscles.segment_names),
            body_weight_N=np.float64(sd.model.body_weight), glenoid_outline=np.asarray(sd.model.glenoid_outline),
            scenario=np.frombuffer(pickle.dumps(sd.scenario), dtype=np.uint8))
        return write_bytes_atomic(buffer.getvalue(), Path(folder) / REPLAY_DATA_FILE)


@dataclass(frozen=True)
class ReplayData:
    """A ``replay.npz`` read back (arrays as saved; ``scenario`` the :class:`Scenario`)."""

    time: np.ndarray
    q: np.ndarray
    nodes: np.ndarray
    activations: np.ndarray
    jrf_G: np.ndarray
    p_GoH_G: np.ndarray
    stable: np.ndarray
    targets: np.ndarray
    target_names: tuple[str, ...]
    tris: np.ndarray
    node_segment: np.ndarray
    segments: tuple[str, ...]
    body_weight_N: float
    glenoid_outline: np.ndarray
    scenario: object

    @staticmethod
    def load(path: str | os.PathLike) -> "ReplayData":
        """Read ``replay.npz`` (the scenario is unpickled: open only the files of your own runs).

        Raises:
            FileNotFoundError: no such file (named); ValueError: a file without the replay's arrays.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no replay data (the scenario ran before replays were recorded, or "
                                    "did not run)")
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ReplayData.__dataclass_fields__ if k not in z.files]
            if missing:
                raise ValueError(f"{path}: not a replay data file (missing {', '.join(missing)})")
            d = {k: z[k] for k in z.files}
        d["scenario"] = pickle.loads(d["scenario"].tobytes())
        d["target_names"] = tuple(str(n) for n in d["target_names"])
        d["segments"] = tuple(str(n) for n in d["segments"])
        d["body_weight_N"] = float(d["body_weight_N"])
        return ReplayData(**d)
