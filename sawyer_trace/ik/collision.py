"""Whether a solution touches the robot itself or the scene: MuJoCo's collision test, and an exact screen in
numpy that runs it only where a contact is possible.

A converged configuration is unreachable when ``mj_collision`` finds a contact deeper than
:data:`CONTACT_TOLERANCE` (1 µm) there (:meth:`Collisions.contacts`).

**The screen** (:class:`ContactScreen`). With every joint but the arm's fixed (at the path's start), each
collision geom is fixed in the frame of one step of the arm's :class:`~sawyer_trace.kinematics.HingeChain` (its
nearest ancestor on the chain) or in the world. A pair of geoms fixed in one frame, or moved relative to each
other by one arm joint only, is decided once, over the joint's whole turn; the others are screened per
configuration with MuJoCo's own bounding spheres (a plane is a half-space): two spheres apart cannot penetrate.
For many configurations at once (the frames of ``HingeChain.site(..., frames=...)``) this leaves MuJoCo the few
that may touch.
"""

from __future__ import annotations

import functools
import math
import weakref

import mujoco
import numpy as np

from sawyer_trace.kinematics import HingeChain, soa_apply

#: A contact is a collision when deeper than this (m). Shallower ones are geoms that touch by construction, their
#: distance zero but for rounding: MuJoCo 4.2 puts a sphere of the official URDF's ``right_l0`` resting on the
#: pedestal's cylinder at −5.6e-17 m in some arm configurations and not in others.
CONTACT_TOLERANCE = 1e-6

#: Contact screens (:class:`ContactScreen`) per model, site and values of the joints other than the arm's.
_SCREENS: weakref.WeakKeyDictionary[mujoco.MjModel, dict[tuple, ContactScreen]] = weakref.WeakKeyDictionary()


class Collisions:
    """The collision check of the arm of ``chain`` (to site ``site_id``, joints ``arm``) on ``model``."""

    def __init__(self, model: mujoco.MjModel, chain: HingeChain | None, site_id: int, arm: np.ndarray):
        self.model, self.chain, self.site_id, self.arm = model, chain, site_id, arm

    @functools.cached_property
    def data(self) -> mujoco.MjData:
        """The MjData of the collision tests (made on first use)."""
        return mujoco.MjData(self.model)

    def contacts(self, q: np.ndarray) -> str:
        """'' when collision-free at ``q`` (no contact deeper than :data:`CONTACT_TOLERANCE`), else the deepest
        contact as 'body1/body2 N mm deep'."""
        model, data = self.model, self.data
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        deepest, pair = -CONTACT_TOLERANCE, ""
        for k in range(data.ncon):
            contact = data.contact[k]
            if contact.dist < deepest:
                deepest = contact.dist
                pair = (f"{model.body(model.geom_bodyid[contact.geom1]).name}/"
                        f"{model.body(model.geom_bodyid[contact.geom2]).name} {-deepest * 1e3:.1f} mm deep")
        return pair

    def screen(self, q_start: np.ndarray) -> ContactScreen:
        """The :class:`ContactScreen` of the arm with its other joints as in ``q_start`` (kept per model)."""
        assert self.chain is not None, "the screen needs an arm that is a chain of hinges"
        others = np.ones(self.model.nq, dtype=bool)
        others[self.model.jnt_qposadr[self.arm]] = False
        key = (self.site_id, *np.asarray(q_start, dtype=float)[others].tolist())
        screens = _SCREENS.setdefault(self.model, {})
        if key not in screens:
            screens[key] = ContactScreen(self.model, self.chain, np.asarray(q_start, dtype=float))
        return screens[key]

    def may_touch(self, q: np.ndarray, q_start: np.ndarray) -> np.ndarray:
        """(N,) bool: the configurations ``q`` (N, nq; the other joints as in ``q_start``) in which MuJoCo may
        find a contact."""
        assert self.chain is not None, "the screen needs an arm that is a chain of hinges"
        frames: list = []
        self.chain.site(q, jacobian=False, frames=frames)
        return self.screen(q_start).may_touch(frames)


