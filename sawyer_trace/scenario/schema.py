"""The scenario schema: one frozen dataclass per ``[section]`` of a scenario file, every key with its
default, type, valid range and one-line ``doc`` (:func:`option`); :mod:`~sawyer_trace.scenario.keys` lists
every key as a row.

The fields' ``Optional[...]`` stay ``typing.Optional``: the validator dispatches on ``typing.Union``,
which ``X | None`` (``types.UnionType``) is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Optional

from sawyer_trace.errors import UserError
from sawyer_trace.scenario.fields import option, section
from sawyer_trace.scenario.output import OutputConfig

__all__ = ["OutputConfig", "option", "section"]  # and every section below (the package re-exports them)


# --------------------------------------------------------------------------------------
# The schema. Each stage owns its section; keep every field documented.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SegmentationConfig:
    """How objects are separated from the background of an image (``source.kind = "image"``)."""

    polarity: Literal["auto", "bright", "dark"] = option(
        "auto",
        "Objects brighter or darker than the background; auto: the class covering most of the image border is "
        "background.")
    blur_sigma: float = option(1.0, "Gaussian smoothing before thresholding and edge refinement (pixels); 0 = none.",
                               min=0)
    flatten_radius: float = option(
        0.0, "Radius (pixels) of the top-hat that flattens uneven light, larger than the largest object; 0 = off.",
        min=0)
    open_radius: int = option(
        1, "Radius (pixels) of the morphological opening that removes specks and thin bridges; 0 = none.", min=0)
    close_radius: int = option(1, "Radius (pixels) of the morphological closing that fills small gaps; 0 = none.",
                               min=0)
    fill_holes: bool = option(True,
                              "Fill holes in objects and trace outer boundaries only; false also traces each hole.")
    min_area: float = option(50.0, "Drop objects (and holes) with a smaller area (pixels squared).", min=0)
    hysteresis: Literal["auto", "on", "off"] = option(
        "auto", "Grow the Otsu objects into connected pixels clearly above the local background (a dim face inside "
                "a bright rim, a shaded rim); auto: only when an Otsu object looks split or implausible.")
    subpixel: bool = option(True,
                            "Move boundary points to the half-way level between object and background (sub-pixel).")


@dataclass(frozen=True)
class MembraneConfig:
    """MATLAB's ``membrane(1)`` surface and the path segments across it (``source.kind = "membrane"``)."""

    num_samples: int = option(7, "Path segments across the surface, each of this many points (MATLAB's numSamples).",
                              min=2)
    grid: int = option(
        15, "Grid points along one edge of one square of the L (MATLAB's m; the surface grid is 2m+1 square).", min=1)
    terms: int = option(9, "Terms of the fractional-order Bessel series of the surface (MATLAB's n).", min=1, max=40)
    box_min: tuple[float, ...] = option((0.5, -0.125, 0.25),
                                        "Lower corner of the task-space box the surface maps into (m, world).",
                                        length=3)
    box_max: tuple[float, ...] = option((0.75, 0.125, 0.5),
                                        "Upper corner of the task-space box the surface maps into (m, world).",
                                        length=3)
    serpentine: bool = option(True,
                              "Trace every other segment backwards, so each starts near where the last one ended.")
    follow_surface: bool = option(
        True, "Follow the surface between the samples: trace points every source.spacing along it, each chord within "
              "source.tolerance of it; false: MATLAB's num_samples points per segment joined by chords that cut "
              "through the surface (the original example).")

    side_margin: float = option(
        0.0, "Keep the segments this far (m) inside the box's sides along y: they run at y = linspace(y0 + margin, "
             "y1 - margin, num_samples); 0: along the sides themselves (MATLAB's lines), where the membrane is 0 and "
             "meets the floor in a crease.", min=0)
    overrun: float = option(
        0.0, "Carry each segment this far (m) past the box's ends along x, onto the floor (the membrane's boundary "
             "value), so that a pen crosses the crease where the membrane meets the floor instead of starting and "
             "stopping in it (with follow_surface).", min=0, max=0.05)

    def __post_init__(self) -> None:
        if any(hi <= lo for lo, hi in zip(self.box_min, self.box_max)):
            raise ValueError(f"box_max {list(self.box_max)} must exceed box_min {list(self.box_min)} on every axis")
        if 2 * self.side_margin >= self.box_max[1] - self.box_min[1]:
            raise ValueError(f"side_margin {self.side_margin} must be under half the box's width along y "
                             f"({(self.box_max[1] - self.box_min[1]) / 2:g} m)")


