"""``plots/``: PNG figures of a run (matplotlib, no display needed).

* ``path_xy.png`` (image, parametric and CSV shapes): the reference boundaries
  against the traced end-effector path, in the plane of the shape (world x, y
  when that plane is horizontal, as the coins example's "X Y Plot");
* ``surface_3d.png`` (the membrane): the surface and the end-effector path in 3-D;
* ``tracking_error.png``: |end effector - reference pose| (mm) over time,
  the reference being the forward kinematics of the controller's q_ref;
* ``joint_torques.png``: every joint's torque (N·m) over time with its effort limits.

The figure builders (:func:`plot_xy`, :func:`plot_surface`, :func:`plot_tracking_error`,
:func:`plot_joint_torques`) take plain arrays and return the matplotlib
``Figure``, so they can be used from a notebook; :class:`PlotRecorder`
collects the arrays during a run and writes the files. The figures are made
with :class:`matplotlib.figure.Figure` directly, not through pyplot: importing
this module leaves the notebook's or the user's backend alone, and no figure
is registered with pyplot (none to close).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sawyer_trace.atomic import atomic_path
from sawyer_trace.plan import trace_steps
from sawyer_trace.record.sampling import ArcSelector, RateSelector
from sawyer_trace.reference import PolylineReference, SurfaceReference
from sawyer_trace.scenario import Scenario
from sawyer_trace.sim import SimContext, SimSubscriber, StateChunk

#: Colours: the traced path, the rest of the end-effector path, the reference shape.
TRACED_COLOUR = "#d62728"
TRAVEL_COLOUR = "#9a9a9a"
REFERENCE_COLOUR = "#1f5fbf"
#: Rate of the time series kept for plots (Hz) and spacing of the path points kept (m).
SERIES_RATE = 200.0
PATH_SPACING = 0.0005
DPI = 110


def _figure(**kwargs) -> Figure:
    """A figure on an Agg canvas of its own (pyplot and its backend are not involved)."""
    fig = Figure(dpi=DPI, **kwargs)
    FigureCanvasAgg(fig)
    return fig


def plane_axes(u_axis, v_axis) -> tuple[np.ndarray, np.ndarray, tuple[str, str]]:
    """The two in-plane directions a path is plotted along and their labels: world x and y when the
    plane ``u_axis x v_axis`` is horizontal (|n_z| > 0.99), else ``u_axis`` and ``v_axis``."""
    u, v = np.asarray(u_axis, dtype=float), np.asarray(v_axis, dtype=float)
    normal = np.cross(u, v)
    if abs(normal[2]) > 0.99:
        return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), ("x (m, world)", "y (m, world)")
    return u, v, ("along mapping.u_axis (m)", "along mapping.v_axis (m)")


def runs_of(mask: np.ndarray) -> list[slice]:
    """Contiguous runs of True in ``mask`` as slices."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2])]


def plot_xy(boundaries, closed, path: np.ndarray, traced: np.ndarray, axes=None, title: str = ""):
    """Reference ``boundaries`` (list of ``(M, 3)`` m, ``closed`` flags) against the end-effector
    ``path`` ``(K, 3)``; ``traced`` ``(K,)`` bool marks the points taken while tracing a boundary.
    ``axes`` = ``(a, b, labels)`` from :func:`plane_axes`."""
    a, b, labels = axes if axes is not None else plane_axes((1, 0, 0), (0, 1, 0))
    fig = _figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    path = np.asarray(path, dtype=float)
    ax.plot(path @ a, path @ b, color=TRAVEL_COLOUR, lw=0.8, label="end effector (travel)", zorder=1)
    for i, (line, is_closed) in enumerate(zip(boundaries, closed)):
        line = np.asarray(line, dtype=float)
        if is_closed:
            line = np.vstack([line, line[:1]])
        ax.plot(line @ a, line @ b, color=REFERENCE_COLOUR, lw=2.4, label="boundaries" if i == 0 else None, zorder=2)
    for i, run in enumerate(runs_of(traced)):
        piece = path[run]
        ax.plot(piece @ a, piece @ b, color=TRACED_COLOUR, lw=1.0, label="traced path" if i == 0 else None, zorder=3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "X-Y plot: boundaries and traced path")
    fig.tight_layout()
    return fig


def plot_surface(grid_x, grid_y, grid_z, path: np.ndarray, traced: np.ndarray, title: str = ""):
    """The surface (2-D grids, m; NaN outside it) with the end-effector ``path`` ``(K, 3)`` in 3-D."""
    fig = _figure(figsize=(7.0, 5.6))
    ax = fig.add_subplot(projection="3d")
    z = np.ma.masked_invalid(np.asarray(grid_z, dtype=float))
    ax.plot_surface(grid_x, grid_y, z, cmap="viridis", alpha=0.55, linewidth=0, antialiased=True, rstride=1, cstride=1)
    path = np.asarray(path, dtype=float)
    ax.plot(path[:, 0], path[:, 1], path[:, 2], color=TRAVEL_COLOUR, lw=0.8, label="end effector (travel)")
    for i, run in enumerate(runs_of(traced)):
        piece = path[run]
        ax.plot(piece[:, 0], piece[:, 1], piece[:, 2], color=TRACED_COLOUR, lw=1.6,
                label="traced path" if i == 0 else None)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or "Surface and end-effector path")
    fig.tight_layout()
    return fig


