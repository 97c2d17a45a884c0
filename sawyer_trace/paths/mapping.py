"""Picture -> world mapping of the drawing plane, and the tool orientation.

A picture position ``(x, y)``, x to the right and y down the picture (image column and row, pixel centres at
integers; SVG user units; Hershey font units), maps to

    p = origin + scale * (x * u_axis + y * v_axis)            [m, world frame]

for every source alike, so that a PNG and an SVG of the same drawing under the same mapping land on the same
points. The plane normal ``n`` (:func:`plane_normal`), along which hover and approach points are displaced, is
``±(u_axis x v_axis)``, the sign chosen so that ``n`` points to the side the tool comes from (against the tool's
z axis). Seen from there the picture reads the right way round when ``u_axis x v_axis = -n`` (picture axes,
x right and y down, are left-handed seen from the viewer), and mirrored when ``u_axis x v_axis = n``.

With the defaults (``u_axis = (0, -1, 0)``, ``v_axis = (-1, 0, 0)``, the tool pointing down) the plane is
horizontal at the height of the origin, ``n = (0, 0, 1)``, and the picture reads the right way round seen from
above by someone standing behind the robot (its top towards +x, away from the robot, its right towards -y).
MATLAB's coins example uses ``v_axis = (1, 0, 0)`` (rows along +x): seen from above, a reflection; the
``coins`` scene names those axes to keep MATLAB's figures.

The tool orientation is ZYX Euler angles ``[z, y, x]`` (rotate about z, then the new y,
then the new x: R = Rz(z) Ry(y) Rx(x)) or a quaternion; ``[0, pi, 0]`` turns the tool's
z axis to point down (-z world).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sawyer_trace.scenario import MappingConfig


def tool_quaternion(mapping: MappingConfig) -> np.ndarray:
    """The tool orientation as a unit quaternion ``(w, x, y, z)`` (MuJoCo order), sign chosen w >= 0."""
    if mapping.tool_quat is not None:
        q = np.asarray(mapping.tool_quat, dtype=float)
        q = q / np.linalg.norm(q)
    else:
        q = Rotation.from_euler("ZYX", mapping.tool_euler_zyx).as_quat(scalar_first=True)
    return -q if q[0] < 0 else q


def plane_normal(mapping: MappingConfig) -> np.ndarray:
    """Unit normal of the drawing plane on the side the tool comes from: ``±(u_axis x v_axis)``, pointing
    against the tool's z axis (world +z with the defaults); ``u_axis x v_axis`` itself where the tool's z axis
    lies in the plane."""
    n = np.cross(mapping.u_axis, mapping.v_axis)
    n = n / np.linalg.norm(n)
    tool_z = Rotation.from_quat(tool_quaternion(mapping), scalar_first=True).as_matrix()[:, 2]
    return -n if float(n @ tool_z) > 1e-9 else n


def plane_frame(mapping: MappingConfig) -> np.ndarray:
    """``(3, 3)`` rotation whose columns are the plane's right-handed frame ``u_axis``, ``n x u_axis``,
    ``n`` (``n`` the :func:`plane_normal`); its second column is ``v_axis`` or ``-v_axis``."""
    u = np.asarray(mapping.u_axis, dtype=float)
    n = plane_normal(mapping)
    return np.column_stack([u, np.cross(n, u), n])


def reads_right(mapping: MappingConfig) -> bool:
    """Whether a picture reads the right way round seen from the side the tool comes from (module docstring)."""
    return float(np.cross(mapping.u_axis, mapping.v_axis) @ plane_normal(mapping)) < 0


def pixels_to_world(points: np.ndarray, mapping: MappingConfig) -> np.ndarray:
    """Map ``(M, 2)`` pixel coordinates ``(column, row)`` to ``(M, 3)`` world points (m)."""
    points = np.asarray(points, dtype=float)
    axes = np.array([mapping.u_axis, mapping.v_axis], dtype=float)  # (2, 3)
    return np.asarray(mapping.origin, dtype=float) + mapping.scale * points @ axes
