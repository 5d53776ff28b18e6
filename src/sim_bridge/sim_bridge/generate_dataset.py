"""Generate the training dataset (paper Sec. IV-E): RGB-D images, expert-labelled pairs.

Images come in groups: one random set of TRAIN objects in one random TRAIN constraint layout
(tabletop, shelf or bins variant), dropped and settled in ``images_per_group`` configurations
by the task sampler, so any two images of a group are a start/goal pair with the same objects
and constraints. Each image is rendered by the cell's D415 (arm parked out of view) with
ground-truth masks, and the empty scene once more for the constraint point sets. Pairs are
drawn within a group and labelled by the expert planner (sim_bridge.expert); infeasible pairs
and pairs with nothing to do are skipped.

    python -m sim_bridge.generate_dataset --images 3000 --pairs 30000 --out data/dataset \
        --workers 2 --seed 0

Group g draws from the seed sequence (S, g), so groups are independent of each other and of
the worker that made them: an interrupted run resumes with the same command, skipping the
finished group files. The run ends by writing pairs.jsonl and the dataset card (card.json,
card.md); the last line printed is the card as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from rearrange_common import config
from rearrange_common.parallel import imap_progress
from sim_bridge import dataset as ds
from sim_bridge import expert_actions as ea
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.expert import PLANNER_REVISION, plan_task
from sim_bridge.sampler import SamplerStats, _Sampler
from sim_bridge.tasks import Task, TaskObject, make_client

_FAR = np.array([40.0, 40.0, 2.0])  # where objects wait while the empty scene is rendered


@dataclass(frozen=True)
class GroupSpec:
    index: int
    images: int
    pairs: int


@dataclass(frozen=True)
class Draw:
    """What groups are drawn from: the training set by default (expert.yaml dataset.scenes,
    random training objects); held-out data takes the test objects and other scenes."""

    scenes: tuple[str, ...]
    object_set: str = "train_full"


class GroupError(RuntimeError):
    """No layout / object set gave enough valid configurations within the tries."""


def planner_settings() -> dict:
    """What the labels hang on: the expert planner's settings and tau, recorded in each group
    (``relabel_dataset`` replans the groups labelled under other settings)."""
    settings = dataclasses.asdict(config.expert().planner)
    if settings["buffer_min_distance"] == 0.0:  # off, as before it existed: the same labels,
        del settings["buffer_min_distance"]      # and the groups labelled before it match
    return {**settings, "tau_m": config.task().success.tau_m, "revision": PLANNER_REVISION}


def plan_groups(images: int, pairs: int, per_group: int) -> list[GroupSpec]:
    """Split the image and pair budgets into groups of ``per_group`` images (the last one
    takes the remainder, at least 2), pairs spread evenly, at most k(k-1) per group."""
    if images < 2 or pairs < 1:
        raise ValueError("need at least 2 images and 1 pair")
    n = max(1, math.ceil(images / per_group))
    sizes = [per_group] * (n - 1) + [images - per_group * (n - 1)]
    if sizes[-1] < 2 and n > 1:
        rest = sizes.pop()
        sizes[-1] += rest
    base, extra = divmod(pairs, len(sizes))
    out = []
    for g, k in enumerate(sizes):
        out.append(GroupSpec(g, k, min(base + (g < extra), k * (k - 1))))
    return out


# --- one worker process: its own simulated cell ------------------------------------------

_CELL: dict = {}


def _init_worker() -> None:
    """One PyBullet cell per process: the Panda parked out of the camera's view."""
    from perception_node.frames import CameraModel
    from sim_bridge.camera import SimCamera
    from sim_bridge.world import SimWorld

    renderer = config.expert().dataset.renderer
    world = SimWorld(renderer=renderer)
    world.park()
    below = config.cell().workspace.table_height - config.scenes().table.thickness
    p.resetBasePositionAndOrientation(world.plane, (0, 0, below), (0, 0, 0, 1),
                                      physicsClientId=world.client)
    _CELL.update(world=world, camera=SimCamera(renderer=renderer),
                 model=CameraModel.from_config())


