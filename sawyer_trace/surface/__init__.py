"""The surfaces the pen draws on, as geometry (:mod:`~sawyer_trace.surface.geometry`), the parts of
``[surface]`` (:mod:`~sawyer_trace.surface.parts`), a drawing put onto a part
(:mod:`~sawyer_trace.surface.projection`) and the scenario's surface (:mod:`~sawyer_trace.surface.choose`)."""

from sawyer_trace.surface.choose import contact_surface, drawing_path
from sawyer_trace.surface.geometry import (
    CONTACT_BIT,
    CylinderSurface,
    HeightSurface,
    MeshSurface,
    PlaneSurface,
    SphereSurface,
    plane_frame,
    surface_height,
)

__all__ = ["CONTACT_BIT", "CylinderSurface", "HeightSurface", "MeshSurface", "PlaneSurface", "SphereSurface",
           "contact_surface", "drawing_path", "plane_frame", "surface_height"]
