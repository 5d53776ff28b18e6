"""Random rearrangement tasks, made the way the paper makes them (Sec. V).

Objects are dropped at random collision-free poses on the scene's support surfaces and left
to settle for the goal; a configuration is kept only if every object came to rest where it was
put (not moved, toppled, fallen off its level or out of reach) and can be seen by the camera.
The objects are then re-initialised at new random poses for the start. Infeasible tasks are
redrawn, as the paper re-initialises them: an ungraspable object may not start on another
surface than its goal's (it cannot be lifted there). Everything runs in a private PyBullet
client on ground truth, and the random stream is a seeded numpy Generator, so the same seed
gives the identical task file.
"""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from rearrange_common import config
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.tasks import Task, TaskObject, make_client, settle

_PARK = np.array([50.0, 50.0, 5.0])  # where unplaced objects wait, far from everything


@dataclass
class SamplerStats:
    """Why draws were rejected: per random pose (``draws``) and per settled configuration."""

    draws: Counter = field(default_factory=Counter)
    configurations: Counter = field(default_factory=Counter)
    goal_tried: int = 0
    start_tried: int = 0
    objects_redrawn: int = 0
    unachievable: Counter = field(default_factory=Counter)  # rejections by object name

    def to_dict(self) -> dict:
        out = {"goal_configurations_tried": self.goal_tried,
               "start_configurations_tried": self.start_tried,
               "objects_redrawn": self.objects_redrawn,
               "configuration_rejections": dict(sorted(self.configurations.items())),
               "draw_rejections": dict(sorted(self.draws.items()))}
        if self.unachievable:
            out["unachievable_objects"] = dict(sorted(self.unachievable.items()))
        return out


@dataclass(frozen=True)
class _Placed:
    pos: tuple[float, ...]
    quat: tuple[float, ...]
    surface: str


class SamplingError(RuntimeError):
    """No feasible task was found within the configured number of tries."""


@functools.cache
def _visibility_camera(scale: float):
    """A scaled copy of the cell camera (same field of view) for a cheap mask render."""
    from sim_bridge.camera import SimCamera  # lazy: rendering is the other module's job

    cam = config.cell().camera
    small = dataclasses.replace(cam, width=round(cam.width * scale),
                                height=round(cam.height * scale), fx=cam.fx * scale,
                                fy=cam.fy * scale, cx=cam.cx * scale, cy=cam.cy * scale)
    return SimCamera(camera_cfg=small)