def _sample_configurations(rng: np.random.Generator, k: int, stats: SamplerStats,
                           draw: Draw) -> tuple:
    """A random layout and object set with k settled, visible configurations."""
    cfg = config.expert().dataset
    for _ in range(cfg.group_tries):
        scene = str(rng.choice(draw.scenes))
        params = scenes.scene_params(scene, rng)
        n = int(rng.integers(cfg.objects.low, cfg.objects.high + 1))
        specs = ob.choose_objects(draw.object_set, n, rng)
        client = make_client()
        try:
            instance = scenes.build_scene(client, scene, params=params)
            sampler = _Sampler(instance, specs, rng, stats)
            configs: list = []
            for _ in range(cfg.config_tries):
                # Later images keep every ungraspable object on the first image's surface,
                # so that every pair of the group is a feasible task.
                placed = sampler.configuration(configs[0] if configs else None)
                if placed is not None:
                    configs.append(placed)
                if len(configs) == k:
                    return scene, instance.params, specs, configs
        finally:
            p.disconnect(client)
    raise GroupError(f"no {k} configurations within {cfg.group_tries} layouts")


def _labels(mask: np.ndarray, objects: list[int], statics: list[int], robot: int) -> np.ndarray:
    out = np.full(mask.shape, ds.MASK_OTHER, np.uint8)
    out[mask < 0] = ds.MASK_NONE
    out[mask == robot] = ds.MASK_ROBOT
    for i, body in enumerate(objects):
        out[mask == body] = ds.MASK_OBJECT0 + i
    for c, body in enumerate(statics):
        out[mask == body] = ds.MASK_CONSTRAINT0 + c
    return out


def _points(depth: np.ndarray, pix: np.ndarray) -> np.ndarray:
    from perception_node import geometry as pgeom

    model = _CELL["model"]
    pts, _ = pgeom.backproject(depth, model, pix)
    return pgeom.to_base(pts, model)


