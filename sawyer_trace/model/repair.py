"""Repairs a converted robot needs before MuJoCo simulates it well.

* inertia matrices that are not positive definite (or violate the triangle
  inequality of principal moments) get their products of inertia zeroed, then
  their principal moments raised to the smallest valid value;
* every link attached by a fixed joint keeps its frame as a site of the same
  name (``right_hand``, ``head_camera``, ...), then static bodies are fused into
  their moving parents;
* geoms are named ``BODY/visual/K`` / ``BODY/collision/K`` and put in the
  visual or the (hidden) collision group;
* collision pairs that overlap in *every* one of a set of sampled in-limit
  configurations can never separate: they become excludes. Pairs that
  separate in some sample stay, so genuine self-collisions are detected.

Every change is recorded in the :class:`~sawyer_trace.model.robot.ConversionReport`.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from sawyer_trace.errors import UserError
from sawyer_trace.model.robot import ConversionReport, ConvertOptions
from sawyer_trace.names import GEOM_GROUP_COLLISION, GEOM_GROUP_VISUAL


def inertia_is_valid(full: np.ndarray) -> bool:
    """MuJoCo's test: positive principal moments satisfying the triangle inequality A + B >= C."""
    ixx, iyy, izz, ixy, ixz, iyz = full
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.linalg.eigvalsh(matrix)
    if moments[0] <= 0:
        return False
    a, b, c = moments
    return a + b >= c * (1 - 1e-9)


def repair_inertias(spec: mujoco.MjSpec, report: ConversionReport) -> None:
    for body in spec.bodies:
        if not body.explicitinertial or np.isnan(body.fullinertia[0]):
            continue
        full = np.array(body.fullinertia, dtype=float)
        if inertia_is_valid(full):
            continue
        repaired = full.copy()
        repaired[3:] = 0.0
        what = "singular inertia matrix: products of inertia set to 0"
        if not inertia_is_valid(repaired):
            smallest = max(float(np.max(repaired[:3])), 1e-12)
            repaired[:3] = np.maximum(repaired[:3], smallest * 0.5)
            what += "; principal moments raised to satisfy the triangle inequality"
        body.fullinertia = repaired.tolist()
        report.repaired_inertias.append((body.name, what + f" (was {', '.join(f'{v:g}' for v in full)})"))


def keep_fixed_frames_and_fuse(spec: mujoco.MjSpec, fixed_links: set[str], report: ConversionReport) -> None:
    """Give each fixed link a site at its frame, then fuse static bodies into their moving ancestor."""
    for body in spec.bodies:
        if body.name in fixed_links:
            body.add_site(name=body.name, group=4)

    def moving_ancestor(body: mujoco.MjsBody) -> str:
        while body.name != "world" and not body.joints:
            body = body.parent
        return body.name

    fused = [(b.name, moving_ancestor(b)) for b in spec.bodies if b.name != "world" and not b.joints]
    spec.fuse_static()
    report.fused_bodies.extend(fused)
    for site in spec.sites:
        if site.name in fixed_links:
            report.frame_sites.append((site.name, site.parent.name))


def name_and_group_geoms(spec: mujoco.MjSpec) -> None:
    """Name every geom ``BODY/visual/K`` or ``BODY/collision/K``; visual geoms (contype 0) go to group 1,
    collision geoms to the hidden group 3 unless nothing else shows their body."""
    has_visual = {g.parent.name for g in spec.geoms if g.contype == 0 and g.conaffinity == 0}
    counts: dict[tuple[str, str], int] = {}
    for geom in spec.geoms:
        visual = geom.contype == 0 and geom.conaffinity == 0
        kind = "visual" if visual else "collision"
        key = (geom.parent.name, kind)
        if not geom.name:
            geom.name = f"{geom.parent.name}/{kind}/{counts.get(key, 0)}"
        counts[key] = counts.get(key, 0) + 1
        if visual:
            geom.group = GEOM_GROUP_VISUAL
        elif geom.parent.name in has_visual:
            geom.group = GEOM_GROUP_COLLISION
            geom.rgba = [0.2, 0.6, 0.9, 0.4]




def lowest_static_point(model: mujoco.MjModel) -> float:
    """Lowest z of the geoms fixed to the world (the pedestal's feet), from their bounding boxes."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    lows = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != 0 or int(model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE):
            continue
        center = data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3) @ model.geom_aabb[g, :3]
        half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_aabb[g, 3:]
        lows.append(center[2] - half[2])
    return float(min(lows)) if lows else 0.0


def compile_spec(spec: mujoco.MjSpec, source: Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as error:
        raise UserError(f"MuJoCo cannot compile it: {' '.join(str(error).split())}", file=source) from None


def sample_configurations(model: mujoco.MjModel, count: int, seed: int) -> np.ndarray:
    """``count`` joint configurations uniform within the joint ranges (unlimited hinges: +/- pi), qpos order."""
    rng = np.random.default_rng(seed)
    lo = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited.astype(bool), model.jnt_range[:, 1], np.pi)
    return lo + (hi - lo) * rng.random((count, model.nq))


def contact_body_pairs(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> dict[tuple[str, str], float]:
    """Body pairs in contact at configuration ``q``, with their deepest penetration (m, positive)."""
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    pairs: dict[tuple[str, str], float] = {}
    for c in data.contact[: data.ncon]:
        a = model.body(model.geom_bodyid[c.geom1]).name
        b = model.body(model.geom_bodyid[c.geom2]).name
        key = tuple(sorted((a, b)))
        pairs[key] = max(pairs.get(key, 0.0), -float(c.dist))
    return pairs


def exclude_permanent_overlaps(spec: mujoco.MjSpec, model: mujoco.MjModel, options: ConvertOptions,
                                report: ConversionReport, neutral: np.ndarray) -> None:
    data = mujoco.MjData(model)
    samples = np.vstack([neutral, sample_configurations(model, options.exclude_samples, options.seed)])
    common: dict[tuple[str, str], float] | None = None
    for q in samples:
        pairs = contact_body_pairs(model, data, q)
        common = pairs if common is None else {k: min(v, pairs[k]) for k, v in common.items() if k in pairs}
        if not common:
            return
    assert common is not None  # samples holds the neutral pose at least
    for (a, b), depth in sorted(common.items()):
        spec.add_exclude(bodyname1=a, bodyname2=b)
        report.excludes.append((a, b, f"in contact in all {len(samples)} sampled configurations "
                                      f"(neutral pose and {options.exclude_samples} random in-limit ones), "
                                      f"at least {depth * 1000:.1f} mm deep"))

