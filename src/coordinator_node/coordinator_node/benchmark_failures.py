"""benchmark_failures OUT.episodes.jsonl [--method M] [--json FILE]: why episodes failed.

For every failed episode of a benchmark log: the objects left away from their goals (true
error), and for each of them what the actors answered when it was chosen (the most frequent
refusals and failures, with counts), so a person can see which capability the failures
point at (a goal that stays occupied, a push with no pusher pose, a drop in the carry).
Ends with the reasons over all failed episodes, most frequent first, and the actions of
every episode that turned an object's up axis by more than ``--tilt-deg`` (set down on its
side, knocked over: the records' ``truth.<object>.tilted_deg``), and per carried object how
often a set-down left it over, by how it was carried (tilted grasp, turn at the place).
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter
from pathlib import Path

from rearrange_common import config, refusals

TILTED_GRASP_DEG = 10.0  # carries_tipped: a grasp this far from vertical counts as tilted
_NUMBERS = re.compile(r"-?\d+(\.\d+)?")
_NAMED = re.compile(r" <[^<>]*>$")


def reason_kind(message: str) -> str:
    """A message with its numbers and names of points blanked, so that like reasons count
    together ("path blocked: the footprint meets a constraint # cm above ...")."""
    text = message.split(";")[0]
    text = re.sub(r"\[[^\]]*\]", "[...]", text)
    text = re.sub(r"(column|object)_[\d_]+", r"\1_#", text)
    return _NUMBERS.sub("#", text)[:110]


def episode_failures(rec: dict, tau: float, top: int = 3) -> dict:
    """The objects an episode left away (id -> true error in cm) and, per object, the
    ``top`` most frequent actor answers to decisions about it that did not succeed, with
    "(aside)" where the decision sent it to a spot aside and, in <>, the true objects
    the answer names (a goal's occupant, an object in the way) where the record has them."""
    away = {k: round(100 * v, 1) for k, v in rec.get("errors", {}).items() if v > tau}
    answers: dict[str, Counter] = {k: Counter() for k in away}
    for act in rec.get("actions", []):
        name = act.get("truth_object")
        if name in answers and not act.get("success", False):
            named = sorted(set(act.get("named", {}).values()))  # the true objects it names
            who = f" <{', '.join(named)}>" if named else ""
            aside = " (aside)" if act.get("aside") else ""
            answers[name][f"{act.get('action')}{aside}: "
                          f"{reason_kind(act.get('message', ''))}{who}"] += 1
    return {"scene": rec["scene"], "method": rec["method"], "trial": rec["trial"],
            "message": rec.get("message", ""), "away_cm": away,
            "answers": {k: c.most_common(top) for k, c in answers.items()}}


def tipped(rec: dict, min_deg: float) -> list[dict]:
    """The actions of an episode that turned an object's up axis by more than ``min_deg``:
    step, action, the object acted on and the one that turned (the same one, or a neighbour
    it knocked), how far, and where that object ended from its goal (cm)."""
    out = []
    for act in rec.get("actions", []):
        for name, t in (act.get("truth") or {}).items():
            if t.get("tilted_deg", 0.0) > min_deg:
                out.append({"step": act["step"], "action": act.get("action"),
                            "moved": act.get("truth_object"), "tilted": name,
                            "tilted_deg": t["tilted_deg"],
                            "error_cm": round(100 * t.get("error", 0.0), 1)})
    return out


def carries_tipped(records: list[dict], min_deg: float,
                   tilted_grasp_deg: float = TILTED_GRASP_DEG
                   ) -> dict[str, dict[str, list[int]]]:
    """Per carried object, its set-downs ("placed") split by how it was carried (a grasp
    tilted ``tilted_grasp_deg`` or more from vertical or not, turned about the vertical at
    the place pose or not: the actor's ``tilt_deg`` and ``place_turn_deg``), each as
    [set down, of those on its side or over: the object's up axis turned by more than
    ``min_deg``]. Records without those details (older runs) are skipped."""
    out: dict[str, dict[str, list[int]]] = {}
    for rec in records:
        for act in rec.get("actions", []):
            d, name = act.get("details") or {}, act.get("truth_object")
            truth = (act.get("truth") or {}).get(name)
            if (act.get("action") != "pick_place" or not act.get("success") or truth is None
                    or "tilt_deg" not in d or "place_turn_deg" not in d):
                continue
            kind = (f"{'tilted' if d['tilt_deg'] >= tilted_grasp_deg else 'top-down'}, "
                    f"{'turned' if abs(d['place_turn_deg']) > 1e-6 else 'not turned'}")
            cell = out.setdefault(name, {}).setdefault(kind, [0, 0])
            cell[0] += 1
            cell[1] += truth.get("tilted_deg", 0.0) > min_deg
    return out


SCORE_BANDS = (0.1, 0.5, 0.9)  # carries_by_score: the GSP score bands' lower edges
HIDDEN_BANDS = (0.01, 0.1, 0.3)  # ... and those of the finger volume hidden from the camera


def carries_by_score(records: list[dict], min_deg: float,
                     bands: tuple[float, ...] = SCORE_BANDS,
                     key: str = "candidate_score") -> dict[str, list[int]]:
    """Every pick-place the arm carried out (refusals left out), by the GSP score of the
    candidate it used (the actor's ``candidate_score``; bands below ``bands[0]``, between
    consecutive edges, and from the last one up), each as [pick-places, failed (the actor
    answered a failure: the grasp closed on nothing, the object was lost), set down with its
    up axis turned past ``min_deg``]: whether the grasps the GSP itself rates poorly, tried
    when better ones do not plan, are worth trying. Records without scores are skipped.
    ``key``: another of the actor's details instead (``hidden_fingers``: the share of the
    grasp's finger volume that other objects hide from the camera, ``actor_node.occlusion``)."""
    between = [f"{a:g}-{b:g}" for a, b in zip(bands[:-1], bands[1:], strict=True)]
    names = [f"< {bands[0]:g}", *between, f">= {bands[-1]:g}"]
    out = {n: [0, 0, 0] for n in names}
    for rec in records:
        for act in rec.get("actions", []):
            d = act.get("details") or {}
            if act.get("action") != "pick_place" or d.get(key) is None \
                    or refusals.is_refusal(act.get("message", "")):
                continue
            band = names[sum(d[key] >= b for b in bands)]
            truth = (act.get("truth") or {}).get(act.get("truth_object")) or {}
            cell = out[band]
            cell[0] += 1
            cell[1] += not act.get("success")
            cell[2] += bool(act.get("success")) and truth.get("tilted_deg", 0.0) > min_deg
    return {n: c for n, c in out.items() if c[0]}


def failures_by_phase(records: list[dict]) -> dict[str, dict[str, int]]:
    """Per action, the ones the arm carried out ("done") and those that failed, by the phase
    they failed in (the actor's ``phase``: a grasp that stopped on the way down or closed on
    nothing, an object lost in the lift or the carry, a push's approach); refusals left out
    (nothing moved)."""
    out: dict[str, Counter] = {}
    for rec in records:
        for act in rec.get("actions", []):
            if refusals.is_refusal(act.get("message", "")):
                continue
            row = out.setdefault(act.get("action", "?"), Counter())
            row["done"] += 1
            if not act.get("success"):
                row[act.get("phase") or "?"] += 1
    return {a: dict(c.most_common()) for a, c in sorted(out.items())}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path, help="a benchmark's OUT.episodes.jsonl")
    ap.add_argument("--method", default=None, help="only this method's episodes")
    ap.add_argument("--json", type=Path, default=None, help="also write the report here")
    ap.add_argument("--tilt-deg", type=float, default=30.0,
                    help="list actions that turned an object's up axis by more than this")
    args = ap.parse_args(argv)
    if not args.log.is_file():
        ap.error(f"{args.log}: no such file (a benchmark writes OUT.episodes.jsonl)")
    tau = config.task().success.tau_m
    records = [json.loads(line) for line in args.log.read_text().splitlines() if line.strip()]
    chosen = [r for r in records if args.method is None or r["method"] == args.method]
    failed = [r for r in chosen if not r.get("success")]
    report, totals = [], Counter()
    for rec in sorted(failed, key=lambda r: (r["scene"], r["method"], r["trial"])):
        f = episode_failures(rec, tau)
        report.append(f)
        print(f"{f['scene']} {f['method']} trial {f['trial']}: {f['message']}")
        if not f["away_cm"]:
            print("    (no object away by ground truth)")
        for name, cm in sorted(f["away_cm"].items(), key=lambda kv: -kv[1]):
            said = "; ".join(f"{n}x {why}" for why, n in f["answers"][name]) or "never chosen"
            print(f"    {name} {cm} cm: {said}")
            for why, n in f["answers"][name]:  # over episodes, without the names
                totals[_NAMED.sub("", why)] += n
    print(f"\n{len(failed)} failed episodes of {len(records)}; answers about the objects left "
          "away, most frequent first:")
    for why, n in totals.most_common(15):
        print(f"  {n:4d}  {why}")
    tips = [{"scene": r["scene"], "method": r["method"], "trial": r["trial"],
             "success": bool(r.get("success")), **t}
            for r in chosen for t in tipped(r, args.tilt_deg)]
    print(f"\n{len(tips)} actions turned an object by more than {args.tilt_deg:g} degrees:")
    for t in tips:
        who = t["tilted"] if t["tilted"] == t["moved"] else f"{t['tilted']} (knocked)"
        print(f"  {t['scene']} {t['method']} trial {t['trial']} step {t['step']} "
              f"{t['action']} {t['moved']}: {who} {t['tilted_deg']:.0f} deg, "
              f"{t['error_cm']} cm from its goal{'' if t['success'] else ' (episode failed)'}")
    carried = carries_tipped(chosen, args.tilt_deg)
    kinds = sorted({k for by in carried.values() for k in by})
    if carried:
        print(f"\nSet-downs that left the carried object over (up axis past {args.tilt_deg:g} "
              f"deg) / set-downs, by grasp (tilted: {TILTED_GRASP_DEG:g} deg or more) and turn "
              "at the place pose:")
        print("  object            " + "".join(f"{k:>24}" for k in kinds))
        for name in sorted(carried):
            cells = [carried[name].get(k) for k in kinds]
            print(f"  {name:<18}" + "".join(f"{f'{c[1]} / {c[0]}' if c else '':>24}"
                                            for c in cells))
    by_score = carries_by_score(chosen, args.tilt_deg)
    if by_score:
        print("\nPick-places by the GSP score of the grasp used: failed / left over / carried out")
        for band, (n, bad, over) in by_score.items():
            print(f"  {band:>9}  {bad} / {over} / {n}")
    phases = failures_by_phase(chosen)
    print("\nActions carried out, and those that failed by phase:")
    for action, row in phases.items():
        how = ", ".join(f"{k} {n}" for k, n in row.items() if k != "done") or "none"
        print(f"  {action}: {row['done']} carried out; failed: {how}")
    by_hidden = carries_by_score(chosen, args.tilt_deg, HIDDEN_BANDS, "hidden_fingers")
    if by_hidden:
        print("\nPick-places by the share of the grasp's finger volume other objects hide from "
              "the camera: failed / left over / carried out")
        for band, (n, bad, over) in by_hidden.items():
            print(f"  {band:>9}  {bad} / {over} / {n}")
    out = {"log": str(args.log), "failed": len(failed), "episodes": len(records),
           "episodes_failed": report, "answers": totals.most_common(), "tipped": tips,
           "carries_tipped": carried, "carries_by_score": by_score,
           "carries_by_hidden_fingers": by_hidden, "failures_by_phase": phases}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
