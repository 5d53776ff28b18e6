"""label_stability --data DIR --json OUT [--samples K] [--pairs P] [--sigma-m M] [--noise-only]

How much of the expert's labels a coordinator that sees only the camera can know: the
labels (``select``, the optimal first objects; ``push``) come from the simulator's exact
poses, while the graph's locations come from perception, which places an object a few
millimetres differently from view to view. Where a goal is taken by a centimetre, or a push
path misses a neighbour by one, that error decides the label.

Two steps. First the perception's location error is measured on the dataset itself: for each
object in each image, its graph location (``graph_data``'s features, as live) minus its
simulator position, turned into the object's own yaw frame; the part that repeats for an
object (its mean there: the visible solid's centre is not the body origin, a learnable
offset) is removed, and what is left, pooled over x and y, is the noise sigma. Then each
sampled pair is replanned by the expert (``sim_bridge.expert.plan_task``, the labels' own
planner) with every object's start and goal x, y moved by sigma-sized Gaussian offsets: an
"observation" offset first, then ``samples`` hypotheses of the true poses around it (the
same sigma again, as a coordinator that knows its perception's error would weigh them). The
object most often optimal over the hypotheses is the best choice such a coordinator can make
(the Bayes choice under this noise model); scored against the true labels, its rate is an
estimate of the ceiling of ``evaluate_coordinator``'s object-selection accuracy on this
data. The same for the push label, by majority, over every object not at its goal.

This is an estimate, not a bound: the noise is Gaussian, isotropic and independent between
objects, yaw is left exact, and shape codes (which fix the sizes the planner's footprints
use) are taken as known. Writes JSON with the sigma, the per-scene ceilings and how often
the label sets change under the noise.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from rearrange_common import config


def location_residuals(locations: np.ndarray, poses: np.ndarray,
                       names: list[str]) -> np.ndarray:
    """(M, 2) location errors in each object's yaw frame, each object name's mean removed.

    ``locations`` (K, N, 3): the graph's perceived locations per image and object (NaN where
    unseen); ``poses`` (K, N, 7): the simulator's; ``names`` (N,) the objects' names (an
    object's systematic offset is shared by its views)."""
    by_name: dict[str, list[np.ndarray]] = defaultdict(list)
    for k in range(len(poses)):
        for i, name in enumerate(names):
            if not np.all(np.isfinite(locations[k, i])):
                continue
            yaw = Rotation.from_quat(poses[k, i, 3:]).as_euler("zyx")[0]
            c, s = math.cos(yaw), math.sin(yaw)
            d = locations[k, i, :2] - poses[k, i, :2]
            by_name[name].append(np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]))
    out = [np.asarray(v) - np.mean(v, axis=0) for v in by_name.values() if len(v) > 1]
    return np.concatenate(out) if out else np.zeros((0, 2))


def noise_sigma(residuals: np.ndarray) -> float:
    """The pooled per-axis standard deviation of the residuals (metres)."""
    if len(residuals) < 2:
        raise ValueError("too few repeated object views to measure the location noise")
    return float(np.sqrt(np.mean(residuals ** 2)))


