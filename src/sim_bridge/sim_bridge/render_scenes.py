"""Render every scene with a sampled test task, to look at them as a user would.

For each scene (tabletop, shelf, bins, pantry, novel) a 6-object test task is sampled, loaded
into the simulated cell (Panda parked out of view) and rendered by the D415 camera in its goal
and its start state: colour, colour-mapped depth and colour-coded instance masks, plus one
labelled contact sheet of all of them, the task files, and a JSON summary.

    python -m sim_bridge.render_scenes --out out/scenes --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from matplotlib import colormaps
from tqdm import tqdm

from rearrange_common import config
from sim_bridge import scenes
from sim_bridge.sampler import sample_task
from sim_bridge.tasks import load_task, set_state, unload_task

TILE = (320, 240)  # contact-sheet tile (width, height)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def depth_image(depth: np.ndarray) -> np.ndarray:
    """Depth (m) as an RGB image: turbo over the valid range of this frame, black = no return."""
    valid = depth > 0
    if not valid.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    lo, hi = np.percentile(depth[valid], (1, 99))
    scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    rgb = (colormaps["turbo"](scaled)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def mask_image(mask: np.ndarray, objects: dict[int, str], static: set[int]) -> np.ndarray:
    """Instance mask as RGB: each object its own bright colour, the scene elements grey
    shades, the robot dark, the background black."""
    out = np.zeros((*mask.shape, 3), np.uint8)
    palette = colormaps["tab10"]
    for k, body in enumerate(sorted(objects)):
        out[mask == body] = np.array(palette(k % 10)[:3]) * 255
    for k, body in enumerate(sorted(static)):
        out[mask == body] = 90 + 25 * (k % 5)
    others = (mask >= 0) & ~np.isin(mask, [*objects, *static])
    out[others] = 40
    return out


def _label(img_rgb: np.ndarray, text: str) -> np.ndarray:
    tile = cv2.resize(cv2.cvtColor(img_rgb, cv2.COLOR_RGB2BGR), TILE,
                      interpolation=cv2.INTER_AREA)
    cv2.rectangle(tile, (0, 0), (TILE[0], 22), (0, 0, 0), -1)
    cv2.putText(tile, text, (5, 16), _FONT, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def _open_cell():
    """The simulated cell with its Panda parked out of the camera's view."""
    from sim_bridge.camera import SimCamera  # lazy: heavy, and only the CLI needs them
    from sim_bridge.world import SimWorld

    world = SimWorld()
    world.park()
    return world, SimCamera()


def render_all(out: Path, seed: int, n_objects: int, scene_names: list[str],
               object_set: str = "test", random_scene: bool = False) -> dict:
    """Sample, load, render and write everything for the given scenes; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    world, camera = _open_cell()
    rows, summary = [], {"seed": seed, "objects": n_objects, "object_set": object_set,
                         "random_scene": random_scene, "scenes": {}}
    try:
        for name in tqdm(scene_names, desc="scenes", file=sys.stderr):
            t0 = time.perf_counter()
            task = sample_task(name, n_objects, object_set, seed, random_scene=random_scene)
            t_sample = time.perf_counter() - t0
            task.save(out / f"{name}_task.json")
            loaded = load_task(world, task, "goal")
            objects = {body: oid for oid, body in loaded.items()}
            row, frames = [], {}
            for state in ("goal", "start"):
                if state == "start":
                    set_state(world, task, loaded, "start")
                t1 = time.perf_counter()
                frame = camera.render(world.client)
                frames[state] = (time.perf_counter() - t1) * 1000
                images = {"color": frame.color, "depth": depth_image(frame.depth),
                          "mask": mask_image(frame.mask, objects, set(loaded.scene.body_ids))}
                for kind, img in images.items():
                    cv2.imwrite(str(out / f"{name}_{state}_{kind}.png"),
                                cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                    row.append(_label(img, f"{name} {state} {kind}"))
                visible = {oid: int((frame.mask == body).sum()) for body, oid in objects.items()}
            rows.append(np.hstack(row))
            summary["scenes"][name] = {
                "params": task.scene_params, "sample_s": round(t_sample, 3),
                "render_ms": {k: round(v, 1) for k, v in frames.items()},
                "objects": [o.id for o in task.objects],
                "start_pixels": visible, "sampler": task.meta["sampler"]}
            unload_task(world, loaded)
    finally:
        world.close()
    sheet = np.vstack(rows)
    header = np.zeros((30, sheet.shape[1], 3), np.uint8)
    cv2.putText(header, f"render_scenes seed {seed}: {n_objects} {object_set} objects per scene; "
                        f"columns: goal colour/depth/mask, start colour/depth/mask",
                (8, 21), _FONT, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    sheet_path = out / "contact_sheet.png"
    cv2.imwrite(str(sheet_path), np.vstack([header, sheet]))
    summary["contact_sheet"] = str(sheet_path)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="task sampling seed")
    parser.add_argument("--objects", type=int, default=6, help="objects per scene")
    parser.add_argument("--scenes", nargs="+", default=list(scenes.SCENES),
                        choices=list(scenes.SCENES), help="scenes to render (default: all)")
    parser.add_argument("--object-set", choices=("test", "train"), default="test")
    parser.add_argument("--random-scene", action="store_true",
                        help="random scene variants (as in training) instead of the fixed ones")
    args = parser.parse_args(argv)
    config.cell()  # fail early on a bad config
    summary = render_all(args.out, args.seed, args.objects, args.scenes, args.object_set,
                         args.random_scene)
    brief = {k: v for k, v in summary.items() if k != "scenes"}
    brief["scenes"] = {k: {"sample_s": v["sample_s"], "render_ms": v["render_ms"]}
                       for k, v in summary["scenes"].items()}
    print(json.dumps(brief))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