@dataclass(frozen=True)
class ShapeConfig:
    """Parametric shapes (``source.kind`` = circle, rectangle, spiral), drawn in the mapping plane
    (``mapping.u_axis``, ``mapping.v_axis``) around ``centre``."""

    centre: tuple[float, ...] = option((0.6, 0.0, 0.2), "Centre of the shape (m, world).", length=3)
    radius: float = option(0.05, "Circle radius; outer radius of the spiral (m).", min=0, exclusive_min=True)
    width: float = option(0.1, "Rectangle side along mapping.u_axis (m).", min=0, exclusive_min=True)
    height: float = option(0.06, "Rectangle side along mapping.v_axis (m).", min=0, exclusive_min=True)
    inner_radius: float = option(0.01, "Spiral start radius (m).", min=0)
    turns: float = option(3.0, "Spiral turns.", min=0, exclusive_min=True)


@dataclass(frozen=True)
class FontConfig:
    """Single-stroke (Hershey) lettering for ``source.kind = "text"`` (fonts of the hershey-fonts package)."""

    name: str = option("futural", "Hershey font: futural, futuram, rowmans, rowmand, scripts, timesr, cursive, ... "
                                  "(an unknown name lists them all).")
    size: float = option(0.03, "Cap height: height of a capital letter (m).", min=0, exclusive_min=True)
    line_spacing: float = option(1.6, "Baseline-to-baseline distance between lines of text, in multiples of size.",
                                 min=0, exclusive_min=True)
    align: Literal["left", "centre", "right"] = option(
        "left", "Each line starts at (left), is centred on (centre) or ends at (right) mapping.origin's line.")


@dataclass(frozen=True)
class SourceConfig:
    """Where the shape comes from."""

    kind: Literal["image", "membrane", "csv", "circle", "rectangle", "spiral", "svg", "text"] = option(
        "image", "Shape source: boundaries in an image, the MATLAB membrane, a CSV of waypoints, a parametric shape, "
                 "the paths and shapes of an SVG drawing, or a line of single-stroke text.")
    image: str = option("images/coins.png", "Image file (any format OpenCV reads) for kind = image.", path=True)
    csv: Optional[str] = option(
        None, "CSV of waypoints for kind = csv: header with x,y,z (m), optional qw,qx,qy,qz, segment, kind.", path=True)
    svg: Optional[str] = option(None, "SVG file for kind = svg: paths, basic shapes, groups with transforms, use.",
                                path=True)
    text: Optional[str] = option(None, "The text to write for kind = text (a newline starts a new line).")
    spacing: float = option(0.002, "Distance between trace points along image, parametric, SVG and text strokes (m).",
                            min=0, exclusive_min=True)
    tolerance: float = option(5e-5, "Largest distance of a chord between trace points from the curve or surface it "
                                     "samples (m): membrane with follow_surface, SVG curves (sampled more densely "
                                     "where needed).", min=0, exclusive_min=True)
    order: Optional[Literal["input", "nearest", "joint_time"]] = option(
        None, "Order and direction of the strokes: input (as given), nearest (task-space nearest neighbour), "
              "joint_time (least estimated joint-space travel time); none: joint_time for svg and text, nearest "
              "for image, input for the other kinds.")
    direction: Literal["ccw", "cw"] = option(
        "ccw", "Direction closed boundaries are traced, seen from the side the plane normal points to.")
    # issue 23: drawings of any size (stroke clean-up and order)
    order_budget_s: Optional[float] = option(
        None, "Most seconds the joint_time order's local search may take (the best order so far is used); none: "
              "no limit, the search stops after its passes. A budget that ends the search makes the order depend "
              "on the machine's speed.", min=0, exclusive_min=True)
    merge_tolerance: float = option(
        5e-5, "SVG and text: join open strokes whose ends lie within this distance (m), reversing where needed; "
              "0 = no joining. Exact duplicate strokes are dropped either way.", min=0)
    reloop: bool = option(
        True, "Start each closed stroke at the vertex that makes the travel to it and on from it shortest, once "
              "the order is known (task space); false: where the order enters it.")
    segmentation: SegmentationConfig = section(SegmentationConfig, "Image segmentation.")
    membrane: MembraneConfig = section(MembraneConfig, "The membrane surface and its path.")
    shape: ShapeConfig = section(ShapeConfig, "Parametric shapes.")
    font: FontConfig = section(FontConfig, "Lettering for kind = text.")


