"""Measure perception on the held-out TEST objects in every scene, against ground truth.

    python -m perception_node.evaluate_perception --scene all --trials 20 --seed 0 \\
        --json out/perception/eval.json

For each trial a feasible test-object task is sampled in the scene's fixed instance
(sim_bridge.sampler), the empty cell is captured (objects moved away: what a real cell does
once), then the start and the goal frames are rendered with the D415 noise model and perceived
exactly as the node would (colour, depth, camera_info only). The simulator's masks and
identities are used only for scoring:

- segmentation_miou: mean IoU of predicted instances matched one-to-one to the true objects
  (Hungarian on IoU); count_accuracy: frames with exactly the true number of objects;
  constraints_reported_as_objects: predicted instances that are mostly not an object.
- matching_accuracy: start/goal pairs in which every object is associated with itself by the
  one-to-one L2 correspondence; matching_object_accuracy: the share of objects that are.
- ae_iou: reconstruction IoU of the autoencoder on the test objects' grids (held-out shapes).
- latency_ms_median: segmentation + features of one 640x480 frame with 7 objects (every frame
  with 7 objects; ``latency_ms_median_all`` over all frames).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from tqdm import tqdm

from perception_node import models
from perception_node.frames import CameraModel
from perception_node.pipeline import Observation, Perception, load_autoencoder, match
from perception_node.shape_encoder import iou
from rearrange_common import config
from sim_bridge import sampler, scenes, tasks
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

_AWAY = np.array([30.0, 30.0, 3.0])


def score_frame(obs: Observation, mask: np.ndarray, bodies: list[int]) -> dict:
    """Segmentation scores of one frame and the true body of each predicted instance."""
    gt = [mask == b for b in bodies]
    pred = [o.mask for o in obs.objects]
    ious = np.zeros((len(pred), len(gt)))
    for i, pm in enumerate(pred):
        for j, gm in enumerate(gt):
            union = np.count_nonzero(pm | gm)
            ious[i, j] = np.count_nonzero(pm & gm) / union if union else 0.0
    rows, cols = linear_sum_assignment(-ious) if ious.size else ([], [])
    identity = [-1] * len(pred)
    matched = []
    for r, c in zip(rows, cols, strict=True):
        if ious[r, c] > 0:
            identity[r] = int(c)
            matched.append(float(ious[r, c]))
    objects = np.isin(mask, bodies)
    not_object = sum(1 for pm in pred
                     if np.count_nonzero(pm & objects) < 0.5 * np.count_nonzero(pm))
    return {"count_ok": len(pred) == len(gt), "n_pred": len(pred), "n_true": len(gt),
            "ious": matched, "identity": identity, "not_object": not_object}


def matching_score(start: Observation, goal: Observation, s_score: dict, g_score: dict,
                   n: int) -> tuple[bool, int]:
    """(every object right, number of objects right) for one start/goal pair."""
    right = 0
    for i, j, _ in match(start, goal):
        a, b = s_score["identity"][i], g_score["identity"][j]
        right += a >= 0 and a == b
    return right == n, right


def _summary(frames: list[dict], pairs: list[tuple[bool, int, int]], ae: list[float],
             latencies: list[tuple[int, float]], n_latency: int) -> dict:
    ious = [v for f in frames for v in f["ious"]]
    lat7 = [ms for n, ms in latencies if n == n_latency]
    return {
        "frames": len(frames),
        "segmentation_miou": float(np.mean(ious)) if ious else 0.0,
        "segmentation_min_iou": float(np.min(ious)) if ious else 0.0,
        "count_accuracy": float(np.mean([f["count_ok"] for f in frames])) if frames else 0.0,
        "constraints_reported_as_objects": int(sum(f["not_object"] for f in frames)),
        "pairs": len(pairs),
        "matching_accuracy": float(np.mean([p[0] for p in pairs])) if pairs else 0.0,
        "matching_object_accuracy": float(sum(p[1] for p in pairs)
                                          / max(sum(p[2] for p in pairs), 1)),
        "ae_iou": float(np.mean(ae)) if ae else 0.0,
        "latency_ms_median": float(np.median(lat7)) if lat7 else None,
        "latency_frames": len(lat7),
        "latency_ms_median_all": float(np.median([ms for _, ms in latencies]))
        if latencies else None,
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--scene", default="all", help=f"one of {list(scenes.SCENES)} or all")
    ap.add_argument("--trials", type=int, default=10, help="tasks per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", type=int, default=0,
                    help="objects per task (0: perception.yaml evaluation.objects)")
    ap.add_argument("--renderer", default=None, choices=("tiny", "egl"),
                    help="default: sim.yaml render.renderer")
    ap.add_argument("--no-noise", action="store_true", help="render without D415 noise")
    ap.add_argument("--no-background", action="store_true",
                    help="no empty-scene capture: the plane-fitting fallback")
    ap.add_argument("--models", default=None, help="weights folder (default: installed)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--update-cards", action="store_true",
                    help="write the test metrics into the model cards of the evaluated weights")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    pcfg = config.perception()
    names = list(scenes.SCENES) if args.scene == "all" else [args.scene]
    for name in names:
        if name not in scenes.SCENES:
            print(f"--scene: {name!r} is not one of {list(scenes.SCENES)} or all",
                  file=sys.stderr)
            return 2
    renderer = args.renderer or config.sim().render.renderer
    world = SimWorld(renderer=renderer)
    world.park()
    cam = SimCamera(renderer=renderer, seed=args.seed)
    camera = CameraModel.from_camera_info(cam.camera_info())
    weights = {name: models.find_weights(name, args.models) for name in models.FILES}
    digests = {name: _sha(path) for name, path in weights.items()}
    perception = Perception(camera, models_dir=args.models, seed=args.seed)
    ae = load_autoencoder(args.models)
    noise = not args.no_noise
    results, everything = {}, {"frames": [], "pairs": [], "ae": [], "lat": []}
    failures = []
    t_start = time.time()
    for si, name in enumerate(names):
        n_obj = args.objects or getattr(pcfg.evaluation.objects, name)
        frames, pairs, ae_scores, lat = [], [], [], []
        for t in tqdm(range(args.trials), desc=name):
            seed = args.seed * 100000 + si * 1000 + t
            try:
                task = sampler.sample_task(name, n_obj, "test", seed=seed)
            except sampler.SamplingError as err:
                failures.append(f"{name} seed {seed}: {err}")
                continue
            loaded = tasks.load_task(world, task, "start")
            bodies = [loaded[o.id] for o in task.objects]
            for k, b in enumerate(bodies):
                world.set_body_pose(b, _AWAY + (2.0 * k, 0, 0))
            if args.no_background:
                perception.background = None
            else:
                perception.set_background([cam.render(world.client, noise=noise).depth
                                           for _ in range(pcfg.background.captures)])
            obs, scores = {}, {}
            for st in tasks.STATES:
                tasks.set_state(world, task, loaded, st)
                frame = cam.render(world.client, noise=noise)
                obs[st] = perception.observe(frame.color, frame.depth, cam.camera_info())
                scores[st] = score_frame(obs[st], frame.mask, bodies)
                frames.append(scores[st])
                lat.append((len(bodies), obs[st].latency_ms))
                matched = [k for k, ident in enumerate(scores[st]["identity"]) if ident >= 0]
                if matched:
                    grids = np.stack([obs[st].objects[k].voxels.occupancy for k in matched])
                    x = torch.from_numpy(grids[:, None].astype(np.float32))
                    with torch.no_grad():
                        ae_scores += iou(ae(x), x).tolist()
                if not scores[st]["count_ok"] or scores[st]["not_object"]:
                    failures.append(f"{name} seed {seed} {st}: {scores[st]['n_pred']} objects "
                                    f"for {scores[st]['n_true']}, "
                                    f"{scores[st]['not_object']} not objects")
            ok, right = matching_score(obs["start"], obs["goal"], scores["start"],
                                       scores["goal"], len(bodies))
            if not ok:
                failures.append(f"{name} seed {seed}: matching {right}/{len(bodies)}")
            pairs.append((ok, right, len(bodies)))
            tasks.unload_task(world, loaded)
        results[name] = _summary(frames, pairs, ae_scores, lat, pcfg.evaluation.latency_objects)
        for key, val in (("frames", frames), ("pairs", pairs), ("ae", ae_scores), ("lat", lat)):
            everything[key] += val
        print(json.dumps({name: results[name]}))
    world.close()
    overall = _summary(everything["frames"], everything["pairs"], everything["ae"],
                       everything["lat"], pcfg.evaluation.latency_objects)
    report = {
        "command": models.command_line(),
        "settings": {"scenes": names, "trials": args.trials, "seed": args.seed,
                     "renderer": renderer, "noise": noise,
                     "background": not args.no_background, "object_set": "test",
                     "torch_threads": torch.get_num_threads(),
                     "weights": {n: {"file": str(p), "sha256": digests[n]}
                                 for n, p in weights.items()},
                     "seconds": round(time.time() - t_start, 1)},
        "overall": overall, "per_scene": results, "failures": failures,
    }
    print(json.dumps({"overall": overall}, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.update_cards:
        _update_cards(report, weights, digests)
    return 0


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _update_cards(report: dict, weights: dict[str, Path], digests: dict[str, str]) -> None:
    """Add the test-set figures to the model cards (JSON and Markdown) of the weights that
    were evaluated - never to a file replaced while the evaluation ran."""
    o = report["overall"]
    test = {"matching": {"test_matching_accuracy": o["matching_accuracy"],
                         "test_matching_object_accuracy": o["matching_object_accuracy"]},
            "autoencoder": {"test_ae_iou": o["ae_iou"]}}
    for name, metrics in test.items():
        path = weights[name]
        if _sha(path) != digests[name]:
            print(f"{path} changed during the evaluation: its card is left alone",
                  file=sys.stderr)
            continue
        folder = path.parent
        state = torch.load(path, map_location="cpu", weights_only=True)
        card = state["card"]
        card["test_evaluation"] = {**metrics, "command": report["command"],
                                   **{k: report["settings"][k] for k in
                                      ("scenes", "trials", "seed", "renderer", "noise")}}
        state["card"] = card
        torch.save(state, path)
        stem = models.FILES[name].rsplit(".", 1)[0]
        (folder / f"{stem}.card.json").write_text(json.dumps(card, indent=2) + "\n")
        (folder / f"{stem}.card.md").write_text(models._markdown(card))


if __name__ == "__main__":
    sys.exit(main())