class _Sampler:
    """State of one sample_task call: the private client, its scene and object bodies."""

    def __init__(self, scene: scenes.SceneInstance, specs: list[ob.ObjectSpec],
                 rng: np.random.Generator, stats: SamplerStats,
                 reach: float | None = None) -> None:
        """``reach``: how far from the base an object may be (default: the workspace's)."""
        self.cfg = config.scenes().sampler
        self.scene, self.specs, self.rng, self.stats = scene, specs, rng, stats
        self.client = scene.client
        self.bodies = [ob.spawn_object(self.client, s, _PARK + (3.0 * i, 0, 0))
                       for i, s in enumerate(specs)]
        self.graspable = [ob.is_graspable(s) for s in specs]
        areas = [abs(g2.area(ob.footprint(s))) for s in specs]
        self.order = sorted(range(len(specs)), key=lambda i: -areas[i])  # big ones first
        self.reach = reach if reach is not None else config.cell().workspace.max_reach

    def remove(self) -> None:
        for body in self.bodies:
            p.removeBody(body, physicsClientId=self.client)

    def _collides(self, body: int, others: list[int]) -> bool:
        c = self.client
        for other in others:
            if p.getClosestPoints(body, other, self.cfg.object_clearance, physicsClientId=c):
                return True
        return any(p.getClosestPoints(body, s, 0.0, physicsClientId=c)
                   for s in self.scene.body_ids)

    def _draw(self, i: int, placed: list[int], goal: list[_Placed] | None) -> _Placed | None:
        """A random collision-free resting pose for object i, or None after all tries."""
        spec, body, cfg = self.specs[i], self.bodies[i], self.cfg
        for _ in range(cfg.placement_tries):
            surface = self.scene.surfaces[self.rng.integers(len(self.scene.surfaces))]
            if goal is not None and not self.graspable[i] and surface.name != goal[i].surface:
                self.stats.draws["ungraspable_level_change"] += 1
                continue
            yaw = self.rng.uniform(-np.pi, np.pi)
            quat = tuple(Rotation.from_euler("z", yaw).as_quat())
            xy = surface.sample_xy(self.rng)
            if not surface.contains_footprint(ob.footprint(spec, quat) + xy):
                self.stats.draws["off_surface"] += 1
                continue
            z = surface.z + ob.bottom_offset(spec, quat) + cfg.drop_height
            top = surface.z + ob.height(spec, quat)
            if np.linalg.norm([xy[0], xy[1], top]) > self.reach:
                self.stats.draws["unreachable"] += 1
                continue
            if goal is not None and np.linalg.norm(
                    np.subtract((*xy, z), goal[i].pos)) < cfg.min_displacement:
                self.stats.draws["at_goal"] += 1
                continue
            ob.place_body(self.client, body, (*xy, z), quat)
            if self._collides(body, placed):
                self.stats.draws["collision"] += 1
                continue
            return _Placed((float(xy[0]), float(xy[1]), float(z)), quat, surface.name)
        return None

    def configuration(self, goal: list[_Placed] | None = None) -> list[_Placed] | None:
        """Drop every object (start if ``goal`` is given) and keep the settled poses."""
        c = self.client
        for i, body in enumerate(self.bodies):
            ob.place_body(c, body, _PARK + (3.0 * i, 0, 0))
        drawn: dict[int, _Placed] = {}
        for i in self.order:
            pose = self._draw(i, [self.bodies[j] for j in drawn], goal)
            if pose is None:
                self.stats.configurations["no_free_spot"] += 1
                return None
            drawn[i] = pose
        settle(c, self.bodies)
        result = []
        for i in range(len(self.specs)):
            reason, final = self._check(i, drawn[i])
            if reason is None and goal is not None and np.linalg.norm(
                    np.subtract(final.pos, goal[i].pos)) < self.cfg.min_displacement:
                reason = "at_goal"  # settled back into its goal's neighbourhood
            if reason:
                self.stats.configurations[reason] += 1
                return None
            result.append(final)
        if not self._visible():
            self.stats.configurations["hidden"] += 1
            return None
        return result

    def _check(self, i: int, placed: _Placed) -> tuple[str | None, _Placed]:
        """Did object i stay where it was dropped? Returns (reason or None, settled pose)."""
        cfg, spec = self.cfg, self.specs[i]
        pos, quat = p.getBasePositionAndOrientation(self.bodies[i], physicsClientId=self.client)
        final = _Placed(tuple(pos), tuple(quat), placed.surface)
        up = Rotation.from_quat(quat).apply((0, 0, 1))[2]
        surface = self.scene.surface(placed.surface)
        bottom = pos[2] - ob.bottom_offset(spec, placed.quat)
        if np.degrees(np.arccos(np.clip(up, -1, 1))) > cfg.max_tilt_deg:
            return "toppled", final
        if abs(bottom - surface.z) > cfg.level_tolerance:
            return "off_level", final
        if np.linalg.norm(np.subtract(pos[:2], placed.pos[:2])) > cfg.max_shift:
            return "moved", final
        if not surface.contains_point(np.array(pos[:2]), config.scenes().common.surface_margin):
            return "left_surface", final
        if np.linalg.norm([pos[0], pos[1], surface.z + ob.height(spec, quat)]) > self.reach:
            return "unreachable", final
        return None, final

    def _visible(self) -> bool:
        """Every object shows at least min_visible_pixels to the camera (at full resolution)."""
        scale = self.cfg.visibility_scale
        mask = _visibility_camera(scale).render(self.client, noise=False).mask
        counts = np.bincount(mask[mask >= 0].ravel(), minlength=max(self.bodies) + 1)
        need = self.cfg.min_visible_pixels * scale * scale
        return all(counts[b] >= need for b in self.bodies)