@dataclass(frozen=True)
class MappingConfig:
    """Pixel -> world mapping, tool orientation and the approach/lift structure of the path.

    Pixel ``(column u, row v)`` (pixel centres, origin at the top-left pixel) maps to
    ``origin + scale * (u * u_axis + v * v_axis)``, and so do SVG drawings and text (x to the right,
    y down the page: ``origin + s * (x * u_axis + y * v_axis)``); the plane normal is
    ``±(u_axis x v_axis)`` on the side the tool comes from (world +z with the defaults: columns run
    along -y, rows along -x, and the picture reads the right way round seen from above). Hover and
    approach points lie along that normal (for the membrane: along world +z). See ``docs/sources.md``.
    """

    origin: tuple[float, ...] = option(
        (0.4, 0.2, 0.08), "World position (m) of: the centre of image pixel (0, 0) (image); SVG point (0, 0), or the "
                          "centre of the drawing with mapping.fit (svg); the start of the first baseline (text, "
                          "see source.font.align).", length=3)
    scale: float = option(0.0015, "Image: m per pixel. SVG: m per SVG user unit (CSS px after viewBox and units; "
                                  "0.0254/96 = 0.000264583 draws the file at its own size). Unused for text.",
                          min=0, exclusive_min=True)
    fit: Optional[tuple[float, ...]] = option(
        None, "SVG only: scale the drawing uniformly to fit a [width, height] box (m, along u_axis and v_axis), "
              "centred on mapping.origin; overrides mapping.scale.", min=0, exclusive_min=True, length=2)
    u_axis: tuple[float, ...] = option((0.0, -1.0, 0.0), "World direction of increasing image column (unit vector).",
                                       length=3)
    v_axis: tuple[float, ...] = option((-1.0, 0.0, 0.0), "World direction of increasing image row, or of SVG "
                                                         "and text y (down the page) (unit vector).",
                                       length=3)
    tool_euler_zyx: tuple[float, ...] = option(
        (0.0, math.pi, 0.0), "Tool orientation as ZYX Euler angles [z, y, x] (rad); [0, pi, 0] points the tool down.",
        length=3)
    tool_quat: Optional[tuple[float, ...]] = option(
        None, "Tool orientation as a quaternion [w, x, y, z]; overrides tool_euler_zyx when given.", length=4)
    hover_height: float = option(
        0.02, "Lift (hover) points this far above the start and end of each boundary (m); 0 = none.", min=0)
    approach_height: float = option(0.2, "The approach starts this far above its start point (m).", min=0)
    approach_points: int = option(100,
                                  "Interpolated approach waypoints before the first hover point; 0 = no approach.",
                                  min=0)
    approach_from: Literal["origin", "first"] = option(
        "origin", "Approach from above mapping.origin (as the MATLAB coins example) or above the first trace point.")
    project: Literal["none", "along", "wrap"] = option(
        "none", "Put the drawing onto surface (kind sphere, cylinder, mesh): along, each point moved along "
                "mapping.project_direction onto it; wrap, the plane rolled onto a cylinder's side by arc length.")
    project_direction: Optional[tuple[float, ...]] = option(
        None, "World direction of mapping.project = along (unit vector; default: the tool axis).", length=3)
    tool_axis: Literal["fixed", "normal"] = option(
        "fixed", "On a projected drawing: fixed, the tool orientation of the mapping; normal, the tool axis turned "
                 "onto the surface normal at each point (the least rotation from the fixed orientation).")
    tool_cone: float = option(60.0, "Points whose surface normal leans more than this (deg) from the fixed tool "
                                    "axis are reported as facing away.", min=0, max=90)

    def __post_init__(self) -> None:
        u, v = self.u_axis, self.v_axis
        for name, axis in (("u_axis", u), ("v_axis", v)):
            if abs(math.sqrt(sum(c * c for c in axis)) - 1.0) > 1e-6:
                raise ValueError(f"{name} {list(axis)} must be a unit vector")
        if abs(sum(a * b for a, b in zip(u, v))) > 1e-6:
            raise ValueError(f"u_axis {list(u)} and v_axis {list(v)} must be perpendicular")
        if self.tool_quat is not None and not math.isclose(math.sqrt(sum(c * c for c in self.tool_quat)), 1.0,
                                                           abs_tol=1e-6):
            raise ValueError(f"tool_quat {list(self.tool_quat)} must be a unit quaternion [w, x, y, z]")