def jitter(poses: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """A copy of (N, 7) poses with x, y moved by independent N(0, sigma) offsets."""
    out = np.array(poses, dtype=float, copy=True)
    out[:, :2] += rng.normal(0.0, sigma, size=(len(out), 2))
    return out


def best_choice(hypotheses: list[np.ndarray], movable: np.ndarray) -> int | None:
    """The movable object optimal in most ``hypotheses`` (each an (N,) 0/1 select row), the
    lowest index among ties; None where no hypothesis was feasible."""
    if not hypotheses:
        return None
    votes = np.sum(hypotheses, axis=0).astype(float)
    votes[~movable] = -1.0
    return int(np.argmax(votes))


def replan(scene: str, params: dict, specs, start: np.ndarray, goal: np.ndarray,
           surfaces: tuple[list, list], geometry):
    """The expert's plan for one pair with the given (N, 7) start and goal poses."""
    from sim_bridge.expert import plan_task
    from sim_bridge.tasks import Task, TaskObject

    objs = [TaskObject(s.name, s, tuple(start[i]), tuple(goal[i]), surfaces[0][i],
                       surfaces[1][i]) for i, s in enumerate(specs)]
    return plan_task(Task(scene, params, objs, config.task().success.tau_m), geometry)


def pair_ceiling(group, p: int, sigma: float, samples: int, rng: np.random.Generator,
                 geometry) -> dict | None:
    """The best choice and push majority under the noise for pair ``p`` of ``group``,
    scored against its stored labels; None where no hypothesis was feasible."""
    from sim_bridge.objects import ObjectSpec

    meta = group.meta
    specs = [ObjectSpec.from_dict(s) for s in meta["specs"]]
    names = meta["surfaces"]
    a, b = (int(v) for v in group["pair"][p])
    poses = group["poses"]
    surfaces = ([names[s] for s in group["surface"][a]], [names[s] for s in group["surface"][b]])
    select, push = group["select"][p].astype(bool), group["push"][p].astype(bool)
    movable = ~group["at_goal"][p].astype(bool)
    seen_start, seen_goal = jitter(poses[a], sigma, rng), jitter(poses[b], sigma, rng)
    selects, pushes, changed = [], [], 0
    for _ in range(samples):
        plan = replan(meta["scene"], meta["scene_params"], specs,
                      jitter(seen_start, sigma, rng), jitter(seen_goal, sigma, rng),
                      surfaces, geometry)
        if not plan.feasible:
            continue
        row = np.asarray(plan.select, dtype=bool) & ~np.asarray(plan.at_goal, dtype=bool)
        selects.append(row)
        pushes.append(np.asarray(plan.push, dtype=bool))
        changed += int(not np.array_equal(row[movable], select[movable]))
    choice = best_choice(selects, movable)
    if choice is None:
        return None
    push_vote = np.mean(pushes, axis=0) > 0.5
    return {"scene": meta["scene"], "object_ok": bool(select[choice]),
            "action_ok": (push_vote[movable] == push[movable]).tolist(),
            "set_changed": changed / len(selects), "feasible": len(selects) / samples}


def sample_pairs(dataset, count: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """``count`` (group, pair) indices drawn without replacement over the whole dataset."""
    total = len(dataset)
    picks = rng.choice(total, size=min(count, total), replace=False)
    return sorted(dataset.locate(int(i)) for i in picks)


def measure_noise(root: Path, dataset, digest: str | None = None) -> dict:
    """The location noise (``noise_sigma``) over every group with cached graph features
    (those of ``digest``, a folder under DIR/features; default the current version's), the
    number of residuals it rests on, and percentiles of the plain x-y distance between the
    graph's location and the simulator's position (offsets included)."""
    from coordinator_node.graph_data import cached_features, features_digest

    cache = root / "features" / (digest or features_digest())
    code = config.coordinator().graph.shape_code_dim  # the features are [code, location]
    res, dist = [], []
    for i, path in enumerate(dataset.paths):
        group = dataset.group(i)
        feats = cached_features(cache / (path.stem + ".pt"), group)
        if feats is None:
            continue
        loc = np.asarray(feats["objects"])[..., code:code + 3]
        loc = np.where(group["pixels"][..., None] > 0, loc, np.nan)
        res.append(location_residuals(loc, group["poses"], group.object_ids))
        d = np.linalg.norm(loc[..., :2] - group["poses"][..., :2], axis=-1).ravel()
        dist.append(d[np.isfinite(d)])
    if not res:
        raise FileNotFoundError(f"{cache}: no cached graph features; run evaluate_coordinator "
                                "or train_coordinator on the data first")
    r, d = np.concatenate(res), np.concatenate(dist)
    q = (50, 90, 95, 99)
    return {"sigma_m": noise_sigma(r), "sigma_residuals": len(r),
            "location_error_m": dict(zip([f"p{v}" for v in q],
                                         np.percentile(d, q).round(4).tolist(), strict=True)),
            "located_over_5cm": float(np.mean(d > 0.05))}


def summarise(rows: list[dict]) -> dict:
    """Object and action ceilings and label-change rates, overall and per scene."""
    def block(rs: list[dict]) -> dict:
        acts = [v for r in rs for v in r["action_ok"]]
        return {"pairs": len(rs),
                "object_selection_ceiling": float(np.mean([r["object_ok"] for r in rs])),
                "action_ceiling": float(np.mean(acts)) if acts else 1.0,
                "select_set_changed": float(np.mean([r["set_changed"] for r in rs]))}
    out = block(rows)
    out["per_scene"] = {s: block([r for r in rows if r["scene"] == s])
                        for s in sorted({r["scene"] for r in rows})}
    return out


def main(argv: list[str] | None = None) -> dict:
    from sim_bridge import expert_actions as ea
    from sim_bridge.dataset import Dataset
    from sim_bridge.scenes import scene_layout

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset folder")
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--samples", type=int, default=5, help="pose hypotheses per pair")
    parser.add_argument("--pairs", type=int, default=600, help="pairs drawn from the dataset")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sigma-m", type=float,
                        help="location noise (default: measured on the data's features)")
    parser.add_argument("--features", help="cached features to measure it on: a folder name "
                        "under DIR/features (default: the current version's)")
    parser.add_argument("--noise-only", action="store_true",
                        help="measure the location noise and stop (no replanning)")
    args = parser.parse_args(argv)
    if args.samples < 1 or args.pairs < 1:
        parser.error("--samples and --pairs must be at least 1")
    t0 = time.perf_counter()
    dataset = Dataset(args.data)
    noise: dict = {}
    if args.sigma_m is not None and not args.noise_only:
        if args.sigma_m < 0:
            parser.error("--sigma-m must not be negative")
        sigma = args.sigma_m
    else:
        noise = measure_noise(args.data, dataset, args.features)
        sigma = noise["sigma_m"]
        print(f"location noise sigma {sigma * 1000:.1f} mm ({noise['sigma_residuals']} views); "
              f"location error percentiles (mm) "
              f"{ {k: round(v * 1000, 1) for k, v in noise['location_error_m'].items()} }, "
              f"over 5 cm {noise['located_over_5cm']:.1%}")
        if args.noise_only:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"data": str(args.data), **noise}, indent=2) + "\n")
            return noise
    rng = np.random.default_rng(args.seed)
    picks = sample_pairs(dataset, args.pairs, rng)
    geometries: dict[int, object] = {}
    rows = []
    for g, p in tqdm(picks, desc="pairs"):
        group = dataset.group(g)
        if g not in geometries:
            geometries[g] = ea.SceneGeometry(scene_layout(group.meta["scene"],
                                                          group.meta["scene_params"]))
        row = pair_ceiling(group, p, sigma, args.samples, rng, geometries[g])
        if row is not None:
            rows.append(row)
    if not rows:
        raise SystemExit("no pair had a feasible hypothesis")
    report = {"data": str(args.data), **noise, "sigma_m": sigma,
              "samples": args.samples, "seed": args.seed, **summarise(rows),
              "wall_s": round(time.perf_counter() - t0, 1)}
    print(f"sigma {sigma * 1000:.1f} mm, {report['pairs']} pairs: "
          f"object selection ceiling {report['object_selection_ceiling']:.3f}, action ceiling "
          f"{report['action_ceiling']:.3f}, optimal set changed in "
          f"{report['select_set_changed']:.1%} of hypotheses")
    for scene, r in report["per_scene"].items():
        print(f"  {scene:<10} {r['pairs']:>5} pairs  object {r['object_selection_ceiling']:.3f}"
              f"  action {r['action_ceiling']:.3f}  changed {r['select_set_changed']:.1%}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
