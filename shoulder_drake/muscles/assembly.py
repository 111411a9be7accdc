"""The membrane muscles of a shoulder model: meshes at the rest pose, attachments in body frames.

:func:`assemble_muscles` lofts every segment of ``sdf/muscles.toml`` between its
origin and insertion lines and drapes it over its wrap surfaces at the *native*
rest pose (the stress-free reference, also for a reverse implant: the implant
moves the humerus and thereby stretches the muscles), builds the assembled
:class:`~shoulder_drake.muscles.membranes.MembraneModel` without the torn muscles, and
records which body carries each attached node and each wrap surface.

Thickness (:attr:`~shoulder_drake.muscles.settings.MembraneSettings.thickness_rule`): by default each
membrane is sized so that its maximal isometric force equals the reference model's (``max_isometric_force``,
:meth:`~shoulder_drake.muscles.data.MuscleSegment.thickness_for`); ``"design"`` takes the segment's volume,
else 1 cm (DESIGN §2). Either way the mean thickness is distributed so that every fibre keeps its
cross-section along its length (:func:`~shoulder_drake.muscles.mesh.fibre_constant_thickness`).

>>> from pydrake.systems.framework import DiagramBuilder
>>> from shoulder_drake.skeleton.model import build_model
>>> model = build_model(DiagramBuilder())
>>> muscles = assemble_muscles(model, resolution=(3, 5), exclude_muscles=("supraspinatus",))
>>> len(muscles.segment_names), "supraspinatus" in muscles.segment_names
(18, False)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from shoulder_drake.muscles.blemker import SIGMA_MAX, Blemker2005
from shoulder_drake.muscles.data import DEFAULT_THICKNESS, MuscleSegment, load_muscles, load_wrap_surfaces
from shoulder_drake.muscles.integrator import settle, step
from shoulder_drake.muscles.membranes import (
    MembraneModel,
    MembraneState,
    SegmentSpec,
)
from shoulder_drake.muscles.membranes import build_model as build_membranes
from shoulder_drake.muscles.membranes import rest_state
from shoulder_drake.muscles.mesh import SegmentMesh, fibre_constant_thickness, loft_segment
from shoulder_drake.muscles.settings import MembraneSettings
from shoulder_drake.muscles.wrap import WrapSet
from shoulder_drake.muscles.wrap import WrapSurface as NumericWrapSurface
from shoulder_drake.skeleton.model import build_model

#: Default membrane mesh (nodes across the width, nodes from origin to insertion): the coarsest of the
#: sequence 5 x 9, 9 x 17, 17 x 33 whose intact run agrees with the next finer one (docs/findings.md, "Mesh
#: convergence"); a numerical choice, made on the intact model only.
DEFAULT_RESOLUTION = (9, 17)



@dataclass
class MuscleAssembly:
    """The membranes of a model and how they attach.

    Attributes:
        membranes: the assembled membrane model (present segments only).
        segments: the data of the present segments.
        segment_names: their names, in activation order.
        surface_body: (S,) plant body index of the body carrying each wrap surface.
        R_BS, p_BS: (S, 3, 3), (S, 3) wrap-surface poses in their bodies' frames.
        attached_body: (Na,) plant body index of each attached node.
        p_BA: (Na, 3) attached node positions in their bodies' frames (m).
        body_indices: the bodies that receive forces (sorted plant body indices).
        thickness: segment name -> membrane thickness (m).
        meshes: segment name -> its reference :class:`~shoulder_drake.muscles.mesh.SegmentMesh`.
        resolution: (nodes across, nodes along).
        sigma_max: the maximal isometric fibre stress the membranes were sized with (Pa).
    """

    membranes: MembraneModel
    segments: tuple[MuscleSegment, ...]
    segment_names: tuple[str, ...]
    surface_body: np.ndarray
    R_BS: np.ndarray
    p_BS: np.ndarray
    attached_body: np.ndarray
    p_BA: np.ndarray
    body_indices: tuple[int, ...]
    thickness: dict[str, float]
    meshes: dict[str, SegmentMesh]
    resolution: tuple[int, int]
    sigma_max: float = SIGMA_MAX

    @property
    def max_isometric_forces(self) -> np.ndarray:
        """(S,) each present segment's maximal isometric force (N), in activation order: the pull of its
        membrane held at lambda_ofl with a = 1, sigma_max t w / lambda_ofl with w = area / mean fibre length
        (:meth:`~shoulder_drake.muscles.data.MuscleSegment.thickness_for`; = the data file's
        ``max_isometric_force`` where it gives one)."""
        return np.array([self.sigma_max * self.thickness[seg.name] * self.meshes[seg.name].reference_area()
                         / (mean_fibre_length(self.meshes[seg.name]) * seg.lambda_ofl) for seg in self.segments])

    def surface_poses(self, poses) -> tuple[np.ndarray, np.ndarray]:
        """World poses (R_WS (S, 3, 3), p_WS (S, 3)) of the wrap surfaces for body poses ``poses``
        (indexable by body index, Drake ``RigidTransform``)."""
        R = np.array([poses[b].rotation().matrix() for b in self.surface_body]).reshape(-1, 3, 3)
        p = np.array([poses[b].translation() for b in self.surface_body]).reshape(-1, 3)
        return R @ self.R_BS, np.einsum("sij,sj->si", R, self.p_BS) + p

    def attached_positions(self, poses) -> np.ndarray:
        """World positions (Na, 3) of the attached nodes for body poses ``poses``."""
        out = np.empty_like(self.p_BA)
        for b in np.unique(self.attached_body):
            rows = self.attached_body == b
            X = poses[int(b)]
            out[rows] = self.p_BA[rows] @ X.rotation().matrix().T + X.translation()
        return out

    def initial_state(self, poses, *, h: float = 1e-3, ramp_steps: int = 100) -> MembraneState:
        """Membrane state at body poses ``poses``: the reference if the attachments are where they were
        meshed; otherwise (a reverse implant, another start pose) the attachments are moved there over
        ``ramp_steps`` steps and the membranes settled, passive (no activation)."""
        state = rest_state(self.membranes)
        target = self.attached_positions(poses)
        start = state.x[self.membranes.attached]
        R, p = self.surface_poses(poses)
        if np.max(np.linalg.norm(target - start, axis=1), initial=0.0) < 1e-9:
            return state
        for k in range(1, ramp_steps + 1):
            x_att = start + (target - start) * k / ramp_steps
            state = step(self.membranes, state, x_att, (target - start) / (ramp_steps * h), R, p, None, h)
        # Ends on the step budget: with a reverse implant (9 x 17) the humeral muscles' membranes, moved
        # and partly slack, still creep at up to 4 mm/s after 2000 steps (the girdle's, not moved: 1e-11 m/s);
        # their passive forces on the bones (3.2 N at most) changed by up to 0.7 N over the last 1900 steps. The
        # controller's settling (ScenarioDiagram.create_initial_context) follows with activation.
        state, _ = settle(self.membranes, state, R, p, None, h, max_steps=2000, v_tol=1e-6)
        return state


def body_poses(plant, positions: np.ndarray | None = None) -> list[RigidTransform]:
    """World poses of every body of ``plant`` (indexed by body index) at joint positions ``positions``
    (default: the plant's default positions), as :meth:`MuscleAssembly.initial_state` takes them."""
    from pydrake.multibody.tree import BodyIndex

    context = plant.CreateDefaultContext()
    if positions is not None:
        plant.SetPositions(context, positions)
    return [plant.EvalBodyPoseInWorld(context, plant.get_body(BodyIndex(i))) for i in range(plant.num_bodies())]


def _native_rest_poses(model) -> dict[str, RigidTransform]:
    """Rest poses of the bodies of the native (implant-free) model."""
    if model.reverse_implant is None:
        context = model.plant.CreateDefaultContext()
        return {name: model.plant.EvalBodyPoseInWorld(context, body) for name, body in model.bodies.items()}
    from pydrake.systems.framework import DiagramBuilder

    native = build_model(DiagramBuilder(), sdf_path=model.sdf_path, model_toml=model.parameters.source)
    context = native.plant.CreateDefaultContext()
    return {name: native.plant.EvalBodyPoseInWorld(context, body) for name, body in native.bodies.items()}


def mean_fibre_length(mesh: SegmentMesh) -> float:
    """Mean length (m) of the mesh's longitudinal lines, origin to insertion."""
    P = mesh.nodes[mesh.grid]  # (n_along, n_across, 3)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=2).sum(axis=0).mean())


def _wrap_geometry(model, muscles_path):
    """The muscle data file's wrap surfaces: (their data by name, the numeric set, R_BS, p_BS, the native rest
    poses of the bodies, and the surfaces' world poses there)."""
    wraps = load_wrap_surfaces(muscles_path)
    rest = _native_rest_poses(model)
    numeric = []
    for w in wraps.values():
        if w.shape == "sphere":
            dims = (float(w.radii[0]),)
        elif w.shape == "cylinder":
            dims = (float(w.radii[0]), float(w.half_length))
        else:
            dims = tuple(float(r) for r in w.radii)
        numeric.append(NumericWrapSurface(w.shape, dims, w.name))
    surfaces = WrapSet.from_surfaces(numeric)
    R_BS = np.array([w.R_BS for w in wraps.values()])
    p_BS = np.array([w.p_BS for w in wraps.values()])
    R_rest = np.array([rest[w.body].rotation().matrix() for w in wraps.values()])
    p_rest = np.array([rest[w.body].translation() for w in wraps.values()])
    R_WS, p_WS = R_rest @ R_BS, np.einsum("sij,sj->si", R_rest, p_BS) + p_rest
    return wraps, surfaces, R_BS, p_BS, rest, R_WS, p_WS


def mesh_segments(model, *, resolution: tuple[int, int] = DEFAULT_RESOLUTION, muscles_path=None,
                  sigma_max: float = SIGMA_MAX, settings: MembraneSettings | None = None,
                  compiled_drape: bool = True) -> tuple[SegmentSpec, ...]:
    """Mesh every segment of the muscle data file, torn or not, at the native rest pose.

    This is the costly part of :func:`assemble_muscles` (draping over the wrap surfaces), and it is the same
    for every scenario of one muscle data file and resolution, with or without an implant;
    :func:`assemble_muscles` takes its result (``specs``).

    Args:
        model, resolution, muscles_path, sigma_max, settings: as for :func:`assemble_muscles` (the settings'
            ``thickness_rule``).
        compiled_drape: drape with the compiled kernel (:func:`~shoulder_drake.muscles.drape.drape_compiled`,
            numba) rather than the numpy reference :func:`~shoulder_drake.muscles.drape.drape` (~6-9 s at
            9 x 17); the meshes are the same bit for bit (tests/muscles/test_mesh_batch.py).

    Returns:
        One :class:`~shoulder_drake.muscles.membranes.SegmentSpec` per segment, in the file's order.
    """
    n_across, n_along = (int(n) for n in resolution)
    wraps, surfaces, _, _, rest, R_WS, p_WS = _wrap_geometry(model, muscles_path)
    names = list(wraps)

    def to_world(body: str, points: np.ndarray) -> np.ndarray:
        X = rest[body]
        return np.asarray(points) @ X.rotation().matrix().T + X.translation()

    specs = []
    for seg in load_muscles(muscles_path):
        mesh = loft_segment(
            to_world(seg.origin_body, seg.origin_line), to_world(seg.insertion_body, seg.insertion_line),
            n_across, n_along, via_lines=[to_world(v.body, v.points) for v in seg.via_lines],
            surfaces=surfaces, surface_ids=[names.index(n) for n in seg.wrap_surfaces], R_WS=R_WS, p_WS=p_WS,
            name=seg.name, tendon_length=seg.adherent_tendon_length, compiled_drape=compiled_drape)
        thickness_rule = (settings or MembraneSettings()).thickness_rule
        if thickness_rule == "design":
            t = (seg.volume / mesh.reference_area()) if seg.volume is not None else (
                seg.thickness if seg.thickness is not None else DEFAULT_THICKNESS)
        elif thickness_rule == "reference_strength":
            t = seg.thickness_for(mesh.reference_area(), mean_fibre_length(mesh), sigma_max)
        else:
            raise AssertionError(thickness_rule)  # MembraneSettings checks it
        specs.append(SegmentSpec(seg.name, mesh, thickness=t,
                                 fibre_law=Blemker2005.of(lambda_ofl=seg.lambda_ofl, sigma_max=sigma_max),
                                 wrap_surfaces=tuple(names.index(n) for n in seg.wrap_surfaces),
                                 muscle=seg.muscle,
                                 element_thickness=fibre_constant_thickness(mesh, t)))
    return tuple(specs)


def assemble_muscles(
    model,
    *,
    resolution: tuple[int, int] = DEFAULT_RESOLUTION,
    exclude_muscles: tuple[str, ...] | list[str] = (),
    muscles_path=None,
    sigma_max: float = SIGMA_MAX,
    settings: MembraneSettings | None = None,
    specs: tuple[SegmentSpec, ...] | None = None,
) -> MuscleAssembly:
    """Mesh and assemble the membrane muscles of ``model``.

    Args:
        model: the :class:`~shoulder_drake.skeleton.model.ShoulderModel`.
        resolution: (nodes across the width, nodes from origin to insertion) per segment.
        exclude_muscles: torn muscles (muscle names): removed entirely.
        muscles_path: the muscle data file (default ``sdf/muscles.toml``).
        sigma_max: maximal isometric fibre stress (Pa), DESIGN §2.
        settings: the membranes' numerics and thickness rule (defaults when None).
        specs: the segments already meshed for these arguments (:func:`mesh_segments`); meshed here when
            None.

    Returns:
        :class:`MuscleAssembly`.

    Raises:
        ValueError: if ``specs`` do not match the muscle data file's segments or ``resolution``.
    """
    n_across, n_along = (int(n) for n in resolution)
    all_segments = load_muscles(muscles_path)
    present = load_muscles(muscles_path, exclude_muscles=tuple(exclude_muscles))
    plant = model.plant
    wraps, surfaces, R_BS, p_BS, rest, _, _ = _wrap_geometry(model, muscles_path)
    names = list(wraps)
    if specs is None:
        specs = mesh_segments(model, resolution=(n_across, n_along), muscles_path=muscles_path, sigma_max=sigma_max,
                              settings=settings)
    elif ([s.name for s in specs] != [seg.name for seg in all_segments]
          or any(s.mesh.grid.shape != (n_along, n_across) for s in specs)):
        raise ValueError(f"the meshed segments ({[s.name for s in specs]}, grids "
                         f"{sorted({s.mesh.grid.shape for s in specs})}) are not those of the muscle data file "
                         f"({[seg.name for seg in all_segments]}) at {n_across} x {n_along}")
    meshes = {s.name: s.mesh for s in specs}
    thickness = {s.name: s.thickness for s in specs}
    membranes = build_membranes(specs, surfaces, exclude=tuple(exclude_muscles), settings=settings)

    # attached nodes -> bodies, in body frames (from the native rest pose, where they were meshed)
    by_name = {s.name: s for s in present}
    att_body_name = [
        (by_name[membranes.segment_names[s]].origin_body if end == 0 else by_name[membranes.segment_names[s]].insertion_body)
        for s, end in zip(membranes.attached_segment, membranes.attached_end)
    ]
    x_att = membranes.x_ref[membranes.attached]
    p_BA = np.array([rest[b].inverse() @ x for b, x in zip(att_body_name, x_att)]).reshape(-1, 3)
    attached_body = np.array([int(plant.GetBodyByName(b).index()) for b in att_body_name], dtype=int)
    surface_body = np.array([int(plant.GetBodyByName(wraps[n].body).index()) for n in names], dtype=int)
    bodies = tuple(sorted(set(attached_body.tolist()) | set(surface_body.tolist())))
    return MuscleAssembly(
        membranes=membranes, segments=tuple(by_name[n] for n in membranes.segment_names),
        segment_names=tuple(membranes.segment_names), surface_body=surface_body, R_BS=R_BS, p_BS=p_BS,
        attached_body=attached_body, p_BA=p_BA, body_indices=bodies, thickness=thickness, meshes=meshes,
        resolution=(n_across, n_along), sigma_max=sigma_max)
