"""``run.mcap``: the whole run in Foxglove's schemas, for Foxglove (or Lichtblick) and for analysis.

Written with foxglove-sdk into a :class:`foxglove.Context` of its own (no
global state), LZ4 chunks, an index and a Statistics record. Every log time
and every message timestamp is simulation time in nanoseconds from a fixed
epoch (t = 0 of the run), and nothing in the file depends on the clock, so two
runs of the same scenario give the same bytes.

=============================  ===========================  ====================================================
topic                          schema                       content
=============================  ===========================  ====================================================
``/robot_description``         ``std_msgs/String`` (JSON)   the URDF (primitive geometry), once at t = 0; also
                                                            the attachment ``robot_description.urdf`` (none
                                                            for an MJCF robot)
``/tf``                        foxglove.FrameTransforms     every moving URDF joint, parent link -> child link,
                                                            at ``output.tf_rate`` (an MJCF robot: its bodies)
``/tf_static``                 foxglove.FrameTransforms     fixed joints, ``world -> ROOT``, camera optical
                                                            frames, the ghost's fixed edges; at t = 0 and
                                                            every second
``/robot``                     foxglove.SceneUpdate         every visual geom, frame-locked to the link frames;
                                                            at t = 0 and every second (10 s when over 1 MB)
``/reference/robot``           foxglove.SceneUpdate         the ghost: the same under ``reference/`` frames,
                                                            translucent, 4 mm larger; as ``/robot``
``/reference/tf``              foxglove.FrameTransforms     the ``reference/`` transforms at ``q_ref``, at
                                                            ``output.reference_rate`` (default: as /tf)
``/scene``                     foxglove.SceneUpdate         the surface, the part and its table, the desired
                                                            path and the reference shape, once at t = 0
``/joint_states``              foxglove.JointStates         position, velocity, effort per joint (state_rate)
``/ee/pose``, ``/target/pose`` foxglove.PoseInFrame         measured end effector, current waypoint (world)
``/tracking``                  ``sawyer_trace.Tracking``    end-effector error to the reference pose (m) and
                                                            its norm, joint error, distance to the waypoint
``/events``                    JSON ``sawyer_trace/...``    waypoint reached, segment start/end, saturation ...
``/trace``                     foxglove.SceneUpdate         the end-effector path as increments: each message
                                                            a persistent line strip ``trace/N`` with the
                                                            points (``output.trace_spacing`` apart) since
                                                            the last
``/trace/so_far``              foxglove.SceneUpdate         the whole path so far, every
                                                            ``output.snapshot_period`` s (for seeks)
``/camera/NAME``               foxglove.CompressedVideo     H.264 Annex B, one frame a message (video on),
                                                            in log-time order with the rest
``/camera/NAME/calibration``   foxglove.CameraCalibration   pinhole model of that camera (every second)
``/source/image``              foxglove.CompressedImage     the input image with the boundaries found (PNG)
``/ink``                       foxglove.SceneUpdate         the pen's ink as increments ``ink/STROKE/PIECE``
``/contact/force``             ``sawyer_trace.ContactForce`` pen tip normal force, setpoint, spring compression
=============================  ===========================  ====================================================

Metadata records: ``scenario`` (the resolved scenario as TOML), ``versions``,
``outcome`` and ``summary`` (the summary metrics, flattened to dotted keys,
without the wall-clock figures: :data:`sawyer_trace.summary.WALL_CLOCK_KEYS`).

The file is written to a temporary name beside ``run.mcap`` and moved into
place by :meth:`McapRecorder.close`, which always finishes the summary and the
index first (a failed or interrupted run leaves a valid, shorter recording),
then writes the run's ``layout.json`` (:mod:`sawyer_trace.record.layout`).

Modules: :mod:`~sawyer_trace.record.mcap.channels` (the topics and their schemas),
:mod:`~sawyer_trace.record.mcap.schemas` (the recording's own protobuf schemas),
:mod:`~sawyer_trace.record.mcap.contact` (the pen's channels),
:mod:`~sawyer_trace.record.mcap.encoding` (chunks to messages),
:mod:`~sawyer_trace.record.mcap.scheduling` (in place, on a thread, in a process of its own),
:mod:`~sawyer_trace.record.mcap.metadata` (the metadata records),
:mod:`~sawyer_trace.record.mcap.source_image` (``/source/image``) and
:mod:`~sawyer_trace.record.mcap.recorder` (:class:`McapRecorder`, the subscriber that ties them together).
"""

from sawyer_trace.record.mcap.encoding import GHOST_PREFIX, TRACE_COLOUR, optical_frame
from sawyer_trace.record.mcap.metadata import versions
from sawyer_trace.record.mcap.recorder import McapRecorder
from sawyer_trace.record.mcap.scheduling import PLACES, RECORD_BATCH
from sawyer_trace.record.mcap.source_image import annotated_source_image

__all__ = ["McapRecorder", "PLACES", "RECORD_BATCH", "GHOST_PREFIX", "TRACE_COLOUR", "optical_frame", "versions",
           "annotated_source_image"]
