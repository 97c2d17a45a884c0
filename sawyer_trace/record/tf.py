"""The robot's URDF link tree, posed by MuJoCo: the transforms a recording publishes on ``/tf``.

MuJoCo fuses links attached by fixed joints into their moving parent (their
frames survive as sites of the same name, see :mod:`sawyer_trace.model`), and
calls the URDF's root link ``world``. A viewer that draws the URDF wants one
transform per URDF joint, parent link -> child link, under the link names. For
a configuration ``q`` MuJoCo gives the world pose of every link (a body's
``xpos``/``xquat``, a site's ``site_xpos``/``site_xmat``); the transform of a
joint is then

    p_rel = R_parentᵀ (p_child - p_parent),    q_rel = q_parent* ⊗ q_child

(quaternions w, x, y, z). Composing them from the root reproduces MuJoCo's
poses to rounding error. Joints that move (revolute, prismatic, continuous)
change with ``q``; fixed joints never do, and ``world -> ROOT`` is the
identity (MuJoCo's world frame is the root link's frame).

Where every moving edge is one MuJoCo body moved by one hinge or slide joint on the body its parent link
is (or is a site of), as on the Sawyer and the pen, the transforms need no forward kinematics at all:
they are MuJoCo's own joint transform, for all rows at once (:class:`JointEdges`). In the parent body,

    hinge:  q = q_b ⊗ q(axis, θ),   p = p_b + R_b a − R(q) a
    slide:  q = q_b,                p = p_b + R_b (axis d)

with ``p_b``, ``q_b`` the body's pose in its parent (``body_pos``, ``body_quat``), ``a`` the joint's anchor
and ``axis`` its axis in the body (``jnt_pos``, ``jnt_axis``), and θ or d the joint's ``qpos − qpos0``, as
``mj_kinematics`` composes them; a parent link that is a site at ``p_s``, ``q_s`` in that body then sees
``p_rel = R_sᵀ (p − p_s)``, ``q_rel = q_s* ⊗ q`` (the same poses to rounding error).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.model import urdf_joints
from sawyer_trace.rotations import quat_conjugate, quat_multiply, quat_rotate

__all__ = ["WORLD_FRAME", "Edge", "JointEdges", "LinkFrames"]

#: The fixed frame every world-frame quantity of a recording is expressed in.
WORLD_FRAME = "world"


@dataclass(frozen=True)
class Edge:
    """One transform of the tree: ``child`` expressed in ``parent`` (link names)."""

    parent: str
    child: str
    moving: bool


class JointEdges:
    """Transforms of edges that are each one body moved by one hinge or slide joint on its parent body, for
    many configurations at once, without forward kinematics (the module docstring's formulas). Build it
    with :meth:`of`, which returns None where some edge is not of that kind."""

    def __init__(self, model: mujoco.MjModel, bodies: list[int], site_pos: np.ndarray, site_quat: np.ndarray):
        joints = [int(model.body_jntadr[b]) for b in bodies]
        self.site_pos, self.site_inverse = site_pos, quat_conjugate(site_quat)
        self.body_pos = model.body_pos[bodies].copy()
        self.body_quat = model.body_quat[bodies].copy()
        self.anchor = model.jnt_pos[joints].copy()
        self.axis = model.jnt_axis[joints].copy()
        self.qpos = model.jnt_qposadr[joints].astype(np.intp)
        self.qpos0 = model.qpos0[self.qpos].copy()
        self.hinge = model.jnt_type[joints] == int(mujoco.mjtJoint.mjJNT_HINGE)
        self.anchored = self.body_pos + quat_rotate(self.body_quat, self.anchor)  # p_b + R_b a

    @classmethod
    def of(cls, model: mujoco.MjModel, edges: list[tuple[tuple[int, np.ndarray, np.ndarray], int]]
           ) -> JointEdges | None:
        """For ``((parent body, offset, rotation), child body)`` pairs (the parent link's body and its pose
        in it): None unless each child is a body on that body with exactly one joint, a hinge or a slide."""
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        for (parent, _, _), child in edges:
            if child <= 0 or int(model.body_parentid[child]) != parent or int(model.body_jntnum[child]) != 1 \
                    or int(model.jnt_type[int(model.body_jntadr[child])]) not in kinds:
                return None
        return cls(model, [child for _, child in edges], np.array([o for (_, o, _), _ in edges]).reshape(-1, 3),
                   np.array([r for (_, _, r), _ in edges]).reshape(-1, 4))

    def transforms(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Translations ``(N, E, 3)`` and quaternions ``(N, E, 4)`` (w, x, y, z) at configurations ``(N, nq)``."""
        value = np.asarray(qpos, dtype=float)[:, self.qpos] - self.qpos0  # (N, E): θ or d
        half = np.where(self.hinge, value, 0.0)[..., None] / 2
        quat = quat_multiply(self.body_quat, np.concatenate([np.cos(half), np.sin(half) * self.axis], axis=2))
        position = self.anchored - quat_rotate(quat, self.anchor)
        if not self.hinge.all():
            slid = self.body_pos + quat_rotate(self.body_quat, np.where(self.hinge, 0.0, value)[..., None] * self.axis)
            position = np.where(self.hinge[:, None], position, slid)
        return quat_rotate(self.site_inverse, position - self.site_pos), quat_multiply(self.site_inverse, quat)


class LinkFrames:
    """The URDF link tree of ``urdf_text`` located in a compiled MuJoCo ``model`` (without a URDF,
    ``urdf_text=None``: the model's body tree, see :meth:`_from_bodies`).

    ``moving`` and ``fixed`` list the :class:`Edge` s (for a URDF ``fixed`` starts with
    ``world -> ROOT``). :meth:`moving_transforms` poses the moving edges for
    many configurations at once; :attr:`fixed_translation` /
    :attr:`fixed_quat` hold the constant ones.
    """

    def __init__(self, model: mujoco.MjModel, urdf_text: str | None):
        self.model = model
        if urdf_text is None:
            self._from_bodies(model)
        else:
            self._from_urdf(model, urdf_text)
        self._data = mujoco.MjData(model)
        self._located: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._joint_edges = None
        if self.moving:
            parents = self._locate([e.parent for e in self.moving])
            children = self._locate([e.child for e in self.moving])
            if not children[1].any() and np.all(children[2] == [1.0, 0.0, 0.0, 0.0]):  # children are bodies
                self._joint_edges = JointEdges.of(model, [((int(b), o, r), int(c)) for b, o, r, c in
                                                          zip(*parents, children[0])])
        xpos, xquat = self._body_poses(self._data.qpos[None].copy())
        between = tuple(e for e in self.fixed if e.parent != WORLD_FRAME or e.child != self.root)
        t, q = self._edge_transforms(between, xpos, xquat) if between else (np.zeros((1, 0, 3)), np.zeros((1, 0, 4)))
        if len(between) < len(self.fixed):  # world -> ROOT first: the identity
            self.fixed_translation = np.vstack([np.zeros(3), t[0]])
            self.fixed_quat = np.vstack([[1.0, 0.0, 0.0, 0.0], q[0]])
        else:
            self.fixed_translation, self.fixed_quat = t[0], q[0]

    def _from_urdf(self, model: mujoco.MjModel, urdf_text: str) -> None:
        root_element = ET.fromstring(urdf_text)
        joints = urdf_joints(root_element, Path("<robot_description>"))
        children = {j.child for j in joints}
        links = [link.get("name", "") for link in root_element.findall("link")]  # the URDF was checked on loading
        roots = [name for name in links if name not in children]
        if len(roots) != 1:
            raise ValueError(f"the URDF must have exactly one root link, found {roots}")
        self.root = roots[0]
        self._where: dict[str, tuple[str, int]] = {self.root: ("body", 0)}
        for name in links:
            if name == self.root:
                continue
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if body >= 0:
                self._where[name] = ("body", body)
            elif site >= 0:
                self._where[name] = ("site", site)
        usable = [j for j in joints if j.parent in self._where and j.child in self._where]
        self.moving = tuple(Edge(j.parent, j.child, True) for j in usable if j.type != "fixed") + self._tools(model)
        self.fixed = (Edge(WORLD_FRAME, self.root, False),) + tuple(
            Edge(j.parent, j.child, False) for j in usable if j.type == "fixed")

    def _tools(self, model: mujoco.MjModel) -> tuple[Edge, ...]:
        """Bodies the model adds to the URDF's robot, each moved by one joint of its own on a link's body (the
        pen on its slide, issue 25): a frame each, named as the body, a moving edge from that link, so the
        recording poses and draws them too (they were left out of /robot before)."""
        link_of = {index: name for name, (kind, index) in self._where.items() if kind == "body" and index > 0}
        edges = []
        for b in range(1, model.nbody):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
            parent = int(model.body_parentid[b])
            if name and name not in self._where and parent in link_of and int(model.body_jntnum[b]) == 1:
                self._where[name] = ("body", b)
                edges.append(Edge(link_of[parent], name, True))
        return tuple(edges)

    def _from_bodies(self, model: mujoco.MjModel) -> None:
        """A robot without a URDF (an MJCF robot): one frame per MuJoCo body, named as the body
        (``body<N>`` when unnamed), the world body as ``world``; a body with joints is a moving edge
        from its parent body, one without a fixed edge."""
        def name(b: int) -> str:
            return WORLD_FRAME if b == 0 else (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}")

        self.root = WORLD_FRAME
        self._where = {name(b): ("body", b) for b in range(model.nbody)}
        edges = [Edge(name(int(model.body_parentid[b])), name(b), int(model.body_jntnum[b]) > 0)
                 for b in range(1, model.nbody)]
        self.moving = tuple(e for e in edges if e.moving)
        self.fixed = tuple(e for e in edges if not e.moving)

    @property
    def link_names(self) -> tuple[str, ...]:
        """Every URDF link MuJoCo knows, as a body or a site of the same name (every body without a URDF)."""
        return tuple(self._where)

    def link_of_body(self) -> dict[int, str]:
        """The frame drawn for each body that carries one (body 0: the root)."""
        out = {0: self.root}
        for link, (kind, index) in self._where.items():
            if kind == "body" and index > 0:
                out[index] = link
        return out

    def _locate(self, names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each link: the body it lives on, and its constant pose in that body (m; w, x, y, z)."""
        model = self.model
        body = np.empty(len(names), dtype=np.int64)
        offset = np.zeros((len(names), 3))
        rotation = np.tile([1.0, 0.0, 0.0, 0.0], (len(names), 1))
        for i, name in enumerate(names):
            kind, index = self._where[name]
            if kind == "body":
                body[i] = index
            else:
                body[i] = model.site_bodyid[index]
                offset[i] = model.site_pos[index]
                rotation[i] = model.site_quat[index]
        return body, offset, rotation

    def _world_poses(self, names: tuple[str, ...], xpos: np.ndarray,
                     xquat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World poses of links from the world poses ``xpos`` ``(N, nbody, 3)``, ``xquat`` of the bodies."""
        if names not in self._located:
            self._located[names] = self._locate(list(names))
        body, offset, rotation = self._located[names]
        q_body = xquat[:, body]
        if not offset.any() and np.all(rotation == [1.0, 0.0, 0.0, 0.0]):  # bodies themselves
            return xpos[:, body], q_body
        return xpos[:, body] + quat_rotate(q_body, offset), quat_multiply(q_body, rotation)

    def _body_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's ``xpos`` ``(N, nbody, 3)`` and ``xquat`` ``(N, nbody, 4)`` for configurations ``(N, nq)``."""
        model, data = self.model, self._data
        xpos = np.empty((len(qpos), model.nbody, 3))
        xquat = np.empty((len(qpos), model.nbody, 4))
        q_in, x_out, quat_out = data.qpos, data.xpos, data.xquat  # views into MjData, made once
        kinematics = mujoco.mj_kinematics
        for k in range(len(qpos)):
            q_in[:] = qpos[k]
            kinematics(model, data)
            xpos[k] = x_out
            xquat[k] = quat_out
        return xpos, xquat

    @staticmethod
    def _relative(p_parent, q_parent, p_child, q_child) -> tuple[np.ndarray, np.ndarray]:
        inverse = quat_conjugate(q_parent)
        return quat_rotate(inverse, p_child - p_parent), quat_multiply(inverse, q_child)

    def _edge_transforms(self, edges, xpos, xquat) -> tuple[np.ndarray, np.ndarray]:
        p_parent, q_parent = self._world_poses(tuple(e.parent for e in edges), xpos, xquat)
        p_child, q_child = self._world_poses(tuple(e.child for e in edges), xpos, xquat)
        return self._relative(p_parent, q_parent, p_child, q_child)

    def moving_transforms(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Translations ``(N, E, 3)`` (m) and quaternions ``(N, E, 4)`` (w, x, y, z) of the moving
        edges for configurations ``qpos`` ``(N, nq)`` (see :class:`JointEdges`: without forward kinematics
        where the tree allows)."""
        if self._joint_edges is not None:
            return self._joint_edges.transforms(np.atleast_2d(qpos))
        xpos, xquat = self._body_poses(np.atleast_2d(qpos))
        return self._edge_transforms(self.moving, xpos, xquat)