def plot_tracking_error(time: np.ndarray, error: np.ndarray, traced: np.ndarray, title: str = ""):
    """|end effector - reference| (``error`` m, plotted in mm) over ``time`` (s); tracing shaded."""
    fig = _figure(figsize=(8.0, 3.8))
    ax = fig.subplots()
    time = np.asarray(time, dtype=float)
    for run in runs_of(traced):
        ax.axvspan(time[run.start], time[run.stop - 1], color="#2ca02c", alpha=0.08, lw=0)
    ax.plot(time, np.asarray(error) * 1e3, color="#1f77b4", lw=1.0)
    ax.set_xlabel("simulation time (s)")
    ax.set_ylabel("tracking error (mm)")
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_title(title or "End-effector tracking error (shaded: tracing)")
    fig.tight_layout()
    return fig


def plot_joint_torques(time: np.ndarray, torque: np.ndarray, names, limits, title: str = ""):
    """Each joint's torque (N·m) over ``time`` (s), one panel a joint, effort limits dashed."""
    names = list(names)
    cols = 2
    rows = (len(names) + cols - 1) // cols
    fig = _figure(figsize=(9.0, 1.7 * rows + 0.6))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    torque = np.asarray(torque, dtype=float)
    for j, name in enumerate(names):
        ax = axes[j // cols][j % cols]
        ax.plot(time, torque[:, j], color="#9467bd", lw=0.9)
        if np.isfinite(limits[j]):
            for sign in (-1, 1):
                ax.axhline(sign * limits[j], color="#d62728", lw=0.7, ls="--")
        ax.set_ylabel(f"{name}\n(N·m)", fontsize=8)
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.tick_params(labelsize=7)
    for j in range(len(names), rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("simulation time (s)")
    fig.suptitle(title or "Joint torques (dashed: effort limits)")
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG atomically (the figure is not registered with pyplot: nothing to release)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


@dataclass
class _Series:
    time: list
    error: list
    torque: list
    traced: list


class PlotRecorder(SimSubscriber):
    """A simulation subscriber that keeps what the plots need and writes them on :meth:`close`.

    Time series are kept at :data:`SERIES_RATE`, the path every :data:`PATH_SPACING` m.
    """

    def __init__(self, out_dir: str | Path, scenario: Scenario):
        self.out_dir = Path(out_dir)
        self.scenario = scenario
        self._started = False

    def on_start(self, context: SimContext) -> None:
        self._started = True
        robot = context.robot
        self._names = list(robot.joint_names)
        self._limits = np.asarray(robot.effort_limits, dtype=float)
        self._plan = context.plan
        self._task_path = context.plan.task_path
        self._series_rows = RateSelector(SERIES_RATE)
        self._path_rows = ArcSelector(PATH_SPACING)
        self._series = _Series([], [], [], [])
        self._path: list[np.ndarray] = []
        self._path_traced: list[np.ndarray] = []

    def on_chunk(self, chunk: StateChunk) -> None:
        if not self._started or not len(chunk):
            return
        traced = trace_steps(self._plan, chunk.waypoint)  # steps running along a traced boundary
        rows = self._path_rows.select(chunk.ee_pos)
        self._path.append(chunk.ee_pos[rows])
        self._path_traced.append(traced[rows])
        rows = self._series_rows.select(chunk.time)
        s = self._series
        s.time.append(chunk.time[rows])
        s.error.append(np.linalg.norm(chunk.ee_pos[rows] - chunk.ref_ee_pos[rows], axis=1))
        s.torque.append(chunk.torque[rows])
        s.traced.append(traced[rows])

    def arrays(self) -> dict[str, np.ndarray]:
        """What was kept: ``path`` (K, 3) m and ``path_traced`` (K,); ``time`` (T,) s, ``error`` (T,) m,
        ``torque`` (T, nu) N·m, ``traced`` (T,)."""
        s = self._series

        def cat(parts, shape):
            return np.concatenate(parts) if parts else np.zeros(shape)

        return {"path": cat(self._path, (0, 3)), "path_traced": cat(self._path_traced, (0,)).astype(bool),
                "time": cat(s.time, (0,)), "error": cat(s.error, (0,)), "torque": cat(s.torque, (0, len(self._names))),
                "traced": cat(s.traced, (0,)).astype(bool)}

    def figures(self) -> dict[str, Figure]:
        """The figures of this run by file name."""
        data = self.arrays()
        name = self.scenario.name
        figures = {}
        reference = self._task_path.reference
        if isinstance(reference, PolylineReference) and reference.boundaries:
            axes = plane_axes(self.scenario.mapping.u_axis, self.scenario.mapping.v_axis)
            figures["path_xy.png"] = plot_xy(reference.boundaries, reference.closed, data["path"], data["path_traced"],
                                             axes, title=f"{name}: boundaries and traced path")
        elif isinstance(reference, SurfaceReference):
            figures["surface_3d.png"] = plot_surface(reference.grid_x, reference.grid_y, reference.grid_z, data["path"],
                                                     data["path_traced"],
                                                     title=f"{name}: surface and end-effector path")
        figures["tracking_error.png"] = plot_tracking_error(data["time"], data["error"], data["traced"],
                                                            title=f"{name}: end-effector tracking error")
        figures["joint_torques.png"] = plot_joint_torques(data["time"], data["torque"], self._names, self._limits,
                                                          title=f"{name}: joint torques (dashed: effort limits)")
        return figures

    def close(self, summary: Mapping[str, Any] | None) -> list[Path]:
        """Write the PNGs into the plots folder (none when the run never produced a sample)."""
        if not self._started or not sum(len(t) for t in self._series.time):
            return []
        figures = self.figures()  # plain Figures, not registered with pyplot: nothing stays open
        return [save_figure(fig, self.out_dir / file) for file, fig in figures.items()]
