"""Parts the pen draws on (``[surface]``): a generated sphere or cylinder, or your own mesh, as geometry for the
planner (:func:`part_surface`) and as what MuJoCo collides (:func:`collision_pieces`).

A mesh file (STL, OBJ, PLY; read with trimesh) is checked once: readable, faces with area, at most
``surface.max_faces`` faces, watertight where its collision needs a closed solid (``convex``, ``sdf``). Bad
meshes are a :class:`~sawyer_trace.errors.UserError` naming ``surface.mesh``. The convex decomposition
(``collision = "convex"``, coacd) is slow: its pieces are cached in :func:`cache_dir` under the SHA-256 of the
mesh's vertices and faces and the decomposition's settings, so a second run of the same part reads them back.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sawyer_trace.atomic import atomic_open
from sawyer_trace.errors import UserError
from sawyer_trace.scenario import SurfaceConfig
from sawyer_trace.surface.geometry import CylinderSurface, MeshSurface, SphereSurface

#: Faces of smaller area than this (m², after scale) are degenerate.
MIN_FACE_AREA = 1e-14
#: The hull of a convex part holds its volume within this fraction.
CONVEX_TOLERANCE = 1e-3


def part_pose(config: SurfaceConfig) -> tuple[np.ndarray, np.ndarray]:
    """The part's rotation (3, 3) (ZYX Euler, as the mapping's tool angles) and position (3,) in the world."""
    rotation = Rotation.from_euler("ZYX", config.euler_zyx).as_matrix()
    return rotation, np.asarray(config.position, dtype=float)


@dataclass(frozen=True, eq=False)
class Part:
    """A part's mesh in its own frame (scaled), the world pose, whether it is convex and its content hash."""

    vertices: np.ndarray
    faces: np.ndarray
    rotation: np.ndarray
    position: np.ndarray
    convex: bool
    digest: str

    def world_mesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices @ self.rotation.T + self.position, self.faces, process=False)