def _render(scene: str, params: dict, specs: list, configs: list, level: int) -> dict:
    """Render every configuration and the empty scene; per-object and constraint data."""
    from perception_node import geometry as pgeom
    from perception_node.constraints import workspace_box

    world, camera = _CELL["world"], _CELL["camera"]
    c = world.client
    instance = scenes.build_scene(c, scene, params=params)
    bodies = [ob.spawn_object(c, s, _FAR + (i, 0, 0)) for i, s in enumerate(specs)]
    statics = list(instance.bodies.values())
    surface_z = {s.name: s.z for s in instance.surfaces}
    n, k = len(specs), len(configs)
    out = {key: [] for key in ("pixels", "location", "extents", "pixel_centroid",
                               "voxel_origin", "voxels", "graspable")}
    pngs: list[bytes] = []
    try:
        for placed in [*configs, None]:
            for i, body in enumerate(bodies):
                pos, quat = ((placed[i].pos, placed[i].quat) if placed is not None
                             else (_FAR + (i, 0, 0), (0, 0, 0, 1)))
                ob.place_body(c, body, pos, quat)
            frame = camera.render(c)
            labels = _labels(frame.mask, bodies, statics, world.robot)
            depth_mm = camera.depth_to_uint16_mm(frame.depth)
            pngs += [ds.encode_png(frame.color, level), ds.encode_png(depth_mm, level),
                     ds.encode_png(labels, level)]
            if placed is None:
                break
            rows = {key: [] for key in out}
            for i, body in enumerate(bodies):
                pix = frame.mask == body
                pts = _points(frame.depth, pix)
                vs, us = np.nonzero(pix)
                grid = ds.object_voxels(pts, surface_z[placed[i].surface]) if len(pts) \
                    else pgeom.VoxelGrid(np.zeros((ds.GRID,) * 3, bool), np.zeros(3), 0.0)
                rows["pixels"].append(int(pix.sum()))
                rows["location"].append(pts.mean(axis=0) if len(pts) else np.full(3, np.nan))
                rows["extents"].append(np.ptp(pts, axis=0) if len(pts) else np.zeros(3))
                rows["pixel_centroid"].append([us.mean(), vs.mean()] if len(us)
                                              else [np.nan, np.nan])
                rows["voxel_origin"].append(grid.origin)
                rows["voxels"].append(ds.pack_voxels(grid.occupancy))
                rows["graspable"].append(ob.is_graspable(specs[i], placed[i].quat))
            for key in out:
                out[key].append(rows[key])
        # The empty scene: each constraint element's points, as the empty-scene capture.
        lo, hi = workspace_box()
        pcfg, cap = config.perception().constraints, config.expert().dataset.constraint_points
        cons = {key: [] for key in ("c_points", "c_location", "c_extents", "c_voxels",
                                    "c_voxel_origin", "c_pixels")}
        offsets = [0]
        for body in statics:
            pts = _points(frame.depth, frame.mask == body)
            pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
            pts = pgeom.subsample(pts, pcfg.max_points)
            grid = ds.constraint_voxels(pts)
            kept = pgeom.subsample(pts, cap)
            cons["c_points"].append(kept.astype(np.float16))
            offsets.append(offsets[-1] + len(kept))
            cons["c_location"].append(pts.mean(axis=0) if len(pts) else np.full(3, np.nan))
            cons["c_extents"].append(np.ptp(pts, axis=0) if len(pts) else np.zeros(3))
            cons["c_voxels"].append(ds.pack_voxels(grid.occupancy))
            cons["c_voxel_origin"].append(grid.origin)
            cons["c_pixels"].append(int((frame.mask == body).sum()))
    finally:
        for body in bodies:
            p.removeBody(body, physicsClientId=c)
        instance.remove()
    arrays = {"pixels": np.array(out["pixels"], np.int32).reshape(k, n),
              "location": np.array(out["location"], np.float32).reshape(k, n, 3),
              "extents": np.array(out["extents"], np.float32).reshape(k, n, 3),
              "pixel_centroid": np.array(out["pixel_centroid"], np.float32).reshape(k, n, 2),
              "voxel_origin": np.array(out["voxel_origin"], np.float32).reshape(k, n, 3),
              "voxels": np.array(out["voxels"], np.uint8).reshape(k, n, ds.VOXEL_BYTES),
              "graspable": np.array(out["graspable"], np.uint8).reshape(k, n)}
    arrays["c_points"] = np.concatenate(cons.pop("c_points")).reshape(-1, 3)
    arrays["c_offsets"] = np.array(offsets, np.int64)
    arrays.update({key: np.array(v, np.float32 if key != "c_pixels" else np.int32)
                   for key, v in cons.items()})
    arrays["c_voxels"] = arrays["c_voxels"].astype(np.uint8)
    sizes = np.array([len(b) for b in pngs], np.int64)
    arrays["png"] = np.frombuffer(b"".join(pngs), np.uint8)
    arrays["png_offsets"] = np.concatenate([[0], np.cumsum(sizes)])
    return arrays


def _label_pairs(rng: np.random.Generator, scene: str, params: dict, specs: list,
                 configs: list, want: int) -> tuple[dict, list, Counter]:
    """Draw ordered pairs within the group and label them with the expert."""
    k = len(configs)
    order = [(a, b) for a in range(k) for b in range(k) if a != b]
    order = [order[i] for i in rng.permutation(len(order))]
    poses = [[(*c.pos, *c.quat) for c in placed] for placed in configs]
    surfaces = [[c.surface for c in placed] for placed in configs]
    return label_pairs(scene, params, specs, poses, surfaces, order, want)