def _ids(specs: list[ob.ObjectSpec]) -> list[str]:
    """Object ids: the spec name, made unique with a suffix where a name repeats."""
    seen: Counter = Counter(s.name for s in specs)
    used: Counter = Counter()
    out = []
    for s in specs:
        used[s.name] += 1
        out.append(s.name if seen[s.name] == 1 else f"{s.name}_{used[s.name] - 1}")
    return out


def _pose(placed: _Placed) -> tuple[float, ...]:
    return tuple(round(float(v), 6) for v in (*placed.pos, *placed.quat))


def sample_task(scene: str, n_objects: int, object_set: str = "test", seed: int = 0, *,
                scene_params: dict | None = None, random_scene: bool = False,
                accept: Callable[[Task], str | None] | None = None) -> Task:
    """A feasible task with ``n_objects`` objects of ``object_set`` in ``scene``.

    random_scene draws the scene's dimensions from their ranges (training); otherwise the
    fixed instance is used. ``scene_params`` override either. ``accept``: a further test of
    a drawn task, the reason it is not achievable or None (the benchmark's is the actors',
    ``actor_node.achievability``, which this package cannot import); a rejected draw is
    re-initialised with a new start, then a new goal configuration. The returned task's
    meta["sampler"] holds the rejection counts. Raises SamplingError when no feasible task
    is found within the configured tries.
    """
    if n_objects < 1:
        raise ValueError(f"n_objects: need at least 1, got {n_objects}")
    rng = np.random.default_rng(seed)
    cfg, stats = config.scenes().sampler, SamplerStats()
    layout_rng = rng if random_scene else None
    params = scenes.scene_params(scene, layout_rng)
    params.update(scene_params or {})
    specs = ob.choose_objects(object_set, n_objects, rng)
    client = make_client()
    try:
        instance = scenes.build_scene(client, scene, params=params)
        sampler = _Sampler(instance, specs, rng, stats, cfg.task_reach)
        failures = 0
        for _ in range(cfg.configuration_tries):
            if failures and failures % cfg.redraw_objects_after == 0:
                # Some object sets do not fit a scene at all (three wide trays for two bins):
                # the paper would re-initialise the trial, so draw new objects.
                sampler.remove()
                specs = ob.choose_objects(object_set, n_objects, rng)
                sampler = _Sampler(instance, specs, rng, stats, cfg.task_reach)
                stats.objects_redrawn += 1
            stats.goal_tried += 1
            goal = sampler.configuration()
            failures += 1
            if goal is None:
                continue
            for _ in range(cfg.start_tries):
                stats.start_tried += 1
                start = sampler.configuration(goal)
                if start is None:
                    continue
                objs = [TaskObject(oid, spec, _pose(s), _pose(g), s.surface, g.surface)
                        for oid, spec, s, g in zip(_ids(specs), specs, start, goal,
                                                   strict=True)]
                task = Task(scene, instance.params, objs, config.task().success.tau_m, seed,
                            meta={"object_set": object_set, "random_scene": random_scene})
                why = accept(task) if accept is not None else None
                if why is not None:  # re-initialised, as the paper does (Sec. V-A)
                    stats.configurations["unachievable"] += 1
                    names = {o.id: o.spec.name for o in objs}
                    stats.unachievable[names.get(why.split(":")[0], "other")] += 1
                    continue
                task.meta["sampler"] = stats.to_dict()
                return task
    finally:
        p.disconnect(client)
    raise SamplingError(f"scene {scene}: no feasible {n_objects}-object task within "
                        f"{cfg.configuration_tries} goal configurations (seed {seed}): "
                        f"{stats.to_dict()}")
