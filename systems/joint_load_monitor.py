"""Glenohumeral joint load, stability and ISB angles as output ports.

:class:`JointLoadMonitor` reads the plant's joint reaction forces and body
poses and reports

* the GH joint reaction force on the glenoid (JRF) in the glenoid frame G and the head centre in G, from
  which :func:`shoulder_drake.skeleton.glenoid.joint_load_columns` gives its magnitude, compressive and
  shear parts and the stability flag (the columns of ``timeseries.csv``);
* the humerothoracic flexion (the elevation of the ISB YXY sequence, in whatever plane), its plane of
  elevation (0 = abduction, π/2 = forward flexion; ill-defined with the arm hanging) and the scapular
  upward rotation (ISB, Wu et al. 2005; :mod:`shoulder_drake.skeleton.isb`), from the landmark frames.

Ports:
    inputs  ``reaction_forces`` (the plant's), ``body_poses`` (the plant's).
    outputs ``jrf_G`` (3, N), ``flexion`` (1, rad), ``plane_of_elevation`` (1, rad), ``scapula_upward_rotation``
            (1, rad), ``p_GoH_G`` (3, m), ``landmarks_W`` (3n, m: every model landmark in the world, in the
            order of :attr:`JointLoadMonitor.landmark_names`).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import LeafSystem, ValueProducer

from shoulder_drake.skeleton import isb

#: The landmarks of the thorax, scapula and humerus frames, all the angles need (not the clavicle's SC, AC).
_ANGLE_LANDMARKS = ("IJ", "C7", "PX", "T8", "AA", "TS", "AI", "GH", "EM", "EL")


class JointLoadMonitor(LeafSystem):
    """Joint-load and angle outputs of a :class:`~shoulder_drake.skeleton.model.ShoulderModel`.

    Args:
        model: the shoulder model (its GH joint, glenoid frame, landmarks).
    """

    def __init__(self, model):
        super().__init__()
        plant = model.plant
        gh = model.joints["GH"]
        self._gh_index = int(gh.index())
        self._humerus = int(gh.child_body().index())
        self._scapula = int(model.glenoid_frame.body().index())
        self._X_HJc = gh.frame_on_child().GetFixedPoseInBodyFrame()
        self._X_SG = model.glenoid_frame.GetFixedPoseInBodyFrame()
        self._landmarks = {name: (int(f.body().index()), f.GetFixedPoseInBodyFrame().translation())
                           for name, f in model.landmark_frames.items()}
        self._forces_port = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses_port = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        both = {self._forces_port.ticket(), self._poses_port.ticket()}
        self._jrf_cache = self.DeclareCacheEntry(
            "jrf", ValueProducer(allocate=AbstractValue.Make((np.zeros(3), np.zeros(3))).Clone,
                                 calc=lambda c, v: v.set_value(self._calc_jrf(c))), both)
        self._angle_cache = self.DeclareCacheEntry(
            "angles", ValueProducer(allocate=AbstractValue.Make((0.0, 0.0, 0.0)).Clone,
                                    calc=lambda c, v: v.set_value(self._calc_angles(c))), {self._poses_port.ticket()})
        self.DeclareVectorOutputPort("jrf_G", 3, lambda c, o: o.SetFromVector(self._jrf(c)[0]))
        self.DeclareVectorOutputPort("flexion", 1, lambda c, o: o.SetFromVector([self._angles(c)[0]]))
        self.DeclareVectorOutputPort("plane_of_elevation", 1, lambda c, o: o.SetFromVector([self._angles(c)[2]]))
        self.DeclareVectorOutputPort("scapula_upward_rotation", 1, lambda c, o: o.SetFromVector([self._angles(c)[1]]))
        self.DeclareVectorOutputPort("p_GoH_G", 3, lambda c, o: o.SetFromVector(self._jrf(c)[1]))
        self.DeclareVectorOutputPort("landmarks_W", 3 * len(self._landmarks), self._calc_landmarks,
                                     prerequisites_of_calc={self._poses_port.ticket()})
        del plant

    @property
    def landmark_names(self) -> tuple[str, ...]:
        """The model's landmarks, in the order of ``landmarks_W``."""
        return tuple(self._landmarks)

    def _positions(self, context, names=None) -> dict[str, np.ndarray]:
        poses = self._poses_port.Eval(context)
        landmarks = self._landmarks
        return {name: poses[landmarks[name][0]] @ landmarks[name][1] for name in (names or landmarks)}

    def _calc_landmarks(self, context, out) -> None:
        out.SetFromVector(np.concatenate(list(self._positions(context).values())))

    def _jrf(self, context) -> tuple[np.ndarray, np.ndarray]:
        return self._jrf_cache.Eval(context)

    def _angles(self, context) -> tuple[float, float, float]:
        return self._angle_cache.Eval(context)

    def _calc_jrf(self, context) -> tuple[np.ndarray, np.ndarray]:
        forces = self._forces_port.Eval(context)
        poses = self._poses_port.Eval(context)
        X_WJc = poses[self._humerus] @ self._X_HJc
        X_WG = poses[self._scapula] @ self._X_SG
        R_GW = X_WG.rotation().inverse()
        f_on_humerus_W = X_WJc.rotation() @ forces[self._gh_index].translational()
        jrf_G = R_GW @ (-f_on_humerus_W)
        p_GoH_G = X_WG.inverse() @ X_WJc.translation()
        return jrf_G, p_GoH_G

    def _calc_angles(self, context) -> tuple[float, float, float]:
        """(humerothoracic elevation, scapular upward rotation, plane of elevation), rad."""
        angles = isb.isb_angles(self._positions(context, _ANGLE_LANDMARKS))
        return (float(angles["humerothoracic_elevation"]), float(angles["scapular_upward_rotation"]),
                float(angles["ht_plane_of_elevation"]))


def AddJointLoadMonitor(builder, model, name: str = "joint_load_monitor") -> JointLoadMonitor:
    """Add a :class:`JointLoadMonitor` for ``model`` and connect it to the plant."""
    monitor = builder.AddSystem(JointLoadMonitor(model))
    monitor.set_name(name)
    builder.Connect(model.plant.get_reaction_forces_output_port(), monitor.GetInputPort("reaction_forces"))
    builder.Connect(model.plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    return monitor