def label_pairs(scene: str, params: dict, specs: list, poses: list, surfaces: list,
                order: list[tuple[int, int]], want: int) -> tuple[dict, list, Counter]:
    """Label the pairs of ``order`` (start, goal image) with the expert until ``want`` are
    kept; infeasible pairs and pairs with nothing to do are skipped and counted. ``poses[k][i]``
    is object i's pose (x, y, z, qx, qy, qz, qw) in image k, ``surfaces[k][i]`` its support.
    Shared by generation and ``relabel_dataset``: the labels depend only on these."""
    ids = [s.name for s in specs]
    geometry = ea.SceneGeometry(scenes.scene_layout(scene, params))
    tau = config.task().success.tau_m
    rows: dict[str, list] = {key: [] for key in ("pair", "cost", "lower_bound", "expanded",
                                                 "plan_ms", "select", "push", "at_goal",
                                                 "direct", "first_to_buffer", "occupant",
                                                 "first_cost")}
    plans, skipped = [], Counter()
    for a, b in order:
        if len(plans) == want:
            break
        objs = [TaskObject(ids[i], specs[i], tuple(poses[a][i]), tuple(poses[b][i]),
                           surfaces[a][i], surfaces[b][i]) for i in range(len(specs))]
        plan = plan_task(Task(scene, params, objs, tau), geometry)
        if not plan.feasible:
            skipped["infeasible"] += 1
            continue
        if plan.cost == 0:
            skipped["nothing_to_do"] += 1
            continue
        rows["pair"].append((a, b))
        for key in ("cost", "lower_bound", "expanded", "plan_ms", "select", "push"):
            rows[key].append(getattr(plan, key))
        rows["at_goal"].append(plan.at_goal)
        rows["direct"].append(plan.direct)
        rows["first_to_buffer"].append([i in plan.first_to_buffer for i in ids])
        rows["occupant"].append([i in plan.occupants for i in ids])
        rows["first_cost"].append([c if np.isfinite(c) else np.nan for c in plan.first_cost])
        plans.append(plan.steps)
    n = len(specs)
    arrays = {"pair": np.array(rows["pair"], np.int16).reshape(-1, 2),
              "cost": np.array(rows["cost"], np.float32),
              "lower_bound": np.array(rows["lower_bound"], np.float32),
              "expanded": np.array(rows["expanded"], np.int32),
              "plan_ms": np.array(rows["plan_ms"], np.float32)}
    for key in ("select", "push", "at_goal", "direct", "first_to_buffer", "occupant"):
        arrays[key] = np.array(rows[key], np.uint8).reshape(-1, n)
    arrays["first_cost"] = np.array(rows["first_cost"], np.float32).reshape(-1, n)
    arrays["plans"] = np.array(json.dumps(plans))
    return arrays, plans, skipped


def make_group(spec: GroupSpec, out: Path, seed: int, draw: Draw | None = None) -> dict:
    """Sample, render and label one group, and write its file; returns its summary."""
    draw = draw or Draw(tuple(config.expert().dataset.scenes))
    if not _CELL:
        _init_worker()
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, spec.index])
    stats = SamplerStats()
    try:
        scene, params, specs, configs = _sample_configurations(rng, spec.images, stats, draw)
    except GroupError as err:
        return {"group": spec.index, "error": str(err)}
    t1 = time.perf_counter()
    cfg = config.expert()
    arrays = _render(scene, params, specs, configs, cfg.dataset.png_compression)
    t2 = time.perf_counter()
    labels, _, skipped = _label_pairs(rng, scene, params, specs, configs, spec.pairs)
    arrays.update(labels)
    layout = scenes.scene_layout(scene, params)
    surfaces = [s.name for s in layout.surfaces]
    arrays["poses"] = np.array([[(*c.pos, *c.quat) for c in placed] for placed in configs])
    arrays["surface"] = np.array([[surfaces.index(c.surface) for c in placed]
                                  for placed in configs], np.int8)
    camera = _CELL["model"]
    meta = {
        "version": ds.DATASET_VERSION, "group": spec.index, "seed": [seed, spec.index],
        "scene": scene, "scene_params": params, "images": len(configs),
        "object_ids": [s.name for s in specs], "specs": [s.to_dict() for s in specs],
        "object_set": draw.object_set,
        "surfaces": surfaces,
        "constraint_names": list(dict.fromkeys(b.group for b in layout.boxes)),
        "camera": {"width": camera.width, "height": camera.height,
                   "K": camera.K.tolist(), "T_base_cam": camera.T_base_cam.tolist()},
        "object_grid_side_m": config.perception().geometry.object_grid_side_m,
        "constraint_grid_side_m": config.perception().constraints.grid_side_m,
        "path_obstacles": cfg.planner.path_obstacles, "tau_m": config.task().success.tau_m,
        "planner": planner_settings(),
        "renderer": cfg.dataset.renderer,
        "pairs_wanted": spec.pairs, "pairs_skipped": dict(skipped),
        "sampler": stats.to_dict(),
        "seconds": {"sample": round(t1 - t0, 3), "render": round(t2 - t1, 3),
                    "label": round(time.perf_counter() - t2, 3)},
    }
    meta["seconds"]["total"] = round(time.perf_counter() - t0, 3)
    ds.write_group(ds.group_path(out, spec.index), arrays, meta)
    return {"group": spec.index, "scene": scene, "objects": len(specs),
            "pairs": int(len(arrays["pair"])), "seconds": meta["seconds"]["total"]}


