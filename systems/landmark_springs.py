"""Tracking springs on the plant: landmarks pulled towards their targets (:mod:`shoulder_drake.control.springs`).

Ports:
    inputs  ``plant_state`` (nq + nv), ``target_positions`` (3L, m), ``target_velocities`` (3L, m/s): the
            targets of the L landmarks of ``landmark_frames`` (the controller's order), of which the sprung
            ones are picked.
    outputs ``spatial_forces`` (``ExternallyAppliedSpatialForce`` list: one per sprung landmark, at the
            landmark, world), ``forces`` (3n, N: the force on each sprung landmark, world, in the order of
            ``sprung``).

The forces depend on the state and the targets at the step's start, like the membranes' forces, so the
plant applies them explicitly over its step; the controller adds the same forces to its prediction (its
``applied_spatial_forces`` input).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, ExternallyAppliedSpatialForceMultiplexer
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem, ValueProducer

from shoulder_drake.control.springs import spring_forces


class LandmarkSprings(LeafSystem):
    """Zero-length springs with dampers from landmarks on the bones to their targets.

    Args:
        plant: the finalized plant (the system makes its own context of it).
        landmark_frames: the L landmarks of the target ports, in their order, name -> frame.
        sprung: the names of the sprung landmarks (a subset of ``landmark_frames``).
        stiffness: k [N/m] of each spring.
        damping: c [N s/m] of each spring.

    Raises:
        ValueError: a sprung name not among the landmarks, none sprung, or a negative stiffness or damping.
    """

    def __init__(self, plant, landmark_frames: Mapping[str, Frame], sprung: Sequence[str], stiffness: float,
                 damping: float):
        super().__init__()
        names = list(landmark_frames)
        missing = [n for n in sprung if n not in landmark_frames]
        if missing or not len(sprung):
            raise ValueError(f"sprung landmarks {list(sprung)}: {missing or 'none'} not among the tracked {names}")
        if not (stiffness >= 0 and damping >= 0):
            raise ValueError(f"spring stiffness and damping must be non-negative, got {stiffness}, {damping}")
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._sprung = tuple(sprung)
        self._index = np.array([names.index(n) for n in sprung])
        self._frames = [landmark_frames[n] for n in sprung]
        self._bodies = [f.body() for f in self._frames]
        self._p_BP = np.array([f.GetFixedPoseInBodyFrame().translation() for f in self._frames])
        self.stiffness, self.damping = float(stiffness), float(damping)
        L = len(names)
        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._p_port = self.DeclareVectorInputPort("target_positions", 3 * L)
        self._v_port = self.DeclareVectorInputPort("target_velocities", 3 * L)
        self._cache = self.DeclareCacheEntry("spring forces", ValueProducer(
            allocate=AbstractValue.Make(np.zeros((0, 3))).Clone, calc=self._calc_forces),
            {self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._calc_spatial, prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("forces", 3 * len(sprung), lambda c, out: out.SetFromVector(
            self._cache.Eval(c).ravel()), prerequisites_of_calc={self._cache.ticket()})

    @property
    def sprung(self) -> tuple[str, ...]:
        return self._sprung

    def _calc_forces(self, context, value) -> None:
        plant, pc = self._plant, self._context
        plant.SetPositionsAndVelocities(pc, self._state_port.Eval(context))
        v = plant.GetVelocities(pc)
        world = plant.world_frame()
        p = np.array([plant.CalcPointsPositions(pc, f, np.zeros(3), world).ravel() for f in self._frames])
        vel = np.array([plant.CalcJacobianTranslationalVelocity(pc, JacobianWrtVariable.kV, f, np.zeros(3), world,
                                                                world) @ v for f in self._frames]).reshape(-1, 3)
        p_T = self._p_port.Eval(context).reshape(-1, 3)[self._index]
        v_T = self._v_port.Eval(context).reshape(-1, 3)[self._index]
        value.set_value(spring_forces(p, vel, p_T, v_T, self.stiffness, self.damping))

    def _calc_spatial(self, context, out) -> None:
        f = self._cache.Eval(context)
        forces = []
        for body, p_BP, f_W in zip(self._bodies, self._p_BP, f):
            F = ExternallyAppliedSpatialForce()
            F.body_index = body.index()
            F.p_BoBq_B = p_BP
            F.F_Bq_W = SpatialForce(np.zeros(3), f_W)
            forces.append(F)
        out.set_value(forces)


def AddLandmarkSprings(builder, plant, landmark_frames: Mapping[str, Frame], sprung: Sequence[str], *,
                       stiffness: float, damping: float, target_positions_port, target_velocities_port,
                       name: str = "landmark_springs") -> LandmarkSprings:
    """Add the springs and wire their inputs (plant state, targets). Their ``spatial_forces`` go to the plant
    together with other forces through :func:`AddSpatialForceSum`, and to the controller's
    ``applied_spatial_forces`` input."""
    springs = builder.AddSystem(LandmarkSprings(plant, landmark_frames, sprung, stiffness, damping))
    springs.set_name(name)
    builder.Connect(plant.get_state_output_port(), springs.GetInputPort("plant_state"))
    builder.Connect(target_positions_port, springs.GetInputPort("target_positions"))
    builder.Connect(target_velocities_port, springs.GetInputPort("target_velocities"))
    return springs


def AddSpatialForceSum(builder, plant, ports, name: str = "applied_spatial_forces"):
    """Feed the plant's ``applied_spatial_force`` input with the forces of all ``ports`` (Drake's
    ``ExternallyAppliedSpatialForceMultiplexer``: the lists concatenated). Returns the multiplexer."""
    mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(len(ports)))
    mux.set_name(name)
    for k, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(k))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    return mux