def generated_mesh(config: SurfaceConfig):
    """The sphere or cylinder of ``config`` as a closed trimesh in its own frame (``mesh_sections`` facets around)."""
    import trimesh

    if config.kind == "sphere":
        n = config.mesh_sections
        return trimesh.creation.uv_sphere(radius=config.radius, count=[n, n // 2])
    return trimesh.creation.cylinder(radius=config.radius, height=config.length, sections=config.mesh_sections)


def _digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()


_PARTS: dict[tuple, Part] = {}


def load_part(config: SurfaceConfig, source: str | None = None) -> Part:
    """The part of ``config`` (a mesh file, or a generated sphere or cylinder), checked (module docstring);
    kept per process by the file's path, size and time and the config."""
    path = None if config.kind != "mesh" else Path(str(config.mesh))
    stamp = None
    if path is not None:
        try:
            info = path.stat()
        except OSError as error:
            raise UserError(f"cannot read the mesh: {error.strerror}", file=path, field="surface.mesh") from None
        stamp = (info.st_size, info.st_mtime_ns)
    key = (config, str(path), stamp)
    if key in _PARTS:
        return _PARTS[key]
    import trimesh

    if path is None:
        mesh = generated_mesh(config)
    else:
        try:
            mesh = trimesh.load_mesh(str(path), process=True)
        except Exception as error:  # trimesh raises many kinds for a bad file
            raise UserError(f"not a readable STL, OBJ or PLY mesh ({type(error).__name__}: {error})", file=path,
                            field="surface.mesh") from None
        if isinstance(mesh, trimesh.Scene):
            mesh = mesh.to_mesh() if mesh.geometry else None
        if mesh is None or not len(getattr(mesh, "faces", ())):
            raise UserError("the file holds no triangles", file=path, field="surface.mesh")
        mesh.apply_scale(config.scale)
    faces = np.asarray(mesh.faces)
    where = source if path is None else str(path)
    if len(faces) > config.max_faces:
        raise UserError(f"{len(faces)} faces, more than surface.max_faces = {config.max_faces}: decimate the mesh "
                        "first", file=where, field="surface.mesh")
    degenerate = int(np.count_nonzero(mesh.area_faces < MIN_FACE_AREA))
    if degenerate:
        raise UserError(f"{degenerate} degenerate faces (no area): repair the mesh", file=where, field="surface.mesh")
    needs_solid = config.collision in ("convex", "sdf") or (config.collision == "auto" and path is not None)
    if needs_solid and not mesh.is_watertight:
        raise UserError("the mesh is not watertight (a closed solid is needed for collision = "
                        f"{config.collision}); close it, or use surface.collision = \"hull\"", file=where,
                        field="surface.mesh")
    convex = bool(mesh.is_watertight and mesh.volume > 0
                  and abs(mesh.convex_hull.volume - mesh.volume) <= CONVEX_TOLERANCE * mesh.volume)
    rotation, position = part_pose(config)
    vertices = np.asarray(mesh.vertices, dtype=float)
    part = Part(vertices=vertices, faces=faces.astype(np.int64), rotation=rotation, position=position,
                convex=convex, digest=_digest(vertices, faces))
    _PARTS[key] = part
    return part


def collision_mode(config: SurfaceConfig, part: Part | None) -> str:
    """The collision ``config`` asks for, ``auto`` resolved: primitive, hull, convex or sdf."""
    if config.collision != "auto":
        return config.collision
    if config.kind in ("sphere", "cylinder"):
        return "primitive"
    return "hull" if part is not None and part.convex else "convex"


def cache_dir(config: SurfaceConfig) -> Path:
    """Where prepared parts are kept: ``surface.cache_dir``, else ``$SAWYER_TRACE_CACHE``, else
    ``~/.cache/sawyer-trace/parts`` (``$XDG_CACHE_HOME`` honoured)."""
    if config.cache_dir:
        return Path(config.cache_dir).expanduser()
    if os.environ.get("SAWYER_TRACE_CACHE"):
        return Path(os.environ["SAWYER_TRACE_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sawyer-trace" / "parts"


def convex_pieces(config: SurfaceConfig, part: Part) -> tuple[list[tuple[np.ndarray, np.ndarray]], bool]:
    """The part split into convex pieces by coacd (in its own frame), and whether they came from the cache."""
    key = hashlib.sha256(f"{part.digest}:coacd:{config.convex_threshold}:seed0".encode()).hexdigest()
    folder = cache_dir(config)
    file = folder / f"{key}.npz"
    if file.is_file():
        try:
            with np.load(file) as stored:
                count = int(stored["count"])
                return [(stored[f"v{i}"], stored[f"f{i}"]) for i in range(count)], True
        except (OSError, KeyError, ValueError):
            pass  # a damaged entry is rebuilt
    import coacd

    coacd.set_log_level("error")
    result = coacd.run_coacd(coacd.Mesh(part.vertices, part.faces), threshold=config.convex_threshold, seed=0)
    pieces = [(np.asarray(v, dtype=float), np.asarray(f, dtype=np.int64)) for v, f in result]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"count": np.array(len(pieces))}
        for i, (v, f) in enumerate(pieces):
            arrays[f"v{i}"], arrays[f"f{i}"] = v, f
        with atomic_open(file, "wb") as handle:
            np.savez(handle, **arrays)  # type: ignore[arg-type]
    except OSError:
        pass  # an unwritable cache only costs the next run the decomposition again
    return pieces, False


def part_surface(config: SurfaceConfig, source: str | None = None) -> SphereSurface | CylinderSurface | MeshSurface:
    """The part as exact geometry for the planner and the metrics: the analytic sphere or cylinder, or the mesh."""
    rotation, position = part_pose(config)
    if config.kind == "sphere":
        return SphereSurface(centre=position, radius=config.radius)
    if config.kind == "cylinder":
        return CylinderSurface(centre=position, axis=rotation[:, 2].copy(), radius=config.radius,
                               length=config.length)
    return _mesh_surface(load_part(config, source))


_SURFACES: dict[int, MeshSurface] = {}


def _mesh_surface(part: Part) -> MeshSurface:
    surface = _SURFACES.get(id(part))
    if surface is None or surface.mesh is None:
        surface = _SURFACES[id(part)] = MeshSurface(part.world_mesh())
    return surface
