"""Training data for the matching net and the shape autoencoder, rendered in the simulator.

Groups of objects (random training blocks/cylinders and procedural shapes, never a test
object) are put at random upright poses on the support surfaces of random variants of the
training scenes (tabletop, shelf, bins) and rendered several times - new poses, new scene,
another light direction, TinyRenderer or EGL, D415 noise - so every object is seen in several
views, partly occluded by its neighbours. The simulator's masks are used only here, as labels:
each visible object gives a masked RGB-D crop (the same ``make_crop`` the pipeline uses) and
a voxel grid (the same ``solid_grid``), from the same median-filtered depth the pipeline sees.
Each empty scene variant also gives the constraint grids, so the autoencoder sees those too.

The arrays are cached in data/perception/ under a name derived from the generation settings,
so both trainings (and a rerun) share one rendering pass.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from tqdm import tqdm

from perception_node import models
from perception_node.frames import CameraModel
from perception_node.geometry import backproject, solid_grid, support_height, to_base
from perception_node.matching import make_crop
from perception_node.procedural import procedural_objects
from perception_node.segmentation import Background, filter_depth
from rearrange_common import config
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

MIN_VISIBLE_PIXELS = 150
SCENE_POOL = 8  # random variants per training scene
_PARK = np.array([40.0, 40.0, 5.0])
SOURCES = ("train", "procedural", "test")


@dataclass
class Dataset:
    """Per-crop arrays (N first) and the constraint grids (M first)."""

    rgb: np.ndarray  # (N, S, S, 3) uint8
    depth: np.ndarray  # (N, S, S) float16
    mask: np.ndarray  # (N, S, S) bool
    extras: np.ndarray  # (N, 4) float32
    grids: np.ndarray  # (N, 4096) uint8, np.packbits of the 32^3 grid
    obj: np.ndarray  # (N,) int32 object index
    source: np.ndarray  # (N,) int8 index into SOURCES
    constraint_grids: np.ndarray  # (M, 4096) uint8
    names: list[str]
    meta: dict

    def __len__(self) -> int:
        return len(self.obj)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: getattr(self, k) for k in ("rgb", "depth", "mask", "extras", "grids",
                                                 "obj", "source", "constraint_grids")}
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, names=np.array(self.names), meta=json.dumps(self.meta),
                            **arrays)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> Dataset:
        with np.load(path, allow_pickle=False) as z:
            return cls(z["rgb"], z["depth"], z["mask"], z["extras"], z["grids"], z["obj"],
                       z["source"], z["constraint_grids"], [str(n) for n in z["names"]],
                       json.loads(str(z["meta"])))

    def unpack_grids(self, idx: np.ndarray | None = None, constraints: bool = False
                     ) -> np.ndarray:
        packed = self.constraint_grids if constraints else self.grids
        if idx is not None:
            packed = packed[idx]
        return np.unpackbits(packed, axis=1).reshape(-1, 32, 32, 32).astype(bool)


def _surfaces(layout: scenes.SceneLayout) -> list[tuple[float, np.ndarray]]:
    return [(s.z, np.array([*s.polygon.min(axis=0), *s.polygon.max(axis=0)]))
            for s in layout.surfaces]


def place(layout: scenes.SceneLayout, specs: list[ob.ObjectSpec], rng: np.random.Generator,
          clearance: float = 0.01, tries: int = 60) -> list[tuple[tuple, tuple] | None]:
    """Random collision-free upright poses on the layout's surfaces (largest objects first);
    None for an object that found no room. No physics: an upright object is at rest."""
    order = sorted(range(len(specs)), key=lambda i: -abs(g2.area(ob.footprint(specs[i]))))
    placed: list[np.ndarray] = []
    poses: list[tuple[tuple, tuple] | None] = [None] * len(specs)
    for i in order:
        spec = specs[i]
        for _ in range(tries):
            surface = layout.surfaces[int(rng.integers(len(layout.surfaces)))]
            yaw = rng.uniform(-np.pi, np.pi)
            quat = tuple(p.getQuaternionFromEuler((0.0, 0.0, yaw)))
            xy = surface.sample_xy(rng)
            fp = ob.footprint(spec, quat) + xy
            if not surface.contains_footprint(fp, step=0.01):
                continue
            grown = g2.inset(fp, -clearance)
            if any(g2.convex_overlap(grown, other) for other in placed):
                continue
            placed.append(fp)
            z = surface.z + ob.bottom_offset(spec, quat) + 1e-4
            poses[i] = ((float(xy[0]), float(xy[1]), float(z)), quat)
            break
    return poses


def _settings(n_train: int, n_proc: int, group: int, views: int, seed: int) -> dict:
    pcfg = config.perception()
    return {"train_objects": n_train, "procedural_objects": n_proc, "group_size": group,
            "views": views, "seed": seed, "crop": pcfg.matching.crop,
            "crop_margin": pcfg.matching.crop_margin,
            "depth_range_m": pcfg.matching.depth_range_m,
            "object_grid_side_m": pcfg.geometry.object_grid_side_m,
            "constraint_grid_side_m": pcfg.constraints.grid_side_m,
            "median_kernel": pcfg.segmentation.median_kernel, "version": 2}


def dataset_path(settings: dict) -> Path:
    digest = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
    return models.DATA_DIR / f"crops_{digest}.npz"


class _Renderer:
    """One world + camera per renderer, objects spawned once and moved around."""

    def __init__(self, name: str, seed: int) -> None:
        self.world = SimWorld(renderer=name)
        self.world.park()
        # The floor plane would z-fight with the table top (see tasks.load_task).
        below = config.cell().workspace.table_height - config.scenes().table.thickness
        p.resetBasePositionAndOrientation(self.world.plane, (0, 0, below), (0, 0, 0, 1),
                                          physicsClientId=self.world.client)
        self.camera = SimCamera(renderer=name, seed=seed)
        self.bodies: list[int] = []

    def spawn(self, specs: list[ob.ObjectSpec]) -> None:
        for b in self.bodies:
            p.removeBody(b, physicsClientId=self.world.client)
        self.bodies = [ob.spawn_object(self.world.client, s, _PARK + (2.0 * i, 0, 0))
                       for i, s in enumerate(specs)]

    def close(self) -> None:
        self.world.close()


def generate(n_train: int, n_proc: int, group: int, views: int, seed: int,
             renderers: tuple[str, ...] = ("tiny", "egl"), progress: bool = True) -> Dataset:
    """Render the dataset (see the module doc); deterministic for a seed."""
    pcfg = config.perception()
    rng = np.random.default_rng(seed)
    specs = ob.train_objects(rng, n_train) + procedural_objects(rng, n_proc)
    source = np.array([0] * n_train + [1] * n_proc, dtype=np.int8)
    order = rng.permutation(len(specs))  # mixed groups: blocks among compounds
    available = []
    for name in renderers:
        try:
            available.append(_Renderer(name, seed))
        except RuntimeError:  # no EGL here: TinyRenderer only
            continue
    camera = CameraModel.from_camera_info(available[0].camera.camera_info())
    kernel, m, g = pcfg.segmentation.median_kernel, pcfg.matching, pcfg.geometry
    pool = [(name, scenes.scene_params(name, rng)) for name in scenes.TRAIN_SCENES
            for _ in range(SCENE_POOL)]
    out: dict[str, list] = {k: [] for k in ("rgb", "depth", "mask", "extras", "grids", "obj",
                                            "source")}
    constraint_grids = []
    tiny = available[0]
    for name, params in tqdm(pool, desc="empty scenes", disable=not progress):
        inst = scenes.build_scene(tiny.world.client, name, params=params)
        depths = [tiny.camera.render(tiny.world.client, noise=True).depth for _ in range(3)]
        inst.remove()
        bg = Background.from_captures(depths, camera, pcfg, seed)
        table_z = min((s[0] for c in bg.constraints for s in c.supports), default=None)
        for c in bg.constraints:
            grid = solid_grid(c.points, pcfg.constraints.grid_side_m, g.grid,
                              base_z=None if c.kind == "table" else table_z)
            constraint_grids.append(np.packbits(grid.occupancy.ravel()))
    groups = [order[i:i + group] for i in range(0, len(order), group)]
    render_cfg = config.sim().render
    for members in tqdm(groups, desc="object groups", disable=not progress):
        group_specs = [specs[i] for i in members]
        for r in available:
            r.spawn(group_specs)
        for _ in range(views):
            r = available[int(rng.integers(len(available)))]
            name, params = pool[int(rng.integers(len(pool)))]
            layout = scenes.scene_layout(name, params)
            inst = scenes.build_scene(r.world.client, name, params=params)
            poses = place(layout, group_specs, rng)
            for k, (body, pose) in enumerate(zip(r.bodies, poses, strict=True)):
                pos, quat = pose if pose else (tuple(_PARK + (2.0 * k, 0, 0)), (0, 0, 0, 1))
                r.world.set_body_pose(body, pos, quat)
            light = np.asarray(render_cfg.light_direction) + rng.normal(0, 0.35, 3)
            light[2] = abs(light[2]) + 0.3
            r.camera.render_cfg = dataclasses.replace(render_cfg,
                                                      light_direction=tuple(light.tolist()))
            frame = r.camera.render(r.world.client, noise=True, rng=rng)
            inst.remove()
            depth = filter_depth(frame.depth, kernel)
            supports = _surfaces(layout)
            for k, body in enumerate(r.bodies):
                mask = (frame.mask == body) & (depth > 0)
                if poses[k] is None or np.count_nonzero(mask) < MIN_VISIBLE_PIXELS:
                    continue
                pts = to_base(backproject(depth, camera, mask)[0], camera)
                crop = make_crop(frame.color, depth, mask, pts, camera.fx, m.crop,
                                 m.crop_margin, m.depth_range_m)
                base = support_height(pts, supports, g.support_tolerance_m)
                grid = solid_grid(pts, g.object_grid_side_m, g.grid, base_z=base)
                out["rgb"].append(crop.rgb)
                out["depth"].append(crop.depth.astype(np.float16))
                out["mask"].append(crop.mask)
                out["extras"].append(crop.extras)
                out["grids"].append(np.packbits(grid.occupancy.ravel()))
                out["obj"].append(int(members[k]))
                out["source"].append(int(source[members[k]]))
    for r in available:
        r.close()
    meta = {"renderers": [r.camera.renderer for r in available], "objects": len(specs),
            "scene_pool": len(pool), "min_visible_pixels": MIN_VISIBLE_PIXELS}
    return Dataset(np.stack(out["rgb"]), np.stack(out["depth"]), np.stack(out["mask"]),
                   np.stack(out["extras"]), np.stack(out["grids"]),
                   np.array(out["obj"], np.int32), np.array(out["source"], np.int8),
                   np.stack(constraint_grids) if constraint_grids else
                   np.zeros((0, 4096), np.uint8), [s.name for s in specs], meta)


def load_or_generate(n_train: int, n_proc: int, group: int, views: int, seed: int,
                     path: Path | None = None, progress: bool = True) -> tuple[Dataset, Path,
                                                                             bool]:
    """The cached dataset for these settings, rendering it first if needed. Returns the
    dataset, its file and whether it was rendered now."""
    settings = _settings(n_train, n_proc, group, views, seed)
    path = path or dataset_path(settings)
    if path.is_file():
        data = Dataset.load(path)
        if data.meta.get("settings") == settings:
            return data, path, False
    data = generate(n_train, n_proc, group, views, seed, progress=progress)
    data.meta["settings"] = settings
    data.save(path)
    return data, path, True
