"""The plant's side of the implicit membrane-bone coupling.

:mod:`shoulder_drake.muscles.coupling` gives, at each step, lines of stiffness k along e at points P of
the bones, to be felt by the plant as ``−k h (e·(v_P⁺ − v_P)) e`` (the change of the membrane forces over
the step, implicit). Here each line becomes a compliant SAP distance constraint between P on its bone and
Q = P + ℓ e on a body welded to the world (SAP treats compliant constraints implicitly):

    force along e = −k (d⁺ − d0),   d⁺ = ℓ − h e·v_P⁺,   d0 = ℓ − h e·v_P

which is the line's force (``ℓ`` = 1 m, so Q's direction turns by under 1e-3 rad over a step of 1 mm).
The constraints are made once, before the plant is finalized, as a pool of ``slots`` per bone
(:func:`coupling_slot_counts`, ``build_model(coupling_slots=...)``), inactive until used; their parameters
live in the plant context and are rewritten before every step by a simulator monitor
(:meth:`MembraneCoupling.monitor`), from the membranes' ``coupling_lines`` output. The anchor is a
world-welded body, not the world body itself: a distance constraint to the world body crashes the SAP
solver of Drake 1.51 (segmentation fault, measured).

The controller predicts the same step with the same lines (``membrane_coupling`` input of
:class:`~shoulder_drake.systems.inverse_dynamics_controller.InverseDynamicsController`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from pydrake.multibody.plant import DistanceConstraintParams, MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import EventStatus

from shoulder_drake.muscles.assembly import MuscleAssembly
from shoulder_drake.muscles.coupling import LINES_PER_BODY, CouplingLines

#: Distance from P to the anchor point Q (m).
LEVER = 1.0


def coupling_slot_counts(muscles: MuscleAssembly, plant: MultibodyPlant, coupling_lines: str = "body"
                         ) -> dict[str, int]:
    """Constraints each bone needs at most (body name -> count): three lines per attached node and one per
    wrap pair on the bone's surfaces, or at most six with ``coupling_lines="body"`` (the
    :class:`~shoulder_drake.systems.membrane_muscles.MembraneMuscles` option); bodies welded to the world
    need none."""
    welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
    m = muscles.membranes
    counts: dict[str, int] = {}
    for b in muscles.body_indices:
        if int(b) in welded:
            continue
        n = 3 * int(np.sum(muscles.attached_body == b))
        n += int(np.sum(muscles.surface_body[m.pair_surface] == b)) if len(m.pair_node) else 0
        if n:
            counts[plant.get_body(BodyIndex(int(b))).name()] = min(n, LINES_PER_BODY) if coupling_lines == "body" else n
    return counts


class MembraneCoupling:
    """Writes :class:`~shoulder_drake.muscles.coupling.CouplingLines` into a plant context as the
    parameters of its pool of coupling constraints.

    Args:
        plant: the finalized plant.
        slots: body index -> the constraint ids of its pool (``ShoulderModel.coupling_slots``).
        anchor: the world-welded body the constraints' far ends Q are on.
    """

    def __init__(self, plant: MultibodyPlant, slots: Mapping[int, tuple], anchor):
        self._plant = plant
        self._slots = {int(b): tuple(ids) for b, ids in slots.items() if ids}
        self._anchor = anchor.index()
        self._body_index = {b: BodyIndex(b) for b in self._slots}
        context = plant.CreateDefaultContext()
        self._X_AW = anchor.EvalPoseInWorld(context).inverse()
        self._h = plant.time_step()
        # how many slots of each body were active after the last write. Every write here leaves each body's
        # active slots a prefix of its pool (a fresh context has all of them active), so two status checks
        # per body at the prefix's end tell whether a context is in that state (no check of every slot, ~2500
        # per step); a context in another state is checked slot by slot. (Not the context's id(): pydrake
        # hands out a new Python wrapper of the same context at each call, measured.)
        self._active: dict[int, int] | None = None

    @property
    def bodies(self) -> tuple[int, ...]:
        return tuple(self._slots)

    def deactivate_all(self, plant_context) -> None:
        """No line active (the explicit coupling)."""
        for ids in self._slots.values():
            for cid in ids:
                self._plant.SetConstraintActiveStatus(plant_context, cid, False)
        self._active = {b: 0 for b in self._slots}

    def apply(self, plant_context, lines: CouplingLines) -> None:
        """Make ``lines`` the active coupling constraints of ``plant_context`` for the next step.

        Raises:
            ValueError: a line on a body without slots, or more lines on a body than it has slots.
        """
        plant, h = self._plant, self._h
        d0 = LEVER - h * np.einsum("lk,lk->l", lines.e_W, lines.v_WP)
        p_AQ = self._X_AW.multiply((lines.p_WP + LEVER * lines.e_W).T).T
        known = self._active
        if known is not None and not self._agrees(plant_context, known):
            known = None
        active = {}
        for b, ids in self._slots.items():
            rows = np.flatnonzero(lines.body == b)
            if len(rows) > len(ids):
                raise ValueError(f"{len(rows)} coupling lines on body {plant.get_body(self._body_index[b]).name()} "
                                 f"but only {len(ids)} constraint slots")
            body = self._body_index[b]
            for cid, r in zip(ids, rows):
                plant.SetDistanceConstraintParams(plant_context, cid, DistanceConstraintParams(
                    body, lines.p_BP[r], self._anchor, p_AQ[r], float(d0[r]), float(lines.stiffness[r]), 0.0))
            if known is None:
                for k, cid in enumerate(ids):
                    if plant.GetConstraintActiveStatus(plant_context, cid) != (k < len(rows)):
                        plant.SetConstraintActiveStatus(plant_context, cid, k < len(rows))
            else:
                lo, hi = sorted((known[b], len(rows)))
                for cid in ids[lo:hi]:
                    plant.SetConstraintActiveStatus(plant_context, cid, len(rows) > known[b])
            active[b] = len(rows)
        self._active = active
        unknown = np.setdiff1d(lines.body, list(self._slots))
        if len(unknown):
            raise ValueError(f"coupling lines on bodies without constraint slots: {unknown.tolist()}")

    def _agrees(self, plant_context, active: dict[int, int]) -> bool:
        """Whether the slots at the active/inactive boundary of each body are as ``active`` says (exact for a
        context whose active slots are a prefix of each pool, as every write here leaves them)."""
        status = self._plant.GetConstraintActiveStatus
        for b, ids in self._slots.items():
            n = active.get(b, 0)
            if (n > 0 and not status(plant_context, ids[n - 1])) or (n < len(ids) and status(plant_context, ids[n])):
                return False
        return True

    def monitor(self, membranes, *, then=None):
        """A ``Simulator.set_monitor`` callback: before every step (the monitor runs at initialization and
        after each step), the membranes' ``coupling_lines`` become the plant's coupling constraints.

        Args:
            membranes: the :class:`~shoulder_drake.systems.membrane_muscles.MembraneMuscles`.
            then: an optional further monitor, called afterwards.
        """
        port = membranes.GetOutputPort("coupling_lines")
        plant = self._plant

        def callback(root_context):
            lines = port.Eval(membranes.GetMyContextFromRoot(root_context))
            self.apply(plant.GetMyMutableContextFromRoot(root_context), lines)
            return then(root_context) if then is not None else EventStatus.Succeeded()

        return callback