class ContactScreen:
    """An exact screen in numpy before MuJoCo's collision test: which configurations of the arm *may* have a
    contact with negative distance, so that MuJoCo (:meth:`Collisions.contacts`) runs only for those.

    The geom pairs are the ones MuJoCo's collision detection can test (contype/conaffinity, different weld
    bodies, the parent filter, the model's excludes, plus its explicit pairs). Every other joint than the arm's
    keeps its value of ``q_ref`` (the path's start), so each collision geom is fixed in the frame of one step
    of the :class:`~sawyer_trace.kinematics.HingeChain` (its nearest ancestor on the chain) or in the world. A
    pair fixed in one frame, or moved relative to each other by one arm joint only, is decided here once:
    MuJoCo's ``mj_geomDistance``
    over the joint's whole turn (``SAMPLES`` angles; between two samples no point of the moving geom moves
    more than ρ·δ/2, ρ its farthest reach from the axis) either keeps it clear by more than that (the pair
    is left out) or not (MuJoCo checks it every time). The other pairs are screened per configuration with
    MuJoCo's own bounding spheres (``geom_rbound``; a plane is a half-space): a pair whose spheres are
    apart cannot penetrate. ``tests/test_ik_batched.py`` checks the screen against ``mj_collision``.
    """

    SAMPLES = 120
    SLACK = 1e-4  # m, beyond the sampling bound, for the distance query's own tolerance

    def __init__(self, model: mujoco.MjModel, chain: HingeChain, q_ref: np.ndarray):
        flags = int(model.opt.disableflags)
        self.always = bool(flags & (int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
                                    | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)))  # then: no screen
        data = mujoco.MjData(model)
        data.qpos[:] = q_ref
        mujoco.mj_kinematics(model, data)
        step_of = {b: k for k, b in enumerate(chain.bodies)}
        weld, parent = model.body_weldid, model.body_parentid

        def anchor(body: int) -> int:
            while body != 0 and body not in step_of:
                body = int(parent[body])
            return step_of.get(body, -1)

        geoms = [g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]]
        excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in model.exclude_signature}
        filter_parent = not flags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
        pairs = set()
        for i, g1 in enumerate(geoms):
            for g2 in geoms[i + 1:]:
                if not (model.geom_contype[g1] & model.geom_conaffinity[g2]
                        or model.geom_contype[g2] & model.geom_conaffinity[g1]):
                    continue
                b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
                w1, w2 = int(weld[b1]), int(weld[b2])
                if w1 == w2 or (min(b1, b2), max(b1, b2)) in excluded:
                    continue
                if filter_parent and w1 and w2 and (w1 == weld[parent[w2]] or w2 == weld[parent[w1]]):
                    continue
                pairs.add((g1, g2))
        pairs |= {(min(a, b), max(a, b)) for a, b in zip(model.pair_geom1, model.pair_geom2)}
        # each geom in the frame of its anchor step (folded rotation), from the kinematics at q_ref
        frame_pos = [data.xpos[b] for b in chain.bodies]
        frame_rot = [data.xmat[b].reshape(3, 3) @ f for b, f in zip(chain.bodies, chain.folds)]
        joint_steps = [k for k, (_, _, adr) in enumerate(chain.steps) if adr >= 0]
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        self._geoms: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}  # g -> (anchor, offset, plane normal)

        def local(g: int) -> tuple[int, np.ndarray, np.ndarray]:
            if g not in self._geoms:
                k = anchor(int(model.geom_bodyid[g]))
                centre, normal = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3)[:, 2].copy()
                if k >= 0:
                    centre = frame_rot[k].T @ (centre - frame_pos[k])
                    normal = frame_rot[k].T @ normal
                self._geoms[g] = (k, centre, normal)
            return self._geoms[g]

        screened, self.checked = [], []  # checked: pairs MuJoCo must test every time
        for g1, g2 in sorted(pairs):
            types = (int(model.geom_type[g1]), int(model.geom_type[g2]))
            if types == (plane, plane):
                continue  # MuJoCo has no plane-plane test
            (k1, _, _), (k2, _, _) = local(g1), local(g2)
            lo, hi = sorted((k1, k2))
            between = [k for k in joint_steps if lo < k <= hi]
            if len(between) <= 1 and not self.always:
                clear = self._clear_throughout(model, data, g1, g2, between, chain, q_ref)
                mujoco.mj_kinematics(model, data)  # back to q_ref (the sampling moved a joint)
                if clear is True:
                    continue
                if clear is None:
                    self.checked.append((g1, g2))
                    continue
            if plane not in types and min(model.geom_rbound[g1], model.geom_rbound[g2]) <= 0:
                self.checked.append((g1, g2))
                continue
            screened.append((g1, g2))
        self.pairs = screened
        used = sorted({g for pair in screened for g in pair})
        self._column = {g: c for c, g in enumerate(used)}
        self.geoms = used
        sphere = [(g1, g2) for g1, g2 in screened if plane not in (model.geom_type[g1], model.geom_type[g2])]
        self._sphere_a = np.array([self._column[a] for a, _ in sphere], dtype=int)
        self._sphere_b = np.array([self._column[b] for _, b in sphere], dtype=int)
        self._sphere_r2 = np.array([(model.geom_rbound[a] + model.geom_rbound[b]) ** 2 for a, b in sphere])
        self._planes = [(g1, g2) if model.geom_type[g1] == plane else (g2, g1) for g1, g2 in screened
                        if plane in (model.geom_type[g1], model.geom_type[g2])]
        self._rbound = model.geom_rbound

    def _clear_throughout(self, model, data, g1, g2, between, chain, q_ref) -> bool | None:
        """True: the pair is clear for every value of the one joint between them (or for the fixed relative
        pose); None: it may touch; False: leave it to the per-configuration screen (a query failed)."""
        fromto = np.zeros(6)
        try:
            if not between:
                return True if mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto) > self.SLACK else None
            adr = chain.steps[between[0]][2]
            joint = int(np.flatnonzero(model.jnt_qposadr == adr)[0])
            axis, point = data.xaxis[joint].copy(), data.xanchor[joint].copy()
            # the geom beyond the joint moves; its farthest reach from the axis
            mover = g2 if self._geoms[g2][0] >= between[0] else g1
            reach = float(np.linalg.norm(np.cross(data.geom_xpos[mover] - point, axis))) + model.geom_rbound[mover]
            if model.geom_type[mover] == mujoco.mjtGeom.mjGEOM_PLANE or model.geom_rbound[mover] <= 0:
                return False
            delta = 2 * math.pi / self.SAMPLES
            smallest = math.inf
            for angle in np.arange(self.SAMPLES) * delta:
                data.qpos[:] = q_ref
                data.qpos[adr] = angle
                mujoco.mj_kinematics(model, data)
                smallest = min(smallest, mujoco.mj_geomDistance(model, data, g1, g2, 1.0, fromto))
            data.qpos[:] = q_ref
            return True if smallest > reach * delta / 2 + self.SLACK else None
        except mujoco.FatalError:
            return False

    def centres(self, frames: list) -> np.ndarray:
        """World positions (G, 3, N) of the screened geoms (``geoms`` order) in the configurations of ``frames``."""
        n = frames[0][0].shape[1]
        centres = np.empty((len(self.geoms), 3, n))
        for c, g in enumerate(self.geoms):
            k, offset, _ = self._geoms[g]
            centres[c] = offset[:, None] if k < 0 else frames[k][0] + soa_apply(frames[k][1], offset)
        return centres

    def may_touch(self, frames: list) -> np.ndarray:
        """(N,) bool: the configurations whose ``frames`` (from ``HingeChain.site(..., frames=...)``) MuJoCo
        must test; the others have no contact with negative distance."""
        n = frames[0][0].shape[1]
        if self.always or self.checked:
            return np.ones(n, dtype=bool)
        centres = self.centres(frames)
        out = np.zeros(n, dtype=bool)
        if len(self._sphere_a):
            d = centres[self._sphere_a] - centres[self._sphere_b]
            d *= d
            out |= (d.sum(axis=1) <= self._sphere_r2[:, None]).any(axis=0)
        for p, g in self._planes:
            k, point, normal = self._geoms[p]
            if k >= 0:
                point = frames[k][0] + soa_apply(frames[k][1], point)
                normal = soa_apply(frames[k][1], normal)
                height = ((centres[self._column[g]] - point) * normal).sum(axis=0)
            else:
                height = normal @ (centres[self._column[g]] - point[:, None])
            out |= height <= self._rbound[g]
        return out
