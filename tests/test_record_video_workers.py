"""video.mp4 rendered in worker processes: the same bytes for 1 and 2 workers, a killed worker fails the
video, the overlay strips cover what MuJoCo's own line geoms cover, the ghost changes only the pixels that
the arm at the reference configuration covers, and the static layer gives the full render's frames.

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

from sawyer_trace.cores import available_cores
from sawyer_trace.model import load_sawyer
from sawyer_trace.names import TRAIL_RGBA
from sawyer_trace.record.video import recorder as recorder_module
from sawyer_trace.record.video.compositor import RENDER_STACKS, FrameRenderer, RenderSettings
from sawyer_trace.record.video.gl import OffscreenRenderer
from sawyer_trace.record.video.overlays import Overlay
from sawyer_trace.record.video.pool import VideoWorkerError
from sawyer_trace.record.video.recorder import VideoRecorder

WIDTH, HEIGHT, FPS, DURATION = 160, 120, 10.0, 3.0
#: A short segment cap, so that the trail's stride changes within the run (the slot cache is reset then).
SHORT_TRAIL = (Overlay("trail", TRAIL_RGBA, max_segments=12),)


@pytest.fixture(scope="module")
def run(gl):
    # the timing the frames below were laid out on (the default before issue 22's second session: where the arm
    # and the target are in the first seconds is the timing's)
    loaded, plan = circle_plan("trajectory.acceleration_limit=4")
    output = dataclasses.replace(loaded.scenario.output, width=WIDTH, height=HEIGHT, fps=FPS, camera="front",
                                 ghost=True)
    scenario = dataclasses.replace(loaded.scenario, output=output)
    return planned_run(scenario, plan, load_sawyer(), DURATION), output


def _record(run, output, path, workers, kill=False):
    recorder = VideoRecorder(path, output, progress=False, workers=workers, overlays=SHORT_TRAIL)
    units = []
    fed = [0]  # chunks handed to the recorder when each unit arrived
    recorder.add_listener(lambda t, data: units.append((fed[0], t, data)))
    recorder.on_start(run.context)
    for chunk in run.chunks:
        recorder.on_chunk(chunk)
        fed[0] += 1
    if kill:
        os.kill(recorder.worker_pids[0], signal.SIGKILL)
    recorder.on_finish(run.outcome)
    return recorder.close({}), units


@pytest.mark.parametrize("ghost", [True, False], ids=["full render (ghost)", "static layer"])
def test_one_and_two_workers_write_the_same_bytes(run, tmp_path, monkeypatch, ghost):
    """... and hand the listeners the same units at the same points of the run (a short lag here, so that
    most arrive while the chunks are still coming); with the ghost (the full render) and without (each
    worker makes its own static layer)."""
    monkeypatch.setattr(recorder_module, "LAG_FRAMES", 4)
    planned, output = run
    output = dataclasses.replace(output, ghost=ghost)
    one, units_one = _record(planned, output, tmp_path / "one.mp4", 1)
    two, units_two = _record(planned, output, tmp_path / "two.mp4", 2)
    assert one == [tmp_path / "one.mp4"] and two == [tmp_path / "two.mp4"]
    assert (tmp_path / "one.mp4").read_bytes() == (tmp_path / "two.mp4").read_bytes()
    assert units_one == units_two
    frames = round(DURATION * FPS)
    assert [t for _, t, _ in units_two] == pytest.approx(np.arange(frames) / FPS, abs=1e-9)  # in frame order
    during = [i for i, (fed, _, _) in enumerate(units_two) if fed < len(planned.chunks)]
    assert during == list(range(frames - 4))  # all but the last LAG_FRAMES while the chunks came
    with av.open(str(tmp_path / "two.mp4")) as container:
        packets = [bytes(p) for p in container.demux(video=0) if p.size]
    assert len(packets) == frames  # every frame there, none lost between the workers


def test_the_number_of_workers_is_a_parameter(run, tmp_path, monkeypatch):
    """None: one per core but one (1 to 16); the environment no longer says (SAWYER_TRACE_VIDEO_WORKERS is
    gone: a run passes --video-workers N down as Parallelism.video_workers)."""
    _, output = run
    monkeypatch.setenv("SAWYER_TRACE_VIDEO_WORKERS", "7")
    assert VideoRecorder(tmp_path / "a.mp4", output).workers == min(16, max(1, available_cores() - 1))
    assert VideoRecorder(tmp_path / "b.mp4", output, workers=3).workers == 3
    with pytest.raises(ValueError, match="workers"):
        VideoRecorder(tmp_path / "c.mp4", output, workers=0)
    assert list(tmp_path.iterdir()) == []  # nothing is started or written before on_start


def test_a_killed_worker_fails_the_video_and_leaves_no_file(run, tmp_path):
    planned, output = run
    with pytest.raises(VideoWorkerError, match="died"):
        _record(planned, output, tmp_path / "video.mp4", 2, kill=True)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def renderers(gl):
    model = load_sawyer().model
    settings = RenderSettings(WIDTH, HEIGHT, "front", overlays=SHORT_TRAIL)
    # both without the static layer (the ghost has none), so that they differ by the ghost alone
    made = [FrameRenderer(model, settings, static_layer=False),
            FrameRenderer(model, dataclasses.replace(settings, ghost=True))]
    yield model, made
    for renderer in made:
        renderer.close()


def test_overlay_strips_cover_what_mujocos_own_line_geoms_cover(renderers, gl):
    """The overlays are drawn as OpenGL line strips after mjr_render; the reference here draws the same
    polyline as one MuJoCo mjGEOM_LINE geom per segment (OffscreenRenderer.add_line): the same pixels."""
    model, _ = renderers
    robot = load_sawyer()
    q = robot.neutral_q
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    tool = data.site_xpos[model.site(robot.ee_site).id].copy()
    angle = np.linspace(0, 6 * np.pi, 301)
    points = tool + np.stack([0.12 * np.cos(angle), 0.12 * np.sin(angle), -0.1 + 0.02 * np.sin(5 * angle)], axis=1)
    points[150] = np.nan  # a pen-up break: the segments on either side are not drawn
    strips = FrameRenderer(model, RenderSettings(WIDTH, HEIGHT, "front", overlays=(Overlay("trail", TRAIL_RGBA),)))
    reference = OffscreenRenderer(model, WIDTH, HEIGHT, "front", reflections=False, stacks=RENDER_STACKS)
    try:
        strips.extend({"trail": points})
        strips.draw(q, None, None, {"trail": len(points)}, {})
        drawn = strips.frame_rgba()[::-1, :, :3].copy()
        reference.update(data)
        for a, b in zip(points[:-1], points[1:]):
            if np.isfinite(a).all() and np.isfinite(b).all():
                assert reference.add_line(a, b, TRAIL_RGBA)
        expected = reference.render()
        magenta = (expected[..., 0].astype(int) - expected[..., 1] > 60) & (expected[...,
                                                                                     2].astype(int) - expected[...,
                                                                                                               1] > 60)
        assert magenta.sum() > 100  # the trail is in view
        assert np.array_equal(drawn, expected)
    finally:
        strips.close()
        reference.close()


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
    model, (plain, ghosted) = renderers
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


def test_static_layer_gives_the_full_renders_frames(run):
    """The static layer (world-welded geoms and sky rendered once, composited by depth; the translucent
    target blended afterwards) against the full render of the same scene: equal to one level (the blend's
    rounding), with the target under the tool, in front of the arm, and under the end of the trail."""
    planned, _ = run
    model = load_sawyer().model
    settings = RenderSettings(320, 240, "front", overlays=(Overlay("trail", TRAIL_RGBA),))
    full = FrameRenderer(model, settings, static_layer=False)
    layered = FrameRenderer(model, settings)
    ghosted = FrameRenderer(model, dataclasses.replace(settings, ghost=True))
    try:
        assert layered.layered and not full.layered
        assert not ghosted.layered  # a translucent arm over the static geoms: the full render
        chunk = planned.chunks[len(planned.chunks) // 2]
        for renderer in (full, layered):
            renderer.extend({"trail": chunk.ee_pos[::5]})
        data = mujoco.MjData(model)
        camera = model.cam_pos[model.camera("front").id]  # fixed in the world
        blended = 0
        for k, where in ((0, "below"), (len(chunk) // 2, "arm"), (len(chunk) - 1, "trail")):
            data.qpos[:] = chunk.qpos[k]
            mujoco.mj_kinematics(model, data)
            target = chunk.ee_pos[k] + [0.0, 0.0, -0.15]  # under the tool: over the static geoms
            if where == "arm":  # a fifth of the way from the elbow to the camera: over the arm
                target = 0.8 * data.xpos[model.body("right_l3").id] + 0.2 * camera
            tails = {"trail": target if where == "trail" else chunk.ee_pos[k]}
            frames = []
            for renderer in (full, layered):
                renderer.draw(chunk.qpos[k], target, None, {"trail": len(chunk.ee_pos[::5])}, tails)
                frames.append(renderer.frame_rgba()[..., :3].astype(int))
            layered.draw(chunk.qpos[k], None, None, {"trail": len(chunk.ee_pos[::5])}, tails)
            without = layered.frame_rgba()[..., :3].astype(int)
            difference = np.abs(frames[0] - frames[1]).max(axis=2)
            sphere = np.abs(frames[1] - without).max(axis=2) > 0
            assert difference.max() <= 1, where
            assert not (difference & ~sphere).any(), where  # exact away from the sphere
            assert sphere.sum() >= 5, where  # the target is in view and blended
            blended += int(sphere.sum())
        assert blended > 20
    finally:
        for renderer in (full, layered, ghosted):
            renderer.close()