@dataclass(frozen=True)
class IKConfig:
    """Inverse kinematics along the path (mink's FrameTask + PostureTask + ConfigurationLimit)."""

    weights: tuple[float, ...] = option(
        (1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
        "MATLAB inverseKinematics weights [rot_x rot_y rot_z pos_x pos_y pos_z] (tool frame).",
        min=0, length=6)
    orientation: Literal["full", "axis"] = option(
        "full", "full: the whole tool pose (6 DoF); axis: the tool axis along its target direction, roll free (5 DoF).")
    position_tolerance: float = option(1e-5, "A waypoint converges within this position residual (m).", min=0,
                                       exclusive_min=True)
    orientation_tolerance_deg: float = option(
        0.01, "... and within this orientation residual (degrees): angle to the target frame, or to the target "
              "axis in axis mode.", min=0, exclusive_min=True)
    max_iterations: int = option(100, "Iteration cap per waypoint; a waypoint not converged by then is unreachable.",
                                 min=1)
    lm_damping: float = option(1e-3, "Levenberg-Marquardt damping of the frame task (mink's lm_damping).", min=0,
                               max=1e6)
    posture_cost: float = option(1e-3, "Cost of the posture task pulling towards each waypoint's warm start.", min=0,
                                 max=1e6)
    head_pan: float = option(0.0, "head_pan angle (rad), held fixed; not part of the arm tasks.", min=-2 * math.pi,
                             max=2 * math.pi)
    on_unreachable: Literal["error", "skip"] = option(
        "error", "An unreachable waypoint (not converged, or in collision) is an error, or is reported and left out.")
    check_collisions: bool = option(True,
                                    "Treat a solution in which the robot touches itself or the scene as unreachable.")
    flip_threshold: float = option(
        0.2,
        "A joint step between consecutive solutions this much larger than the pose change asks for is a branch flip "
        "(rad).",
        min=0, exclusive_min=True)
    batched: bool = option(
        False, "Solve the path in vectorised passes (faster on long paths; the same branch and tolerances, the "
               "redundant joint may settle up to a few hundredths of a radian differently) instead of waypoint by "
               "waypoint.")
    compiled: bool = option(
        False, "Run the waypoint-by-waypoint solver's loop compiled with numba (the fast extra: pip install "
               "'sawyer-trace[fast]'): the same solutions to rounding, 15-25 times faster; the first run on a "
               "machine compiles it (about half a minute). Takes precedence over batched.")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Joint waypoints -> a timed trajectory within the joint velocity and acceleration limits."""

    kind: Literal["exact", "quintic", "cubic", "bspline"] = option(
        "exact", "exact: the tool on the path itself (IK along it, corners blended within corner_tolerance), timed "
                 "time-optimally within the joint, torque and tool-speed limits; quintic: minimum-jerk spline "
                 "through every waypoint; cubic: C2 cubic spline through every waypoint; bspline: waypoints as "
                 "B-spline control points (MATLAB's Polynomial Trajectory block).")
    bspline_degree: int = option(3, "Degree of the B-spline for kind = bspline.", min=2, max=7)
    trace_speed: float = option(0.05, "Tool speed on trace segments (m/s).", min=1e-6, max=100)
    travel_speed: float = option(0.15, "Tool speed on approach and travel segments (m/s).", min=1e-6,
                                 max=100)
    velocity_fraction: float = option(1.0, "Fraction of each joint's URDF velocity limit the trajectory may use.",
                                      min=1e-6, max=1)
    acceleration_limit: float = option(3.0, "Joint acceleration limit (rad/s^2), every arm joint.", min=1e-6,
                                       max=1e6)
    sample_rate: Optional[float] = option(
        None, "Rate plan.npz (sawyer-trace plan) is sampled at (Hz); default: the simulation rate, 1 / sim.timestep.",
        min=0, exclusive_min=True, max=1e5)
    # kind = "exact" (issue 22)
    corner_tolerance: float = option(
        2e-5, "kind = exact: a trace corner (a turn over 20 degrees, or a vertex of the drawn polyline) is passed on a "
              "blend within this distance of it (m), at the highest speed the limits allow; 0: the tool stops there.",
        min=0, max=0.1)
    corner_stop_angle: float = option(
        120.0, "kind = exact, with a jerk bound: a trace corner turning by more than this (deg) is passed at rest, "
               "whatever corner_tolerance: its blend would turn so tightly that the jerk bound lets the tool through "
               "it at hundredths of a mm/s (docs/planning.md); 175: only cusps.", min=20, max=175)
    travel_corner_stop_angle: float = option(
        60.0, "kind = exact, with a jerk bound: the same for the corners of approach and travel segments (pen up), "
              "which may stop: "
              "a pen lifted at a glyph's end turns there by 90 degrees, on a blend cut short by the hover's "
              "length (deg).", min=20, max=175)
    travel_corner_tolerance: float = option(
        0.002, "kind = exact: the same for the corners of approach and travel segments (pen up) (m).", min=0, max=0.1)
    torque_fraction: float = option(
        0.9, "kind = exact: fraction of each joint's effort limit the planned inverse-dynamics torque may use; "
             "0: no torque limit.", min=0, max=1)
    jerk_limit: float = option(
        300.0, "kind = exact: joint jerk bound (rad/s^3), held on the sampled plan: the speed capped where the "
               "path's bending alone would pass it, the time-optimal profile smoothed in time; 0: none (the "
               "time-optimal, bang-bang acceleration).", min=0, max=1e7)


@dataclass(frozen=True)
class SupervisorConfig:
    """The waypoint supervisor (control.mode = "supervisor"), like the coins example's Stateflow chart."""

    position_tolerance: float = option(1e-4, "A waypoint is reached once the tool is this close to it (m).",
                                       min=0, exclusive_min=True)
    orientation_tolerance_deg: float = option(0.1, "... and its orientation this close (degrees).", min=0,
                                              exclusive_min=True)
    timeout: float = option(2.0, "Seconds the supervisor waits at a waypoint after its move before failing.",
                            min=0, exclusive_min=True)
    min_move_time: float = option(0.01, "Shortest move between two waypoints (s).", min=0, exclusive_min=True)


@dataclass(frozen=True)
class ControlConfig:
    """The joint controller and how it is driven."""

    mode: Literal["trajectory", "supervisor"] = option(
        "trajectory", "trajectory: follow the timed plan q(t); supervisor: move to each waypoint in turn and advance "
                      "once the tool is within tolerance of it.")
    law: Literal["feedforward_pd", "computed_torque"] = option(
        "feedforward_pd", "feedforward_pd: tau = ID(q_d, qd_d, qdd_d) + Kp e + Kd de (the coins example; PD in "
                          "MuJoCo's implicit actuators); computed_torque: tau = M(q)(qdd_d + Kp e + Kd de) + c(q, qd) "
                          "through mj_inverse every step (slower).")
    enabled: bool = option(True, "false: apply no torque at all (the arm falls under gravity).")
    feedforward: bool = option(True, "Apply the inverse-dynamics feed-forward (feedforward_pd only).")
    natural_frequency: float = option(20.0, "Closed-loop natural frequency of every joint (rad/s): Kp = w^2, "
                                            "Kd = 2 zeta w, scaled by the joint's inertia for feedforward_pd.",
                                      min=0, exclusive_min=True, max=1e5)
    damping_ratio: float = option(1.0, "Damping ratio zeta of every joint loop.", min=0, max=1e3)
    feedforward_interval: float = option(
        0.01, "Inverse dynamics of the plan is evaluated at this spacing (s) and interpolated linearly in between, "
              "with the knots' inertia times the steps' own acceleration change; the timestep evaluates it at every "
              "step.", min=0, exclusive_min=True)
    contact_force: float = option(
        2.0, "Normal force the pen presses with while drawing (N, along the surface normal at the contact; "
             "tool.kind = pen only); 0 = touch without pressing.", min=0)
    supervisor: SupervisorConfig = section(SupervisorConfig, "The waypoint supervisor.")


@dataclass(frozen=True)
class ToolConfig:
    """The tool at the right_hand frame: none (the bare flange traces in the air) or a spring-loaded felt-tip pen
    that touches the surface (see docs/drawing.md)."""

    kind: Literal["none", "pen"] = option(
        "none", "none: the right_hand frame is the traced point and the surface is visual only; pen: a felt-tip "
                "pen in a spring-loaded holder draws on a collision surface.")
    length: float = option(0.15, "Distance from the right_hand frame to the pen tip with the spring at its stop (m).",
                           min=0.03, max=0.5)
    holder_radius: float = option(0.015, "Radius of the pen holder, a cylinder at the right_hand frame (m).",
                                  min=0.002, max=0.05)
    holder_length: float = option(0.06, "Length of the pen holder along the tool axis (m).", min=0.005, max=0.2)
    holder_mass: float = option(0.12, "Mass of the holder, rigid with the last link (kg).", min=0, max=2)
    pen_radius: float = option(0.005, "Radius of the pen barrel, a capsule (m).", min=0.001, max=0.02)
    pen_mass: float = option(0.015, "Mass of the pen, the part that slides in the holder (kg).", min=0.001, max=0.5)
    tip_radius: float = option(0.0005, "Radius of the felt tip, a sphere (m).", min=0.0001, max=0.005)
    travel: float = option(0.008, "Spring travel of the holder: how far the pen can be pushed in (m).",
                           min=0.001, max=0.05)
    stiffness: float = option(300.0, "Spring stiffness of the holder (N/m).", min=1, max=1e5)
    damping: float = option(3.0, "Viscous damping of the pen's slide in the holder (N*s/m).", min=0, max=1e3)
    preload: float = option(0.5, "Spring force with the pen at its stop (N): the force needed to start pushing it in.",
                            min=0, max=50)
    friction: float = option(0.3, "Sliding friction coefficient of the tip on the surface (felt on paper); 0 = "
                                  "frictionless.", min=0, max=2)
    solref: tuple[float, ...] = option(
        (0.01, 0.7), "MuJoCo solref of the tip contact [time constant (s), damping ratio]: how soft the felt is.",
        min=0, length=2)
    solimp: tuple[float, ...] = option(
        (0.9, 0.9, 0.001, 0.5, 2.0), "MuJoCo solimp of the tip contact [dmin, dmax, width (m), midpoint, power].",
        min=0, length=5)
    ink_threshold: float = option(
        1.0, "The tip lays ink where it presses with at least this normal force (N); above the force the stop "
             "holds (preload + pen weight), so only a press the spring carries inks.", min=0, exclusive_min=True)
    max_force: float = option(5.0, "Steps with a normal force above this count as over the limit (N).",
                              min=0, exclusive_min=True)
    ramp_time: float = option(0.15, "Duration of the touch-down and lift-off force ramps (s).", min=0.005, max=5)
    standoff: float = option(0.0, "Plan the tip this far off the surface along its normal (m; > 0 above it: a dry "
                                  "run that must lay no ink).", min=-0.005, max=0.05)
    surface_contact: Literal["patch", "hfield", "sdf", "pieces"] = option(
        "pieces", "How the tip meets a curved surface (the membrane): pieces, the fixed solid under the surface as "
                  "convex pieces surface.piece_size wide; patch, a plane kept tangent to the analytic surface at "
                  "the planned contact point every step (it moves: a plan that misses the surface still finds it); "
                  "hfield, the collision height field itself (its cell edges drag a sliding tip, see "
                  "docs/drawing.md); sdf, the fixed solid through MuJoCo's octree SDF (surface.sdf_depth).")
    impratio: float = option(
        1.0, "MuJoCo's option.impratio: the friction-to-normal impedance ratio of the tip's contacts (MuJoCo's "
             "default 1; docs/drawing.md measures others on the membrane's pieces).", min=0, exclusive_min=True,
        max=100)
    ink_width: float = option(0.0008, "Width of the ink line in ink.png and the video (m).", min=0,
                              exclusive_min=True, max=0.01)
    ink_pixel: float = option(0.0002, "Pixel size of ink.png for sources without an image: membrane and shapes (m).",
                              min=1e-5, max=0.01)

    def __post_init__(self) -> None:
        if self.holder_length >= self.length:
            raise ValueError(f"holder_length {self.holder_length} must be shorter than length {self.length}")
        if self.solref[0] <= 0:
            raise ValueError(f"solref {list(self.solref)}: the time constant must be > 0")
        if not (0 < self.solimp[0] <= self.solimp[1] < 1):
            raise ValueError(f"solimp {list(self.solimp)}: need 0 < dmin <= dmax < 1")


@dataclass(frozen=True)
class SurfaceConfig:
    """The surface the pen draws on. ``auto``: the board under the drawing (a plane) or the membrane itself;
    ``sphere`` and ``cylinder``: a fixed analytic solid; ``mesh``: your own part from an STL, OBJ or PLY file.
    A part is placed by ``position`` and ``euler_zyx`` (its local z: a cylinder's axis)."""

    kind: Literal["auto", "sphere", "cylinder", "mesh"] = option(
        "auto", "auto: a board under the drawing, or the membrane; sphere, cylinder: a fixed solid of radius "
                "surface.radius; mesh: the part in surface.mesh.")
    position: tuple[float, ...] = option((0.6, 0.0, 0.1), "World position of the part's origin (m): a sphere's "
                                                           "or a cylinder's centre, a mesh's own origin.", length=3)
    euler_zyx: tuple[float, ...] = option((0.0, 0.0, 0.0), "The part's orientation as ZYX Euler angles [z, y, x] "
                                                           "(rad); a cylinder's axis is its local z.", length=3)
    radius: float = option(0.1, "Radius of the sphere or the cylinder (m).", min=0.005, max=2.0)
    length: float = option(0.2, "Length of the cylinder along its axis (m).", min=0.005, max=2.0)
    mesh: Optional[str] = option(None, "The part's mesh file (STL, OBJ or PLY; kind = mesh), in metres before "
                                       "surface.scale.", path=True)
    scale: float = option(1.0, "Scale applied to the mesh's coordinates (0.001 for a file in millimetres).",
                          min=0, exclusive_min=True)
    collision: Literal["auto", "primitive", "hull", "convex", "sdf"] = option(
        "auto", "How MuJoCo collides the tip with the part: primitive (sphere, cylinder: exact), hull (the mesh's "
                "convex hull: exact for a convex part), convex (the mesh split into convex pieces with coacd, cached), "
                "sdf (MuJoCo's octree signed distance of the mesh); auto: primitive for a sphere or cylinder, hull "
                "for a convex mesh, else convex. See docs/drawing.md for the measured accuracy of each.")
    mesh_sections: int = option(512, "Facets around a generated sphere or cylinder mesh (collision = hull or sdf).",
                                min=16, max=4096)
    max_faces: int = option(200000, "A mesh with more faces is refused (convex decomposition would take too long).",
                            min=4)
    convex_threshold: float = option(0.02, "coacd's concavity threshold for collision = convex (smaller: more, "
                                           "tighter pieces).", min=0.001, max=1.0)
    sdf_depth: int = option(8, "Octree depth of collision = sdf.", min=3, max=11)
    table: bool = option(False, "Stand the part on a table (seen in the video, no contacts).")
    piece_size: float = option(0.01, "Largest width of the membrane's convex pieces (tool.surface_contact = "
                                     "pieces; m).", min=0.001, max=0.05)
    piece_tolerance: float = option(
        1e-5, "Cells of the membrane's convex pieces that a stroke runs over are split (in two along x, three along "
              "y) while the top of their hull lies more than this (m) above or below the analytic surface "
              "(tool.surface_contact = \"pieces\").", min=0, exclusive_min=True)
    piece_solimp: tuple[float, ...] = option(
        (0.8, 0.99, 0.0001, 0.5, 2.0), "MuJoCo solimp of the tip's contacts with the membrane's convex pieces "
                                       "[dmin, dmax, width (m), midpoint, power] (their solref and friction are "
                                       "the tool's): a soft first touch, stiff within 0.1 mm, so that the tip "
                                       "stays on two pieces that share it at a seam (docs/drawing.md).", min=0,
        length=5)
    cache_dir: Optional[str] = option(
        None, "Folder of the prepared-part cache (convex pieces by the mesh's content hash); default "
              "$SAWYER_TRACE_CACHE or ~/.cache/sawyer-trace/parts.")

    def __post_init__(self) -> None:
        if self.kind == "mesh" and self.mesh is None:
            raise ValueError("kind = mesh needs surface.mesh, the part's STL, OBJ or PLY file")
        if self.collision == "primitive" and self.kind not in ("sphere", "cylinder"):
            raise ValueError(f"collision = primitive is for a sphere or a cylinder, not kind = {self.kind}")
        if not (0 < self.piece_solimp[0] <= self.piece_solimp[1] < 1):
            raise ValueError(f"piece_solimp {list(self.piece_solimp)}: need 0 < dmin <= dmax < 1")


@dataclass(frozen=True)
class SimConfig:
    """The physics: MuJoCo steps the full rigid-body dynamics, gravity and contacts on."""

    timestep: float = option(0.001, "Simulation timestep (s).", min=1e-5, max=0.01)
    settle_time: float = option(0.5, "Seconds simulated after the plan ends, holding its last configuration.", min=0)
    chunk_steps: int = option(1000, "Steps simulated per call into MuJoCo between progress and event updates.",
                              min=1)
    joint_damping: float = option(0.0, "Viscous damping added to every joint (N*m*s/rad).", min=0, max=1e6)
    armature: float = option(0.0, "Rotor inertia added to every joint (kg*m^2).", min=0, max=1e3)
    max_time: float = option(600.0, "A run longer than this (simulated s) is stopped as failed.", min=0,
                             exclusive_min=True)


@dataclass(frozen=True)
class RobotConfig:
    """The robot: the embedded Sawyer, or a URDF or MJCF of your own, and its profile's entries.

    Unset keys keep the embedded Sawyer's profile (``assets/sawyer/profile.toml``): end-effector site
    ``right_hand``, arm joints ``right_j0..6``, its neutral pose as home.
    """

    urdf: Optional[str] = option(
        None, "URDF file of the robot (e.g. sawyer_description's urdf/sawyer.urdf); default: the embedded Sawyer.",
        path=True)
    mjcf: Optional[str] = option(
        None, "MJCF file of the robot instead (one written by sawyer-trace convert, or MuJoCo Menagerie's); "
              "exclusive with urdf.", path=True)
    packages: Optional[tuple[str, ...]] = option(
        None, "ROS packages the URDF's package:// mesh URIs name, as NAME=DIR items (a comma-separated string "
              "works with --set); searched before ROS_PACKAGE_PATH.", packages=True)
    ee_site: Optional[str] = option(None, "End-effector site the IK, controller and metrics follow (default: the "
                                          "profile's, right_hand).")
    arm_joints: Optional[tuple[str, ...]] = option(
        None, "Joints the IK moves (default: the profile's, right_j0..right_j6); other joints are held.")
    home: Optional[tuple[float, ...]] = option(
        None, "Home pose every plan starts from: one angle (rad) per arm joint, in arm_joints order "
              "(default: the profile's neutral pose).")

    def __post_init__(self) -> None:
        if self.urdf is not None and self.mjcf is not None:
            raise ValueError("give robot.urdf or robot.mjcf, not both")
        if self.home is not None and self.arm_joints is not None and len(self.home) != len(self.arm_joints):
            raise ValueError(f"home has {len(self.home)} angles for {len(self.arm_joints)} arm joints")

    def package_map(self) -> dict[str, str]:
        """``packages`` as ``{NAME: DIR}`` (folders made absolute and checked by the validator)."""
        return dict(item.split("=", 1) for item in (self.packages or ()))

    def profile(self, base: Any, *, source: str | None = None) -> Any:
        """``base`` (a :class:`~sawyer_trace.model.profile.RobotProfile`) with this section's entries applied."""
        arm = self.arm_joints if self.arm_joints is not None else base.arm_joints
        home = None
        if self.home is not None:
            if len(self.home) != len(arm):
                raise UserError(f"{len(self.home)} angles given for the {len(arm)} arm joints {', '.join(arm)}",
                                file=source, field="robot.home")
            home = {**base.home, **dict(zip(arm, self.home))}
        held = None
        if self.arm_joints is not None:  # a joint of the base profile's held ones that is now an arm joint moves
            held = {k: v for k, v in base.held.items() if k not in self.arm_joints}
        return base.replace(ee_site=self.ee_site, arm_joints=self.arm_joints, home=home, held=held)


@dataclass(frozen=True)
class Scenario:
    """A whole run: where the shape comes from and how each stage treats it."""

    name: str = option("scenario", "A short name for the run, used in titles and file metadata.")
    source: SourceConfig = section(SourceConfig, "Where the shape comes from.")
    mapping: MappingConfig = section(MappingConfig,
                                     "Pixel -> world mapping, tool orientation, approach and lift points.")
    ik: IKConfig = section(IKConfig, "Inverse kinematics along the path.")
    trajectory: TrajectoryConfig = section(TrajectoryConfig, "Timing and interpolation of the joint trajectory.")
    output: OutputConfig = section(OutputConfig, "What a run records: run.mcap, video.mp4, plots.")
    control: ControlConfig = section(ControlConfig, "The joint controller and how it is driven.")
    tool: ToolConfig = section(ToolConfig, "The tool at right_hand: none, or a spring-loaded pen that draws.")
    sim: SimConfig = section(SimConfig, "The physics simulation.")
    robot: RobotConfig = section(RobotConfig, "The robot: embedded Sawyer, your URDF or MJCF, its profile.")
    surface: SurfaceConfig = section(SurfaceConfig, "The surface the pen draws on: board, sphere, cylinder, mesh.")
