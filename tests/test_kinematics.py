"""Batched forward kinematics against MuJoCo's own mj_kinematics, one configuration at a time."""

import mujoco
import numpy as np
import pytest

from sawyer_trace.kinematics import site_pose_quats, site_poses
from sawyer_trace.model import load_sawyer, sample_configurations
from sawyer_trace.rotations import matrices_to_quats, quat_angles


def _assert_site_poses_match_mujoco(model, qs, site):
    """site_poses of every configuration against mj_kinematics of it, one at a time, to 1e-12."""
    pos, rot = site_poses(model, qs, site)
    data = mujoco.MjData(model)
    for k, q in enumerate(qs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(pos[k], data.site(site).xpos, atol=1e-12)
        np.testing.assert_allclose(rot[k].ravel(), data.site(site).xmat, atol=1e-12)


def test_site_poses_match_mj_kinematics():
    robot = load_sawyer()
    qs = sample_configurations(robot.model, 200, seed=7)
    _assert_site_poses_match_mujoco(robot.model, qs, "right_hand")


def test_quaternions_match_mujoco_on_every_branch():
    """mju_mat2Quat is the second method; rotations near 180° about each axis exercise every branch."""
    rng = np.random.default_rng(3)
    axes = np.vstack([np.eye(3), rng.normal(size=(200, 3))])
    angles = np.concatenate([np.full(3, np.pi - 1e-3), rng.uniform(-np.pi, np.pi, 200)])
    mats, expected = [], []
    for axis, angle in zip(axes, angles):
        quat = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / np.linalg.norm(axis)])
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        back = np.zeros(4)
        mujoco.mju_mat2Quat(back, mat)
        mats.append(mat.reshape(3, 3))
        expected.append(back if back[0] >= 0 else -back)
    np.testing.assert_allclose(matrices_to_quats(np.array(mats)), np.array(expected), atol=1e-12)


def test_site_quaternions_and_angles():
    robot = load_sawyer()
    qs = sample_configurations(robot.model, 50, seed=9)
    _, quats = site_pose_quats(robot.model, qs, "right_hand")
    data = mujoco.MjData(robot.model)
    for q, quat in zip(qs, quats):
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        expected = np.zeros(4)
        mujoco.mju_mat2Quat(expected, data.site("right_hand").xmat)
        np.testing.assert_allclose(abs(np.dot(quat, expected)), 1.0, atol=1e-12)
    # a known rotation: 0.3 rad about a random axis, from both orders
    axis = np.array([0.2, -0.5, 0.8]) / np.linalg.norm([0.2, -0.5, 0.8])
    turn = np.concatenate([[np.cos(0.15)], np.sin(0.15) * axis])
    rotated = np.zeros(4)
    mujoco.mju_mulQuat(rotated, quats[0], turn)
    assert quat_angles(quats[:1], rotated[None])[0] == pytest.approx(0.3, abs=1e-12)
    assert quat_angles(rotated[None], quats[:1])[0] == pytest.approx(0.3, abs=1e-12)


_CHAIN_XML = """<mujoco><worldbody>
  <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2"><joint type="hinge" axis="1 1 0"/>
    <geom size="0.05"/>
    <body name="b" pos="0 0.3 0" euler="0.3 -0.2 0.5"><joint type="hinge" axis="0.2 -0.7 0.4" {anchor}/>
      <geom size="0.05"/>
      <body name="c" pos="0.2 0 0.1"><joint type="{third}" axis="0 1 1"/><geom size="0.05"/>
        <site name="tip" pos="0.05 -0.02 0.1" euler="0.4 0.1 -0.6"/></body></body></body>
</worldbody></mujoco>"""


def test_site_poses_on_tilted_axes_anchors_and_slides():
    """The folded hinge chain (tilted axes) and the general path (an off-origin anchor, a slide joint)."""
    for anchor, third in (("", "hinge"), ('pos="0.1 -0.05 0.02"', "hinge"), ("", "slide")):
        model = mujoco.MjModel.from_xml_string(_CHAIN_XML.format(anchor=anchor, third=third))
        qs = np.random.default_rng(4).uniform(-2.0, 2.0, size=(40, model.nq))
        _assert_site_poses_match_mujoco(model, qs, "tip")


def test_cached_chains_do_not_keep_models_alive():
    import gc

    from sawyer_trace import kinematics

    model = load_sawyer().spec.copy().compile()
    site_poses(model, np.zeros((1, model.nq)), "right_hand")
    assert model in kinematics._CHAINS
    gc.collect()  # models other tests left in reference cycles go first, so that only this one can leave below
    count = len(kinematics._CHAINS)
    del model
    gc.collect()
    assert len(kinematics._CHAINS) == count - 1
