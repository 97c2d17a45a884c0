"""The stepping loop: MuJoCo integrates the full dynamics while the controller follows the plan.

Two ways to drive the controller, as the two reference examples do:

* **trajectory** mode follows the timed plan q(t) (the membrane example);
* **supervisor** mode (the coins example's Stateflow chart) makes the
  current waypoint the target: a minimum-jerk move from the previous
  waypoint's joint solution to this one's, then it holds there until the
  tool is within the position and orientation tolerance of the waypoint,
  and only then moves on; a waypoint not reached ``timeout`` seconds after its
  move fails the run, naming it. The reference is smooth everywhere: every
  move starts and ends at rest.

With the ``feedforward_pd`` law the steps between updates run in C through
``mujoco.rollout`` (chunks of ``sim.chunk_steps`` steps, or one supervisor
move); ``computed_torque`` steps in Python, one ``mj_inverse`` per step.
After each chunk the loop checks for non-finite states and MuJoCo warnings
(either stops the run, keeping what was recorded), emits events and hands
the chunk to every subscriber (see :mod:`sawyer_trace.sim.types`).

In trajectory mode the loop may simulate the next chunks on a second thread
while the subscribers take the current one (``pipeline``, on by default; the
same results either way); a sweep's worker processes turn it off, their pool
fills the cores already.

:func:`simulate` knows nothing about files: recorders subscribe to it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import itertools
import math
import queue
import threading
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout

from sawyer_trace.control import InverseDynamics, Plant, computed_torque, feedforward_controls
from sawyer_trace.kinematics import site_pose_quats
from sawyer_trace.plan import Plan, Waypoints
from sawyer_trace.rotations import quat_angles
from sawyer_trace.scenario import ControlConfig, SimConfig
from sawyer_trace.sim.chunks import ChunkPlan, ChunkResult, ContactSensors, Reference
from sawyer_trace.sim.feedforward import Feedforward
from sawyer_trace.sim.types import SimContext, SimEvent, SimOutcome, SimSubscriber, StateChunk
from sawyer_trace.trajectory import JointTrajectory

__all__ = ["Simulation", "SimulationError", "TrajectoryEvents", "simulate"]


#: The fewest prepared chunks the simulation thread may run ahead of the loop's thread (see Simulation._ahead);
#: it may run a whole group ahead, where a group holds more.
AHEAD = 3

#: The most chunks of trajectory mode prepared together (their reference, its forward kinematics and the
#: feed-forward's knots computed in one call each), and the most steps they may hold: eight chunks of the
#: default 1000 steps, one chunk where chunks are longer (the memory held stays bounded).
PREPARE_GROUP = 8
PREPARE_ROWS = 8000


class SimulationError(Exception):
    """The physics went wrong (non-finite state, a MuJoCo warning) or the supervisor gave up."""


class TrajectoryEvents:
    """Waypoint and trace-segment events of trajectory mode: a waypoint is reached at its planned time."""

    def __init__(self, loop: Simulation, wp: Waypoints):
        self.loop = loop
        self.wp = wp
        self.passed = 0
        self.starts = {first: seg for seg, first, _ in wp.trace_bounds()}
        self.ends = {last: seg for seg, _, last in wp.trace_bounds()}

    def after(self, chunk: StateChunk) -> None:
        """Emit the events of the waypoints whose planned time falls in ``chunk`` (times increase), each at
        the chunk's first step not before it, with the end effector's distance from the waypoint then
        (``sqrt(d·d)``, as ``np.linalg.norm`` computes it)."""
        wp = self.wp
        first = self.passed
        end = int(np.searchsorted(wp.time, chunk.time[-1] + 1e-12, side="right"))
        if end <= first:
            return
        rows = np.searchsorted(chunk.time, wp.time[first:end] - 1e-12)
        gaps = chunk.ee_pos[rows] - wp.position[first:end]
        for i, t, gap, index in zip(range(first, end), chunk.time[rows].tolist(), gaps, wp.index[first:end].tolist()):
            if i in self.ends:
                self.loop.emit(t, "segment_end", segment=self.ends[i])
            self.loop.emit(t, "waypoint_reached", waypoint=index, error_mm=math.sqrt(gap.dot(gap)) * 1e3)
            self.loop.reached += 1
            if i in self.starts:
                self.loop.emit(t, "segment_start", segment=self.starts[i])
            self.passed += 1


class Simulation:
    """Steps ``plant`` along a reference and feeds the subscribers. Use :func:`simulate`."""

    def __init__(self, plant: Plant, waypoints: Waypoints, control: ControlConfig, sim: SimConfig,
                 velocity_limits: np.ndarray, acceleration_limits: np.ndarray,
                 subscribers: Sequence[SimSubscriber] = (), *, ee_site: str, pipeline: bool = True):
        self.plant = plant
        self.model = plant.model
        if plant.reference_pose is not None:  # the pen: a waypoint is where its tip should be (on the surface)
            waypoints = dataclasses.replace(waypoints, position=plant.reference_pose(waypoints.q)[0])
        self.waypoints = waypoints
        self.control = control
        self.sim = sim
        self.vmax = np.asarray(velocity_limits, dtype=float)
        self.amax = np.asarray(acceleration_limits, dtype=float)
        self.subscribers = list(subscribers)
        self.ee_site = ee_site
        self.pipeline = pipeline  # trajectory mode: simulate ahead on a second thread (see run_trajectory)
        self.messages: list[str] = []  # MuJoCo's warning texts, collected by simulate()
        qpos_index, dof_index = plant.qpos_index, plant.dof_index
        assert qpos_index is not None and dof_index is not None  # Plant.__post_init__ sets both
        self.nq = len(qpos_index)  # the controlled joints (the pen's slide is not one)
        self.h = plant.timestep
        self.data = mujoco.MjData(self.model)
        self.feedforward = Feedforward(plant, control.feedforward_interval,
                                       control.enabled and control.feedforward and plant.law == "feedforward_pd")
        self.inverse = InverseDynamics(plant)
        self.state = plant.state(waypoints.q[0])
        self.step = 0
        self.reached = 0  # waypoints reached so far (trajectory mode: passed at their planned time)
        self._was_saturated = False
        self._qpos_slice = 1 + qpos_index
        self._qvel_slice = 1 + self.model.nq + dof_index
        self._contact = ContactSensors(self.model) if plant.contact is not None else None
        self._control_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        if plant.patch_pose is not None:  # controls carry the mocap contact patch's pose after the actuators
            self._control_spec |= int(mujoco.mjtState.mjSTATE_MOCAP_POS) | int(mujoco.mjtState.mjSTATE_MOCAP_QUAT)

    # ------------------------------------------------------------------ events, subscribers, the outcome

    def emit(self, time: float, kind: str, **detail) -> None:
        event = SimEvent(time=float(time), kind=kind, detail=detail)
        for s in self.subscribers:
            s.on_event(event)

    def outcome(self, ok: bool, reason: str = "") -> SimOutcome:
        """How the run ended, now: ``ok`` or ``reason``, with the steps simulated and the waypoints reached."""
        return SimOutcome(ok=ok, steps=self.step, time=self.step * self.h, reason=reason, reached=self.reached)

    # ------------------------------------------------------------------ one chunk of steps

    def prepare(self, reference: Reference, first_step: int, count: int, target: np.ndarray, *,
                sample: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                pose: tuple[np.ndarray, np.ndarray] | None = None) -> ChunkPlan:
        """The reference and the controls of ``count`` steps from ``first_step`` (needs no simulation state).

        ``sample`` (q, q̇, q̈) and ``pose`` (the end-effector's reference position and quaternion), when
        given, are ``reference`` and its forward kinematics at those steps, already computed (see
        :meth:`prepare_group`)."""
        t = (first_step + np.arange(count)) * self.h
        q_ref, qd_ref, qdd_ref = reference(t) if sample is None else sample
        controls = None
        if not self.control.enabled:
            controls = np.zeros((count, self.model.nu))
        elif self.plant.law == "feedforward_pd":
            if self.control.feedforward:
                tau_ff = self.feedforward(reference, t, self.nq, qdd=qdd_ref)
                controls = feedforward_controls(self.plant, q_ref, qd_ref, qdd_ref, tau_ff)
            else:  # PD alone: no inverse dynamics, no acceleration feed-forward
                controls = np.zeros((count, self.model.nu))
                controls[:, self.plant.motor] = self.plant.gains.kd * qd_ref
                controls[:, self.plant.servo] = q_ref
        if pose is not None:
            ref_pos, ref_quat = pose
        elif self.plant.reference_pose is not None:
            ref_pos, ref_quat = self.plant.reference_pose(q_ref)
        else:
            ref_pos, ref_quat = site_pose_quats(self.model, q_ref, self.ee_site)
        if self.plant.patch_pose is not None and controls is not None:  # the pen's contact patch, every step
            controls = np.hstack([controls, *self.plant.patch_pose(q_ref)])
        return ChunkPlan(t=t, q_ref=q_ref, qd_ref=qd_ref, qdd_ref=qdd_ref, controls=controls, target=target,
                          ref_ee_pos=ref_pos, ref_ee_quat=ref_quat)

    def prepare_group(self, reference: Reference, first_step: int, counts: Sequence[int],
                      targets: Sequence[np.ndarray]) -> list[ChunkPlan]:
        """:meth:`prepare` for consecutive chunks of ``counts`` steps from ``first_step``, with the reference
        and its forward kinematics evaluated for all of them in one call each (numpy's overhead per call is
        then paid once, not per chunk), and so are the feed-forward's knots. All are computed row by row
        (knot by knot), so every chunk gets the same bits as prepared alone; the interpolation of the
        feed-forward and the controls are still computed chunk by chunk."""
        bounds = np.cumsum([0, *counts]).tolist()
        t = (first_step + np.arange(bounds[-1])) * self.h
        q_ref, qd_ref, qdd_ref = reference(t)
        pose = None
        if self.plant.reference_pose is None:  # the pen's traced point is left to prepare()
            pose = site_pose_quats(self.model, q_ref, self.ee_site)
        self.feedforward.prefetch(reference, t, self.nq)
        plans = []
        for a, b, target in zip(bounds[:-1], bounds[1:], targets):
            rows = slice(a, b)
            plans.append(self.prepare(reference, first_step + a, b - a, target,
                                      sample=(q_ref[rows], qd_ref[rows], qdd_ref[rows]),
                                      pose=None if pose is None else (pose[0][rows], pose[1][rows])))
        return plans

    def execute(self, plan: ChunkPlan, initial: np.ndarray) -> ChunkResult:
        """Simulate a prepared chunk from the state ``initial`` (see :class:`ChunkResult`).

        Rows are the states *before* each step, so they pair with the sensors of that step.
        """
        heard = len(self.messages)
        if plan.controls is None:
            qpos, qvel, sensors, final, model_qpos = self._step_computed_torque(initial, plan.q_ref, plan.qd_ref,
                                                                                plan.qdd_ref)
        else:
            states, sensors = rollout.rollout(self.model, self.data, initial, plan.controls[None],
                                              control_spec=self._control_spec)
            sensors = sensors[0]
            qpos, qvel, final, model_qpos = self.rollout_rows(initial, states[0])
        # read here, on the thread that stepped, before the next chunk reuses self.data
        numbers = self.data.warning.number
        warnings = [(mujoco.mjtWarning(i).name, int(numbers[i])) for i in np.flatnonzero(numbers)]
        return ChunkResult(qpos, qvel, sensors, final, warnings, self.messages[heard:], model_qpos)

    def rollout_rows(self, initial: np.ndarray, states: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A chunk ``mujoco.rollout`` stepped from ``initial``, its ``states`` (K, nstate) those *after* each
        step: ``qpos``, ``qvel`` and ``model_qpos`` of the states *before* each step, and the final state."""
        before = np.vstack([initial[None], states[:-1]])
        return (before[:, self._qpos_slice], before[:, self._qvel_slice], states[-1].copy(),
                before[:, 1:1 + self.model.nq])

    def finish(self, plan: ChunkPlan, result: ChunkResult) -> StateChunk:
        """Hand a simulated chunk to the subscribers, emit its saturation events, check its health."""
        qpos, qvel, sensors, model_qpos = result.qpos, result.qvel, result.sensors, result.model_qpos
        self.state = result.final
        torque = sensors[:, self.plant.torque]
        saturated = np.any(np.abs(torque) >= self.plant.effort_limits * (1 - 1e-9), axis=1)
        target = plan.target
        chunk = StateChunk(
            time=plan.t, qpos=qpos, qvel=qvel, torque=torque, q_ref=plan.q_ref, qd_ref=plan.qd_ref,
            ee_pos=sensors[:, self.plant.ee_pos], ee_quat=sensors[:, self.plant.ee_quat],
            target_pos=self.waypoints.position[target], target_quat=self.waypoints.quat[target],
            waypoint=self.waypoints.index[target], saturated=saturated,
            ref_ee_pos=plan.ref_ee_pos, ref_ee_quat=plan.ref_ee_quat,
            **(self._contact.fields(sensors, model_qpos) if self._contact is not None else {}))
        self._saturation_events(chunk)
        self.step += len(plan.t)
        self._check_health(chunk, result.warnings, result.messages)
        for s in self.subscribers:
            s.on_chunk(chunk)
        return chunk

    def run_chunk(self, reference: Reference, count: int, target: np.ndarray) -> StateChunk:
        """Prepare, simulate and finish ``count`` steps from the current state (no pipelining)."""
        plan = self.prepare(reference, self.step, count, target)
        return self.finish(plan, self.execute(plan, self.state))

    def _step_computed_torque(self, initial, q_ref, qd_ref, qdd_ref):
        data = self.data
        mujoco.mj_setState(self.model, data, initial, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        count = len(q_ref)
        qpos = np.empty((count, self.nq))
        qvel = np.empty((count, self.nq))
        sensors = np.empty((count, self.model.nsensordata))
        model_qpos = np.empty((count, self.model.nq))
        patch = self.plant.patch_pose(q_ref) if self.plant.patch_pose is not None else None
        for k in range(count):
            model_qpos[k] = data.qpos
            if patch is not None:
                data.mocap_pos[0], data.mocap_quat[0] = patch[0][k], patch[1][k]
            qpos[k] = data.qpos[self.plant.qpos_index]
            qvel[k] = data.qvel[self.plant.dof_index]
            data.ctrl[self.plant.motor] = computed_torque(
                self.inverse, qpos[k], qvel[k], q_ref[k], qd_ref[k], qdd_ref[k],
                self.control.natural_frequency, self.control.damping_ratio)
            mujoco.mj_step(self.model, data)
            sensors[k] = data.sensordata  # computed before the integration: the state in row k
        final = np.zeros_like(initial)
        mujoco.mj_getState(self.model, data, final, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return qpos, qvel, sensors, final, model_qpos

    def _saturation_events(self, chunk: StateChunk) -> None:
        starts = np.flatnonzero(chunk.saturated & ~np.concatenate([[self._was_saturated], chunk.saturated[:-1]]))
        for k in starts:
            at_limit = np.abs(chunk.torque[k]) >= self.plant.effort_limits * (1 - 1e-9)
            joints = [self.model.joint(j).name for j in np.flatnonzero(at_limit)]
            self.emit(chunk.time[k], "saturation", joints=joints)
        if len(chunk.saturated):
            self._was_saturated = bool(chunk.saturated[-1])

    def _check_health(self, chunk: StateChunk, warnings: list[tuple[str, int]], messages: list[str]) -> None:
        if warnings or messages:
            names = ", ".join(f"{name} ({count}x)" for name, count in warnings)
            text = " ".join(" ".join(m.split()) for m in dict.fromkeys(messages))
            message = "; ".join(part for part in (names, text) if part)
            self.emit(chunk.time[-1], "warning", message=message)
            raise SimulationError(f"MuJoCo warning in the steps up to t = {chunk.time[-1]:.3f} s: {message}")
        finite = np.isfinite(self.state).all() and np.isfinite(chunk.qpos).all() and np.isfinite(chunk.qvel).all()
        if not finite:
            raise SimulationError(f"the state became non-finite near t = {chunk.time[-1]:.3f} s (diverged)")
        if self.step * self.h > self.sim.max_time:
            raise SimulationError(f"the run passed sim.max_time = {self.sim.max_time:g} s of simulated time")

    # ------------------------------------------------------------------ trajectory mode

    def run_trajectory(self, trajectory: JointTrajectory) -> int:
        """Follow the plan's trajectory, then hold its end for ``settle_time``.

        The controls of a chunk do not depend on the simulated state (the
        feedback runs inside MuJoCo's actuators), so chunks are prepared ahead,
        and the last one handed to the subscribers, while MuJoCo simulates them
        one after another on a second thread (``mujoco.rollout`` releases the GIL;
        see :meth:`_ahead`). With computed torque a chunk starts from the state
        the last one was finished with: only its preparation overlaps. The results
        are the same as stepping chunk after chunk. Returns how many waypoints were passed.
        """
        wp = self.waypoints
        total = int(math.ceil((trajectory.duration + self.sim.settle_time) / self.h - 1e-9)) + 1

        def reference(t: np.ndarray):
            sample = trajectory.evaluate(t)
            return sample.q, sample.qd, sample.qdd

        def targets(first: int, count: int) -> np.ndarray:
            t = (first + np.arange(count)) * self.h
            return np.minimum(np.searchsorted(wp.time, t, side="right"), len(wp.time) - 1)

        starts = list(range(0, total, self.sim.chunk_steps))
        most = max(1, min(PREPARE_GROUP, PREPARE_ROWS // self.sim.chunk_steps))  # chunks in a group

        def grouped_plans() -> Iterator[list[ChunkPlan]]:
            """The chunks' plans in groups of 1, 2, 4, ... up to ``most`` chunks (the first group small, so
            that MuJoCo starts at once)."""
            n, size = 0, 1
            while n < len(starts):
                firsts = starts[n:n + size]
                counts = [min(self.sim.chunk_steps, total - f) for f in firsts]
                yield self.prepare_group(reference, firsts[0], counts, [targets(f, c) for f, c in zip(firsts, counts)])
                n, size = n + len(firsts), min(2 * size, most)

        pipelined = self.plant.law == "feedforward_pd" or not self.control.enabled
        events = TrajectoryEvents(self, wp)
        if pipelined and self.pipeline:  # closed on the way out, whatever stops the loop: its thread ends then
            with contextlib.closing(self._ahead(grouped_plans(), max(AHEAD, most))) as results:
                for current, result in results:
                    events.after(self.finish(current, result))
            return self.reached
        plans = itertools.chain.from_iterable(grouped_plans())
        if not self.pipeline:  # one thread: the same chunks in the same order
            for current in plans:
                events.after(self.finish(current, self.execute(current, self.state)))
            return self.reached
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="sawyer-trace-sim") as pool:
            first = next(plans)  # computed torque: a chunk starts where the last one was finished
            future = pool.submit(self.execute, first, self.state)
            stepping: ChunkPlan | None = first
            while stepping is not None:
                following = next(plans, None)  # prepared while the current chunk is simulated
                events.after(self.finish(stepping, future.result()))
                if following is not None:
                    future = pool.submit(self.execute, following, self.state)
                stepping = following
        return self.reached

    def _ahead(self, groups: Iterator[list[ChunkPlan]], ahead: int
               ) -> Generator[tuple[ChunkPlan, ChunkResult], None, None]:
        """Simulate prepared chunks one after another on a second thread, each from the last one's final
        state, and yield ``(plan, result)`` in order.

        The thread may run ``ahead`` chunks ahead of the caller: it takes the next prepared chunk as soon
        as one ends, so a caller that spends longer on one chunk (a recorder writing several at once) does
        not leave MuJoCo waiting. Chunks come prepared in groups, and a group is handed over whole: while
        fewer than ``ahead`` chunks are in flight, the next group is prepared before a result is yielded, so
        MuJoCo has the rest of the last group to step while the caller prepares the next (with groups of 8
        and 3 ahead it waited 30-55 ms a run on coins). When the caller stops (a failed health check, an
        interrupt) the thread ends after its current chunk.
        """
        todo: queue.Queue = queue.Queue()
        done: queue.Queue = queue.Queue()
        stop = threading.Event()

        def simulate_chunks(state: np.ndarray) -> None:
            try:
                while not stop.is_set():
                    plan = todo.get()
                    if plan is None:
                        return
                    result = self.execute(plan, state)
                    state = result.final
                    done.put((plan, result))
            except BaseException as error:  # raised on the caller's thread
                done.put(error)

        worker = threading.Thread(target=simulate_chunks, args=(self.state,), name="sawyer-trace-sim", daemon=True)
        in_flight = 0

        def feed() -> None:
            nonlocal in_flight
            while in_flight < ahead:
                group = next(groups, None)
                if group is None:
                    return
                for plan in group:
                    todo.put(plan)
                in_flight += len(group)

        worker.start()  # it waits for the first chunk, simulates it while the next ones are prepared
        try:
            feed()
            while in_flight:
                item = done.get()
                if isinstance(item, BaseException):
                    raise item
                in_flight -= 1
                feed()
                yield item
        finally:
            stop.set()
            todo.put(None)
            worker.join()

    # ------------------------------------------------------------------ supervisor mode

    def move_duration(self, q_from: np.ndarray, q_to: np.ndarray, planned: float) -> float:
        """A rest-to-rest minimum-jerk move within the limits: peak speed 1.875 Δq / T, peak acceleration
        5.774 Δq / T²; at least the plan's own time for the segment and ``min_move_time``."""
        dq = np.abs(q_to - q_from)
        finite_v = np.isfinite(self.vmax) & (self.vmax > 0)
        finite_a = np.isfinite(self.amax) & (self.amax > 0)
        t_v = float(np.max(1.875 * dq[finite_v] / self.vmax[finite_v], initial=0.0))
        t_a = float(np.max(np.sqrt(5.7735 * dq[finite_a] / self.amax[finite_a]), initial=0.0))
        duration = max(planned, t_v, t_a, self.control.supervisor.min_move_time)
        return math.ceil(duration / self.h - 1e-9) * self.h

    def run_supervisor(self) -> int:
        """Visit every waypoint in order; returns how many were reached. Raises SimulationError on a timeout."""
        wp = self.waypoints
        cfg = self.control.supervisor
        tol_angle = math.radians(cfg.orientation_tolerance_deg)
        hold_steps = max(1, int(round(0.01 / self.h)))
        bounds = {first: seg for seg, first, _ in wp.trace_bounds()}
        ends = {last: seg for seg, _, last in wp.trace_bounds()}
        q_prev = wp.q[0]
        for i in range(len(wp.q)):
            planned = float(wp.time[i] - wp.time[i - 1]) if i > 0 else 0.0
            duration = self.move_duration(q_prev, wp.q[i], planned)
            start = self.step * self.h
            reference = _min_jerk(q_prev, wp.q[i], start, duration)
            self.feedforward.forget()
            steps = int(round(duration / self.h))
            # steps + 1 rows: row `steps` is the state at start + duration, when the move is complete; it is
            # the first row checked (then every held row counts)
            chunk = self.run_chunk(reference, steps + 1, np.full(steps + 1, i))
            rows = slice(steps, steps + 1)
            deadline = self.step * self.h + cfg.timeout
            best = math.inf
            while True:
                err = np.linalg.norm(chunk.ee_pos[rows] - wp.position[i], axis=1)
                ang = quat_angles(chunk.ee_quat[rows], np.broadcast_to(wp.quat[i], chunk.ee_quat[rows].shape))
                best = min(best, float(err.min()))
                ok = np.flatnonzero((err <= cfg.position_tolerance) & (ang <= tol_angle))
                if len(ok):
                    k = ok[0]
                    self.emit(chunk.time[rows][k], "waypoint_reached", waypoint=int(wp.index[i]),
                              error_mm=float(err[k]) * 1e3)
                    self.reached += 1
                    if i in bounds:  # as in trajectory mode: the tool sets off along the boundary from here
                        self.emit(chunk.time[rows][k], "segment_start", segment=bounds[i])
                    break
                if self.step * self.h >= deadline:
                    where = ", ".join(f"{v:.4f}" for v in wp.position[i])
                    raise SimulationError(
                        f"supervisor: waypoint {int(wp.index[i])} (segment {int(wp.segment[i])}) at ({where}) m not "
                        f"reached within {cfg.timeout:g} s after its move; closest {best * 1e3:.3f} mm "
                        f"(tolerance {cfg.position_tolerance * 1e3:g} mm, {cfg.orientation_tolerance_deg:g} deg)")
                chunk = self.run_chunk(_hold(wp.q[i]), hold_steps, np.full(hold_steps, i))
                rows = slice(None)
            if i in ends:
                self.emit(self.step * self.h, "segment_end", segment=ends[i])
            q_prev = wp.q[i]
        settle = int(math.ceil(self.sim.settle_time / self.h - 1e-9))
        if settle:
            self.run_chunk(_hold(q_prev), settle, np.full(settle, len(wp.q) - 1))
        return self.reached


def _min_jerk(q0: np.ndarray, q1: np.ndarray, start: float, duration: float) -> Reference:
    """q(t) = q0 + (q1 − q0) s(τ), s = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − start) / duration clipped to [0, 1]."""
    dq = q1 - q0

    def reference(t: np.ndarray):
        tau = np.clip((t - start) / duration, 0.0, 1.0)[:, None]
        s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
        ds = 30 * tau ** 2 * (1 - tau) ** 2 / duration
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / duration ** 2
        return q0 + dq * s, dq * ds, dq * dds

    return reference


def _hold(q: np.ndarray) -> Reference:
    def reference(t: np.ndarray):
        zeros = np.zeros((len(t), len(q)))
        return np.broadcast_to(q, (len(t), len(q))).copy(), zeros, zeros.copy()

    return reference


@contextlib.contextmanager
def _frozen_heap() -> Iterator[None]:
    """Leave the objects alive before the loop out of the garbage collector's passes while it runs.

    The model, the plan and the imported libraries are tens of thousands of objects; a full collection,
    which the loop's own allocations trigger now and then, would scan them all (about 50 ms on coins, a
    tenth of a recorded run). ``gc.freeze`` moves them to the permanent generation; ``gc.unfreeze`` puts
    them back in the oldest one afterwards. Objects made during the loop are collected as usual. Where the
    collector is off or the caller has frozen objects of its own, it is left as it is.
    """
    if not gc.isenabled() or gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def simulate(plant: Plant, plan: Plan, control: ControlConfig, sim: SimConfig, context: SimContext,
             subscribers: Sequence[SimSubscriber] = (), *, pipeline: bool = True) -> SimOutcome:
    """Run the closed loop for ``plan`` in ``control.mode``; every subscriber sees start, chunks, events, finish.

    ``pipeline``: trajectory mode simulates ahead on a second thread (see :meth:`Simulation.run_trajectory`);
    the results are the same without it.

    Returns the outcome; a failure (divergence, warning, supervisor timeout)
    is reported in it (``ok = False``, ``reason``) after the subscribers got
    everything simulated until then. ``KeyboardInterrupt`` finishes the
    subscribers (reason "interrupted") and propagates.
    """
    loop = Simulation(plant, plan.waypoints(), control, sim, plan.velocity_limits, plan.acceleration_limits,
                      subscribers, ee_site=context.robot.ee_site, pipeline=pipeline)
    for s in loop.subscribers:
        s.on_start(context)
    loop.emit(0.0, "run_start", mode=control.mode)
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(loop.messages.append)  # collect, instead of writing MUJOCO_LOG.TXT into the cwd
    try:
        with _frozen_heap():
            if control.mode == "trajectory":
                loop.run_trajectory(plan.trajectory)
            else:
                loop.run_supervisor()
    except SimulationError as error:
        result = loop.outcome(False, str(error))
    except KeyboardInterrupt:
        result = loop.outcome(False, "interrupted")
        for s in loop.subscribers:
            s.on_finish(result)
        raise
    else:
        result = loop.outcome(True)
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    loop.emit(result.time, "run_end", ok=result.ok, reason=result.reason)
    for s in loop.subscribers:
        s.on_finish(result)
    return result
