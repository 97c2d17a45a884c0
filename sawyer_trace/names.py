"""Names shared between modules: MuJoCo element names and prefixes the stages agree on, geom groups, colours.

One stage writes these names into the model (the converter, the scene, the
plant), another finds its elements by them (the simulator, the recorders): a
name changes here or nowhere.
"""

from __future__ import annotations

# ------------------------------------------------------------------ geoms added by the scene

#: The thin box showing the source image (``source.kind = "image"``).
IMAGE_PLANE = "image_plane"
#: The height field showing the membrane surface (``source.kind = "membrane"``).
SURFACE = "surface"
#: The floor plane under the robot.
FLOOR = "floor"
#: The names of the scene cameras (``output.camera``): three around the workspace and one on the wrist.
CAMERAS = ("front", "side", "top", "wrist")
#: The camera riding on the end effector.
WRIST_CAMERA = "wrist"

# ------------------------------------------------------------------ geom groups (MuJoCo's visibility groups)

GEOM_GROUP_VISUAL = 1
GEOM_GROUP_SURFACE = 2
GEOM_GROUP_COLLISION = 3  # hidden by default in MuJoCo's viewer and our renderer

# ------------------------------------------------------------------ the plant's actuators and sensors

#: Prefix of the position (PD) actuators added next to each joint's torque actuator (named after the joint).
SERVO_PREFIX = "pd:"
#: Prefix of the joint actuator-torque sensors (``torque:JOINT``).
TORQUE_SENSOR_PREFIX = "torque:"
#: The end-effector position and orientation sensors.
EE_POS_SENSOR = "ee:pos"
EE_QUAT_SENSOR = "ee:quat"
#: Prefix of the numeric elements carrying the URDF velocity limits (``velocity_limit:JOINT``, rad/s).
VELOCITY_LIMIT_PREFIX = "velocity_limit:"
#: The keyframe holding the robot's home pose.
HOME_KEYFRAME = "home"
#: The held joint the scenario key ``ik.head_pan`` sets (the Sawyer's head), where the robot's profile holds it.
HEAD_PAN = "head_pan"

# ------------------------------------------------------------------ colours

#: The end-effector trail (video) and /trace line (MCAP), RGBA 0..1: magenta, the robot itself is red.
TRAIL_RGBA = (0.95, 0.10, 0.85, 1.0)
