"""Mesh and URDF files given by path: vertices, collision decomposition and extents.

PyBullet gives a dynamic mesh body the convex hull of all its vertices, which fills a bowl
or a mug and makes it behave like a solid. A concave mesh is therefore decomposed into convex
pieces with ``p.vhacd`` (config/objects.yaml physics.mesh_decomposition: vhacd) and the result
is cached next to the file (or in ~/.cache when that folder is read-only), keyed by the file's
content, so the slow decomposition runs once. ``hull`` keeps PyBullet's single convex hull.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet as p
import pybullet_data

from rearrange_common import config

MESH_SUFFIXES = (".obj", ".stl")


def resolve(path: str) -> str:
    """An existing file for ``path``: as given (~ and $VARS expanded), else in pybullet_data."""
    candidate = Path(os.path.expandvars(os.path.expanduser(path)))
    if candidate.is_file():
        return str(candidate.resolve())
    bundled = Path(pybullet_data.getDataPath()) / path
    if bundled.is_file():
        return str(bundled)
    raise FileNotFoundError(f"path: no such file {path!r} (nor in pybullet_data)")


def _check_mesh(path: str) -> str:
    full = resolve(path)
    if Path(full).suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"path: {path!r} is not a mesh ({', '.join(MESH_SUFFIXES)})")
    return full


@functools.lru_cache(maxsize=64)
def vertices(path: str) -> np.ndarray:
    """The mesh's vertices (N, 3) in its own units (before the spec's scale)."""
    mesh = o3d.io.read_triangle_mesh(_check_mesh(path))
    v = np.asarray(mesh.vertices, dtype=float)
    if len(v) == 0:
        raise ValueError(f"path: {path!r} has no vertices")
    return v


def visual_file(path: str) -> str:
    return _check_mesh(path)


def _cache_target(source: Path, digest: str) -> Path:
    """Next to the source, unless that folder is read-only or an installed package's."""
    name = f"{source.stem}.vhacd-{digest}.obj"
    installed = Path(pybullet_data.getDataPath()) in source.parents
    if os.access(source.parent, os.W_OK) and not installed:
        return source.parent / name
    folder = Path.home() / ".cache" / "rearrange_vhacd"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / name


@functools.lru_cache(maxsize=64)
def collision_file(path: str) -> str:
    """The file PyBullet should build the collision shape from (see the module doc)."""
    physics = config.objects().physics
    source = Path(_check_mesh(path))
    if physics.mesh_decomposition == "hull" or ".vhacd-" in source.name:
        return str(source)
    digest = hashlib.sha1(source.read_bytes() + str(physics.vhacd_resolution).encode())
    target = _cache_target(source, digest.hexdigest()[:10])
    if target.is_file():
        return str(target)
    obj_in = source
    if source.suffix.lower() != ".obj":  # vhacd reads OBJ only
        obj_in = target.with_suffix(".input.obj")
        o3d.io.write_triangle_mesh(str(obj_in), o3d.io.read_triangle_mesh(str(source)))
    client = p.connect(p.DIRECT)
    try:
        p.vhacd(str(obj_in), str(target), str(target.with_suffix(".log")),
                resolution=physics.vhacd_resolution, physicsClientId=client)
    finally:
        p.disconnect(client)
    if obj_in != source:
        obj_in.unlink(missing_ok=True)
    target.with_suffix(".log").unlink(missing_ok=True)
    if not target.is_file():
        raise RuntimeError(f"path: convex decomposition of {path!r} failed")
    return str(target)


@functools.lru_cache(maxsize=64)
def urdf_points(path: str, scale: float) -> np.ndarray:
    """Corners of every link's bounding box in the URDF's base frame (a conservative hull),
    measured by loading it once in a private PyBullet client."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(resolve(path), globalScaling=scale, physicsClientId=client)
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        inv_pos, inv_quat = p.invertTransform(pos, quat)
        corners = []
        for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
            lo, hi = p.getAABB(body, link, physicsClientId=client)
            for x in (lo[0], hi[0]):
                for y in (lo[1], hi[1]):
                    for z in (lo[2], hi[2]):
                        corners.append(p.multiplyTransforms(inv_pos, inv_quat, (x, y, z),
                                                            (0, 0, 0, 1))[0])
    finally:
        p.disconnect(client)
    return np.array(corners)
