"""video.mp4 rendered in worker processes: the same bytes for 1 and 2 workers, a killed worker fails the
video, the overlay-slot cache draws what a fresh renderer draws, and the ghost changes only the pixels that
the arm at the reference configuration covers.

The recorder is fed the planned circle (record_support.py). Skips where no offscreen OpenGL context exists.
"""

from __future__ import annotations

import dataclasses
import os
import signal

import av
import mujoco
import numpy as np
import pytest
from record_support import circle_plan, planned_run

from sawyer_trace.errors import UserError
from sawyer_trace.model import load_sawyer
from sawyer_trace.record.video import (TRAIL_RGBA, FrameRenderer, Overlay, RenderSettings, VideoRecorder,
                                       VideoWorkerError, probe_gl)

WIDTH, HEIGHT, FPS, DURATION = 160, 120, 10.0, 3.0
#: A short segment cap, so that the trail's stride changes within the run (the slot cache is reset then).
SHORT_TRAIL = (Overlay("trail", TRAIL_RGBA, max_segments=12),)


@pytest.fixture(scope="module")
def gl():
    try:
        probe_gl()
    except UserError as error:
        pytest.skip(f"no offscreen OpenGL here: {error}")


@pytest.fixture(scope="module")
def run(gl):
    loaded, plan = circle_plan()
    output = dataclasses.replace(loaded.scenario.output, width=WIDTH, height=HEIGHT, fps=FPS, camera="front",
                                 ghost=True)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    return planned_run(scenario, plan, load_sawyer(), DURATION), output


def _record(run, output, path, workers, kill=False):
    recorder = VideoRecorder(path, output, progress=False, workers=workers, overlays=SHORT_TRAIL)
    units = []
    recorder.add_listener(lambda t, data: units.append((t, data)))
    recorder.on_start(run.context)
    for chunk in run.chunks:
        recorder.on_chunk(chunk)
    if kill:
        os.kill(recorder.worker_pids[0], signal.SIGKILL)
    recorder.on_finish(run.outcome)
    return recorder.close({}), units


def test_one_and_two_workers_write_the_same_bytes(run, tmp_path):
    planned, output = run
    one, units_one = _record(planned, output, tmp_path / "one.mp4", 1)
    two, units_two = _record(planned, output, tmp_path / "two.mp4", 2)
    assert one == [tmp_path / "one.mp4"] and two == [tmp_path / "two.mp4"]
    assert (tmp_path / "one.mp4").read_bytes() == (tmp_path / "two.mp4").read_bytes()
    assert units_one == units_two
    frames = round(DURATION * FPS)
    assert [t for t, _ in units_two] == pytest.approx(np.arange(frames) / FPS, abs=1e-9)  # in frame order
    with av.open(str(tmp_path / "two.mp4")) as container:
        packets = [bytes(p) for p in container.demux(video=0) if p.size]
    assert len(packets) == frames  # every frame there, none lost between the workers


def test_a_killed_worker_fails_the_video_and_leaves_no_file(run, tmp_path):
    planned, output = run
    with pytest.raises(VideoWorkerError, match="died"):
        _record(planned, output, tmp_path / "video.mp4", 2, kill=True)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def renderers(gl):
    model = load_sawyer().model
    settings = RenderSettings(WIDTH, HEIGHT, "front", overlays=SHORT_TRAIL)
    made = [FrameRenderer(model, settings), FrameRenderer(model, settings),
            FrameRenderer(model, dataclasses.replace(settings, ghost=True))]
    yield model, made
    for renderer in made:
        renderer.close()


def test_cached_overlay_slots_draw_what_a_fresh_renderer_draws(renderers):
    model, (used, _fresh, _ghost) = renderers
    rng = np.random.default_rng(3)
    q = load_sawyer().neutral_q
    points = np.array([0.6, 0.0, 0.3]) + np.cumsum(rng.normal(0, 0.004, (60, 3)), axis=0)
    points[25] = np.nan  # a pen-up break
    used.extend({"trail": points})
    counts = [2, 5, 9, 13, 14, 20, 26, 33, 47, 60, 60]  # crosses several stride changes (12 segments at most)
    for count in counts:  # the history this renderer's slots carry
        used.draw(q, None, None, {"trail": count}, {"trail": points[0] + 0.01})
        used.frame_rgba()
    for count in (14, 47, 60):
        used.draw(q, None, None, {"trail": count}, {"trail": points[0] + 0.01})
        cached = used.frame_rgba().copy()
        fresh = FrameRenderer(model, used.settings)
        try:
            fresh.extend({"trail": points})
            fresh.draw(q, None, None, {"trail": count}, {"trail": points[0] + 0.01})
            assert np.array_equal(cached, fresh.frame_rgba())
        finally:
            fresh.close()


def _coverage(renderer: FrameRenderer, keep: range) -> np.ndarray:
    """Pixels covered by the scene geoms ``keep`` alone (segmentation render, every other geom removed)."""
    scene = renderer.renderer.scene
    for i in range(scene.ngeom):
        if i not in keep:
            scene.geoms[i].type = mujoco.mjtGeom.mjGEOM_NONE
    scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
    scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
    try:
        return renderer.frame_rgba()[..., :3].any(axis=2)
    finally:
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0


def test_ghost_changes_pixels_only_where_the_reference_arm_is(renderers):
    model, (plain, _fresh, ghosted) = renderers
    robot = load_sawyer()
    q = robot.neutral_q.copy()
    q_ref = q.copy()
    q_ref[robot.joint_names.index("right_j1")] += 0.35  # the shoulder: the reference arm is elsewhere
    plain.draw(q, None, None, {}, {})
    without = plain.frame_rgba().astype(int)
    ghosted.draw(q, None, q_ref, {}, {})
    with_ghost = ghosted.frame_rgba().astype(int)
    changed = np.abs(with_ghost - without).max(axis=2) > 0
    model_geoms = plain.renderer.scene.ngeom
    ghost_geoms = range(model_geoms, ghosted.renderer.scene.ngeom)
    assert len(ghost_geoms) > 5  # the arm's links
    reference_arm = _coverage(ghosted, ghost_geoms)
    moving = [i for i in range(model_geoms) if plain.renderer.scene.geoms[i].category == mujoco.mjtCatBit.mjCAT_DYNAMIC]
    plain.draw(q, None, None, {}, {})
    real_arm = _coverage(plain, range(0)) if not moving else _coverage(plain, range(min(moving), max(moving) + 1))
    grown = reference_arm.copy()  # one pixel of anti-aliasing slack
    grown[1:] |= reference_arm[:-1]
    grown[:-1] |= reference_arm[1:]
    grown[:, 1:] |= grown[:, :-1].copy()
    grown[:, :-1] |= grown[:, 1:].copy()
    assert changed.any()
    assert not (changed & ~grown).any()  # nothing outside the reference arm changed
    exposed = reference_arm & ~real_arm  # where the ghost is over the background, it must show
    assert exposed.sum() > 100 and (changed & exposed).sum() > 0.95 * exposed.sum()
