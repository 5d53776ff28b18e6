"""Relabel a dataset's pairs with the expert as config/expert.yaml now sets it up.

The labels depend only on the stored ground truth (scene, object specs, poses and supports of
each image), never on the images, so a change to the planner's rules (``planner.path_obstacles``
say) needs no new rendering: this replans every stored pair and rewrites the label arrays of
each group file in place. The images, masks and cached node features stay as they are.

    python -m sim_bridge.relabel_dataset --data data/dataset --workers 2

A pair the new rules make infeasible, or leave with nothing to do, is dropped and counted in
the group's ``pairs_skipped`` (``relabel_infeasible``, ``relabel_nothing_to_do``). A group is
finished when its meta records the current planner settings, so an interrupted run resumes
with the same command. The run ends by rewriting pairs.jsonl and the dataset card; the last
line printed is the card as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from rearrange_common import config
from rearrange_common.parallel import imap_progress
from sim_bridge import dataset as ds
from sim_bridge.generate_dataset import label_pairs, planner_settings, write_index_and_card
from sim_bridge.objects import ObjectSpec

LABEL_KEYS = ("pair", "cost", "lower_bound", "expanded", "plan_ms", "select", "push",
              "at_goal", "direct", "first_to_buffer", "occupant", "first_cost", "plans")
"""The arrays of a group file that the expert writes (everything else comes from the cell)."""


def is_current(meta: dict) -> bool:
    """Labelled under the planner settings (and tau) config/ holds now."""
    return meta.get("planner") == planner_settings()


def relabel_group(path: Path) -> dict:
    """Replan one group's stored pairs and rewrite its labels; returns its summary."""
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files if key != "meta"}
        meta = json.loads(str(data["meta"]))
    if is_current(meta):
        return {"group": meta["group"], "skipped": True}
    t0 = time.perf_counter()
    specs = [ObjectSpec.from_dict(s) for s in meta["specs"]]
    names = meta["surfaces"]
    surfaces = [[names[s] for s in row] for row in arrays["surface"]]
    order = [(int(a), int(b)) for a, b in arrays["pair"]]
    before, cost_before = len(order), float(arrays["cost"].sum())
    labels, _, skipped = label_pairs(meta["scene"], meta["scene_params"], specs,
                                     arrays["poses"].tolist(), surfaces, order, before)
    changed = changed_first_moves(arrays, labels)
    arrays.update(labels)
    kept = {key: meta["pairs_skipped"].get(key, 0) for key in meta["pairs_skipped"]
            if not key.startswith("relabel_")}
    kept.update({f"relabel_{key}": val for key, val in skipped.items()})
    seconds = round(time.perf_counter() - t0, 3)
    meta.update({"pairs_skipped": kept, "path_obstacles": config.expert().planner.path_obstacles,
                 "tau_m": config.task().success.tau_m, "planner": planner_settings()})
    meta["seconds"]["relabel"] = seconds
    ds.write_group(path, arrays, meta)
    return {"group": meta["group"], "pairs_before": before, "pairs": len(labels["pair"]),
            "cost_before": cost_before, "cost": float(labels["cost"].sum()), "seconds": seconds,
            "first_moves_changed": changed}


def changed_first_moves(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> int:
    """How many of the pairs labelled both times got another set of optimal first objects
    (what the coordinator learns to pick), so that a relabelling says how much it moved."""
    before = {tuple(int(v) for v in pair): sel for pair, sel in zip(old["pair"], old["select"],
                                                                      strict=True)}
    return sum(1 for pair, sel in zip(new["pair"], new["select"], strict=True)
               if (key := tuple(int(v) for v in pair)) in before
               and not np.array_equal(before[key], sel))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset folder")
    parser.add_argument("--workers", type=int, default=2, help="processes")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    paths = ds.Dataset(args.data).paths
    if not paths:
        parser.error(f"no group files under {args.data / ds.GROUPS_DIR}")
    t0 = time.perf_counter()
    totals = {"relabelled_groups": 0, "pairs_before": 0, "pairs": 0, "cost_before": 0.0,
              "cost": 0.0, "first_moves_changed": 0}
    for res in imap_progress(relabel_group, paths, args.workers, "groups"):
        if not res.get("skipped"):
            totals["relabelled_groups"] += 1
            for key in ("pairs_before", "pairs", "cost_before", "cost", "first_moves_changed"):
                totals[key] += res[key]
    summary = {"relabelled_groups": totals["relabelled_groups"],
               "pairs_before": totals["pairs_before"], "pairs_after": totals["pairs"],
               "mean_cost_before": round(totals["cost_before"] / max(totals["pairs_before"], 1), 3),
               "mean_cost_after": round(totals["cost"] / max(totals["pairs"], 1), 3),
               "first_moves_changed": totals["first_moves_changed"],
               "wall_s": round(time.perf_counter() - t0, 1)}
    print(json.dumps(summary), file=sys.stderr)
    card_path = args.data / ds.CARD_JSON
    old = json.loads(card_path.read_text()) if card_path.exists() else {}
    card = write_index_and_card(args.data, old.get("time", {}).get("run_wall_s", 0.0),
                                old.get("failed_groups", []))
    print(json.dumps(card))
    return 0


if __name__ == "__main__":
    sys.exit(main())