def _run(args: tuple[GroupSpec, Path, int, Draw]) -> dict:
    return make_group(*args)


# --- the whole dataset --------------------------------------------------------------------

def write_index_and_card(out: Path, wall_s: float, errors: list[dict]) -> dict:
    """pairs.jsonl over every finished group, and the dataset card (counts, label balance,
    objects per scene, time)."""
    data = ds.Dataset(out)
    scene_groups: Counter = Counter()
    objects_per_scene: dict[str, Counter] = {}
    totals = Counter()
    seconds = []
    cost_sum = 0.0
    with open(out / ds.PAIRS_FILE, "w") as f:
        for gi, path in enumerate(data.paths):
            grp = data.group(gi)
            meta = grp.meta
            ids = grp.object_ids
            scene_groups[meta["scene"]] += 1
            objects_per_scene.setdefault(meta["scene"], Counter())[len(ids)] += 1
            seconds.append(meta["seconds"]["total"])
            sel, push, at_goal = grp["select"], grp["push"], grp["at_goal"]
            moving = at_goal == 0
            totals["images"] += grp.n_images
            totals["pairs"] += grp.n_pairs
            totals["object_labels"] += int(moving.sum())
            totals["push_labels"] += int((push * moving).sum())
            totals["first_objects"] += int(sel.sum())
            totals["first_push"] += int((sel * push).sum())
            totals["ties"] += int((sel.sum(axis=1) > 1).sum())
            for key, val in meta["pairs_skipped"].items():
                totals[f"skipped_{key}"] += val
            cost_sum += float(grp["cost"].sum())
            plans = grp.plans()
            for p_i, (a, b) in enumerate(grp["pair"]):
                f.write(json.dumps({
                    "group": meta["group"], "file": str(path.relative_to(out)), "index": p_i,
                    "scene": meta["scene"], "start": int(a), "goal": int(b),
                    "cost": float(grp["cost"][p_i]),
                    "lower_bound": float(grp["lower_bound"][p_i]),
                    "first": [ids[i] for i in np.flatnonzero(sel[p_i])],
                    "plan": plans[p_i]}) + "\n")
            grp.close()
    n_labels = max(totals["object_labels"], 1)
    card = {
        "version": ds.DATASET_VERSION, "groups": len(data.paths), "images": totals["images"],
        "pairs": totals["pairs"], "failed_groups": errors,
        "groups_per_scene": dict(sorted(scene_groups.items())),
        "objects_per_scene": {s: dict(sorted(c.items()))
                              for s, c in sorted(objects_per_scene.items())},
        "label_balance": {
            "push_fraction_of_object_labels": round(totals["push_labels"] / n_labels, 4),
            "pick_place_fraction_of_object_labels":
                round(1 - totals["push_labels"] / n_labels, 4),
            "push_fraction_of_first_objects":
                round(totals["first_push"] / max(totals["first_objects"], 1), 4),
            "selected_per_pair": round(totals["first_objects"] / max(totals["pairs"], 1), 3),
            "pairs_with_tied_first_moves": round(totals["ties"] / max(totals["pairs"], 1), 4),
        },
        "mean_cost": round(cost_sum / max(totals["pairs"], 1), 3),
        "pairs_skipped": {k[8:]: v for k, v in totals.items() if k.startswith("skipped_")},
        "path_obstacles": config.expert().planner.path_obstacles,
        "time": {"run_wall_s": round(wall_s, 1),
                 "group_compute_s": round(float(np.sum(seconds)), 1),
                 "group_mean_s": round(float(np.mean(seconds)), 2)},
    }
    (out / ds.CARD_JSON).write_text(json.dumps(card, indent=2) + "\n")
    (out / ds.CARD_MD).write_text(_card_markdown(card))
    return card


