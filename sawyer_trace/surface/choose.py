"""The scenario's surface: what the pen draws on, as geometry for the planner and the metrics.

:func:`contact_surface` is the same surface :func:`sawyer_trace.world.add_tracing_surface` adds to the MuJoCo
model as a collision body: a part of ``[surface]`` (a sphere, a cylinder, your mesh) where one is given; else
the membrane's height (:func:`~sawyer_trace.surface.geometry.surface_height`) for the membrane, else the
mapping plane through the image origin, the shape's centre, or the first trace point.
:func:`drawing_path` is a composed task path on that surface (projected onto a part where
``mapping.project`` asks).
"""

from __future__ import annotations

import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.pathtypes import Kind, TaskPath
from sawyer_trace.reference import SurfaceReference
from sawyer_trace.scenario import Scenario
from sawyer_trace.surface.geometry import (
    CylinderSurface,
    HeightSurface,
    MeshSurface,
    PlaneSurface,
    SphereSurface,
    plane_frame,
    surface_height,
)
from sawyer_trace.surface.parts import part_surface
from sawyer_trace.surface.projection import project_path

Surface = PlaneSurface | HeightSurface | SphereSurface | CylinderSurface | MeshSurface


def contact_surface(scenario: Scenario, task_path: TaskPath, source: str | None = None) -> Surface:
    """The surface the pen draws on, as geometry (module docstring)."""
    if scenario.surface.kind != "auto":
        return part_surface(scenario.surface, source)
    kind = scenario.source.kind
    reference = task_path.reference
    if kind == "membrane" and isinstance(reference, SurfaceReference):
        return HeightSurface(surface_height(reference))
    rotation, _ = plane_frame(scenario.mapping)
    if kind == "image":
        point = np.asarray(scenario.mapping.origin, dtype=float)
    elif kind in ("circle", "rectangle", "spiral"):
        point = np.asarray(scenario.source.shape.centre, dtype=float)
    else:  # CSV, SVG, text: the board lies under the path's first trace point, in the mapping plane
        point = np.asarray(task_path.position)[np.asarray(task_path.kind) == Kind.TRACE][0]
    return PlaneSurface(point=point, normal=rotation[:, 2].copy())


def drawing_path(task_path: TaskPath, scenario: Scenario, source: str | None = None) -> TaskPath:
    """``task_path`` on the scenario's surface: projected onto the part with ``mapping.project``, else as is. A
    projection without a part, or a part without a projection, is a UserError naming the key."""
    project, part = scenario.mapping.project, scenario.surface.kind
    if project == "none":
        return task_path
    if part == "auto":
        raise UserError(f"mapping.project = {project} needs a part to project onto: set surface.kind",
                        file=source, field="mapping.project")
    if project == "wrap" and part == "sphere":
        raise UserError("mapping.project = wrap rolls the drawing onto a cylinder: use surface.kind = cylinder "
                        "or mesh, or project = along", file=source, field="mapping.project")
    if scenario.source.kind == "membrane":
        raise UserError("the membrane is its own surface: mapping.project is for 2-D drawings", file=source,
                        field="mapping.project")
    return project_path(task_path, scenario, source)
