"""Contact sheets of a dataset's labelled pairs, to check the labels by eye.

A seeded sample of ``sheet.fraction`` of the pairs (config/expert.yaml) is drawn; each row
shows the start | goal colour images side by side. On the start image every object carries
its index at the centroid of its visible pixels with its action label (P = push, G =
pick-place, grasp), and the optimal first object(s) are ringed in yellow; the goal image
shows the same indices where the objects belong. The title line gives the group, the image
indices, the expert cost, and the plan's first steps. Pages of ``sheet.pairs_per_page``
rows are written as sheet_NNN.png; the last line printed is a JSON summary.

    python -m sim_bridge.dataset_sheet --data data/dataset --out data/dataset/sheet
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from rearrange_common import config
from sim_bridge.dataset import Dataset

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_YELLOW, _WHITE, _BLACK = (0, 230, 255), (255, 255, 255), (0, 0, 0)  # BGR


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.4,
          color: tuple[int, int, int] = _WHITE) -> None:
    """Text with a dark outline, readable on any background."""
    cv2.putText(img, text, org, _FONT, scale, _BLACK, 3, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, color, 1, cv2.LINE_AA)


def _tile(color_rgb: np.ndarray, width: int, marks: list[tuple[np.ndarray, str, bool]]
          ) -> np.ndarray:
    """A scaled BGR tile with labels at (full-resolution) pixel positions."""
    h, w = color_rgb.shape[:2]
    s = width / w
    tile = cv2.resize(cv2.cvtColor(color_rgb, cv2.COLOR_RGB2BGR), (width, round(h * s)),
                      interpolation=cv2.INTER_AREA)
    for uv, label, ring in marks:
        if not np.all(np.isfinite(uv)):
            continue
        x, y = int(round(uv[0] * s)), int(round(uv[1] * s))
        if ring:
            cv2.circle(tile, (x, y), 13, _BLACK, 4, cv2.LINE_AA)
            cv2.circle(tile, (x, y), 13, _YELLOW, 2, cv2.LINE_AA)
        _text(tile, label, (x - 7, y + 4), 0.38, _YELLOW if ring else _WHITE)
    return tile


def pair_row(data: Dataset, index: int, width: int) -> np.ndarray:
    """start | goal of one pair with its labels and a title bar."""
    g, p = data.locate(index)
    grp = data.group(g)
    a, b = (int(v) for v in grp["pair"][p])
    sel, push, at_goal = grp["select"][p], grp["push"][p], grp["at_goal"][p]
    centres = grp["pixel_centroid"]
    n = len(grp.object_ids)
    start_marks, goal_marks = [], []
    for i in range(n):
        act = "-" if at_goal[i] else ("P" if push[i] else "G")
        start_marks.append((centres[a, i], f"{i}{act}", bool(sel[i])))
        goal_marks.append((centres[b, i], str(i), False))
    left = _tile(grp.image(a)["color"], width, start_marks)
    right = _tile(grp.image(b)["color"], width, goal_marks)
    row = np.hstack([left, np.full((left.shape[0], 4, 3), 255, np.uint8), right])
    steps = grp.plans()[p]
    plan = " ".join(f"{grp.object_ids.index(s['object'])}"
                    f"{'P' if s['action'] == 'push' else 'G'}"
                    f"{'>b' if s['to'] != 'goal' else ''}" for s in steps[:8])
    bar = np.zeros((34, row.shape[1], 3), np.uint8)
    _text(bar, f"#{index} g{grp.meta['group']} {grp.meta['scene']} start {a} -> goal {b} "
               f"cost {float(grp['cost'][p]):g} (lb {float(grp['lower_bound'][p]):g})",
          (4, 13), 0.42)
    _text(bar, f"first {[i for i in range(n) if sel[i]]}  plan {plan}", (4, 28), 0.42)
    return np.vstack([bar, row])


def sample_indices(n_pairs: int, fraction: float, seed: int) -> list[int]:
    """A seeded sample of about ``fraction`` of the pairs (at least one), sorted."""
    k = max(1, round(n_pairs * fraction))
    rng = np.random.default_rng(seed)
    return sorted(int(i) for i in rng.choice(n_pairs, size=min(k, n_pairs), replace=False))


def write_sheets(data: Dataset, out: Path, fraction: float, seed: int) -> dict:
    cfg = config.expert().sheet
    picks = sample_indices(len(data), fraction, seed)
    out.mkdir(parents=True, exist_ok=True)
    pages = []
    per = cfg.pairs_per_page
    for start in range(0, len(picks), per):
        rows = [pair_row(data, i, cfg.tile_width) for i in picks[start:start + per]]
        cols = 2  # two pairs side by side keep a page roughly square
        while len(rows) % cols:
            rows.append(np.zeros_like(rows[0]))
        grid = [np.hstack([r, np.zeros((r.shape[0], 8, 3), np.uint8), s])
                for r, s in zip(rows[0::2], rows[1::2], strict=True)]
        page = np.vstack([np.vstack([r, np.zeros((6, r.shape[1], 3), np.uint8)])
                          for r in grid])
        header = np.zeros((26, page.shape[1], 3), np.uint8)
        _text(header, f"dataset_sheet: pairs {start + 1}-{min(start + per, len(picks))} of "
                      f"{len(picks)} sampled ({fraction:.1%} of {len(data)}); label = index + "
                      "P push / G pick-place; yellow ring = optimal first object",
              (6, 17), 0.5)
        path = out / f"sheet_{len(pages):03d}.png"
        cv2.imwrite(str(path), np.vstack([header, page]))
        pages.append(str(path))
    return {"pairs": len(data), "sampled": len(picks), "fraction": fraction, "seed": seed,
            "pages": pages}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset folder")
    parser.add_argument("--out", type=Path, help="output folder (default DATA/sheet)")
    parser.add_argument("--fraction", type=float, help="override expert.yaml sheet.fraction")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    fraction = args.fraction if args.fraction is not None else config.expert().sheet.fraction
    if not 0 < fraction <= 1:
        parser.error("--fraction must be in (0, 1]")
    try:
        data = Dataset(args.data)
    except FileNotFoundError as err:
        print(json.dumps({"error": str(err)}))
        return 2
    summary = write_sheets(data, args.out or args.data / "sheet", fraction, args.seed)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