def _card_markdown(card: dict) -> str:
    lb = card["label_balance"]
    lines = [
        "# Dataset card", "",
        "Generated by `python -m sim_bridge.generate_dataset` (format: docs/dataset.md).", "",
        f"- groups: {card['groups']}, images: {card['images']}, pairs: {card['pairs']}",
        f"- groups per scene: {card['groups_per_scene']}",
        f"- objects per group, by scene: {card['objects_per_scene']}",
        f"- action labels (objects not at goal): push {lb['push_fraction_of_object_labels']}, "
        f"pick-place {lb['pick_place_fraction_of_object_labels']}",
        f"- optimal first objects: push {lb['push_fraction_of_first_objects']}; "
        f"{lb['selected_per_pair']} selected per pair; "
        f"{lb['pairs_with_tied_first_moves']} of pairs have tied first moves",
        f"- mean expert cost per pair: {card['mean_cost']}",
        f"- pairs skipped while drawing: {card['pairs_skipped']}",
        f"- direct pushing paths avoid: {card['path_obstacles']}",
        f"- time: {card['time']}",
        f"- failed groups: {len(card['failed_groups'])}", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--images", type=int, required=True, help="images in total")
    parser.add_argument("--pairs", type=int, required=True, help="start/goal pairs in total")
    parser.add_argument("--out", type=Path, required=True, help="dataset folder")
    parser.add_argument("--workers", type=int, default=2, help="processes (one cell each)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", help="comma-separated scenes to draw layouts from "
                        "(default: expert.yaml dataset.scenes; held-out: add pantry,novel)")
    parser.add_argument("--object-set", choices=ob.OBJECT_SETS, default="train_full",
                        help="random training objects (train_full: objects.yaml "
                        "coordinator_train's sizes; train_mixed: the same with random "
                        "compounds, coordinator_compounds; train: the perception data's), or "
                        "the everyday test objects")
    parser.add_argument("--images-per-group", type=int,
                        help="override expert.yaml dataset.images_per_group")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    cfg = config.expert().dataset
    draw = Draw(tuple(args.scenes.split(",")) if args.scenes else tuple(cfg.scenes),
                args.object_set)
    unknown = sorted(set(draw.scenes) - set(scenes.SCENES))
    if unknown:
        parser.error(f"unknown scenes {unknown} (known: {', '.join(scenes.SCENES)})")
    try:
        groups = plan_groups(args.images, args.pairs, args.images_per_group
                             or cfg.images_per_group)
    except ValueError as err:
        parser.error(str(err))
    args.out.mkdir(parents=True, exist_ok=True)
    pending = [g for g in groups if not ds.is_finished(ds.group_path(args.out, g.index))]
    print(json.dumps({"groups": len(groups), "pending": len(pending),
                      "finished": len(groups) - len(pending), "out": str(args.out)}),
          file=sys.stderr)
    t0 = time.perf_counter()
    jobs = [(g, args.out, args.seed, draw) for g in pending]
    errors = [res for res in imap_progress(_run, jobs, args.workers, "groups", _init_worker)
              if "error" in res]
    card = write_index_and_card(args.out, time.perf_counter() - t0, errors)
    print(json.dumps(card))
    return 0 if not errors else 1


if __name__ == "__main__":
    raise SystemExit(main())
