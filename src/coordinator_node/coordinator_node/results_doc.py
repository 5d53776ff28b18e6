"""results_doc --json OUT [--doc docs/results.md]: a benchmark run next to the paper.

Reads the summary JSON that ``benchmark`` writes and writes a markdown page: the paper's
Tables I-IV laid out as in the paper with our figure and the paper's in each cell, the
issue's acceptance checks computed from the run (ours at least 96 % in every scene, planning
cost at most 1.10 x the expert's, cheaper than every baseline in every scene and better on
mean success), and how the run was made (command, commit, trials, wall time).
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter
from pathlib import Path

from coordinator_node.benchmark import (
    METHODS,
    _method_order,
    _scene_order,
    git_commit,
    summarise,
)
from rearrange_common import config, refusals

# The paper's simulated results (Sec. V-A, Tables I-IV, 51 trials each): success rate (%)
# and planning cost (# actions) per scene, in METHODS order. It has no simulated "novel".
PAPER_SUCCESS = {
    "tabletop-5": (94.12, 98.04, 88.24, 94.12, 98.04, 100.00),
    "tabletop-6": (90.02, 92.16, 90.20, 98.04, 98.04, 100.00),
    "tabletop-7": (84.27, 88.24, 82.35, 90.20, 94.12, 100.00),
    "shelf": (88.24, 96.08, 82.36, 98.04, 98.04, 100.00),
    "bins": (82.35, 78.43, 72.55, 84.31, 98.04, 100.00),
    "pantry": (84.31, 82.35, 72.55, 88.24, 94.12, 100.00),
}
PAPER_COST = {
    "tabletop-5": (12.33, 10.12, 13.49, 19.41, 9.67, 8.42),
    "tabletop-6": (15.42, 15.47, 16.69, 22.13, 11.91, 10.12),
    "tabletop-7": (18.96, 18.41, 26.58, 24.27, 15.60, 13.54),
    "shelf": (16.64, 16.12, 17.58, 21.56, 14.19, 13.82),
    "bins": (20.56, 18.08, 18.91, 24.83, 15.64, 14.21),
    "pantry": (18.16, 17.45, 19.83, 22.21, 14.68, 13.65),
}
OURS, EXPERT = "hetgnn", "expert"
BASELINES = ("model", "plan", "gnn", "nerp_push")
MIN_SUCCESS, MAX_COST_RATIO = 0.96, 1.10  # issue 8's acceptance


def _paper(table: dict, scene: str, method: str) -> float | None:
    row = table.get(scene)
    return None if row is None or method not in METHODS else row[METHODS.index(method)]


def tables(rows: list[dict]) -> str:
    """The two tables, each cell "ours (paper)"."""
    methods = _method_order(r["method"] for r in rows)
    scenes = _scene_order(r["scene"] for r in rows)
    cell = {(r["scene"], r["method"]): r for r in rows}
    out = []
    for title, key, paper, scale in (("Success rate (%)", "success_rate", PAPER_SUCCESS, 100.0),
                                     ("Planning cost (# actions)", "planning_cost", PAPER_COST,
                                      1.0)):
        out += [f"### {title}: this run (paper)", "", "| | " + " | ".join(methods) + " |",
                "|---" * (len(methods) + 1) + "|"]
        for s in scenes:
            vals = []
            for m in methods:
                r = cell.get((s, m))
                ref = _paper(paper, s, m)
                text = "" if r is None else f"{scale * r[key]:.2f}"
                vals.append(text + ("" if ref is None else f" ({ref:.2f})"))
            out.append(f"| {s} | " + " | ".join(vals) + " |")
        out.append("")
    return "\n".join(out)


def acceptance(rows: list[dict]) -> list[tuple[str, bool, str]]:
    """(check, met, the figures behind it) for each of issue 8's acceptance figures that the
    run can answer."""
    cell = {(r["scene"], r["method"]): r for r in rows}
    scenes = _scene_order(r["scene"] for r in rows)
    ours = [cell[(s, OURS)] for s in scenes if (s, OURS) in cell]
    checks = []
    if ours:
        low = min(ours, key=lambda r: r["success_rate"])
        checks.append((f"ours succeeds in at least {100 * MIN_SUCCESS:.0f} % in every scene",
                       all(r["success_rate"] >= MIN_SUCCESS for r in ours),
                       f"lowest {100 * low['success_rate']:.1f} % ({low['scene']})"))
    ratios = [(s, cell[(s, OURS)]["planning_cost"] / cell[(s, EXPERT)]["planning_cost"])
              for s in scenes if (s, OURS) in cell and (s, EXPERT) in cell
              and cell[(s, EXPERT)]["planning_cost"] > 0]
    # A low cost from an episode that did little is not efficiency: the cost checks are met
    # only where ours also succeeds as often as issue 8 asks.
    short = [r["scene"] for r in ours if r["success_rate"] < MIN_SUCCESS]
    caveat = (f"; ours succeeds in under {100 * MIN_SUCCESS:.0f} % in {', '.join(short)}"
              if short else "")
    if ratios:
        worst = max(ratios, key=lambda x: x[1])
        checks.append((f"ours costs at most {MAX_COST_RATIO:.2f} x the expert in every scene",
                       all(r <= MAX_COST_RATIO for _, r in ratios) and not short,
                       f"highest {worst[1]:.2f} x ({worst[0]}){caveat}"))
    for base in BASELINES:
        pairs = [(s, cell[(s, OURS)], cell[(s, base)]) for s in scenes
                 if (s, OURS) in cell and (s, base) in cell]
        if not pairs:
            continue
        lost = [s for s, o, b in pairs if o["planning_cost"] >= b["planning_cost"]]
        checks.append((f"ours is cheaper than {base} in every scene", not lost and not short,
                       ("cheaper everywhere" if not lost else f"not in {', '.join(lost)}")
                       + caveat))
        mean_o = sum(o["success_rate"] for _, o, _ in pairs) / len(pairs)
        mean_b = sum(b["success_rate"] for _, _, b in pairs) / len(pairs)
        checks.append((f"ours beats {base} on mean success", mean_o > mean_b,
                       f"{100 * mean_o:.1f} % vs {100 * mean_b:.1f} %"))
    return checks


def refusal_reasons(records: list[dict], top: int = 12) -> list[tuple[str, str, int]]:
    """(action, reason, count) of the actor's refusals over the episodes, most common first;
    the reason is the refusal message up to its first detail (``:``, ``;`` or ``(``), with
    numbers as N (how many candidates were tried, say)."""
    counts: Counter = Counter()
    for rec in records:
        for act in rec.get("actions", []):
            msg = act.get("message", "")
            if act.get("success") or not refusals.is_refusal(msg):
                continue
            reason = msg[len(refusals.REFUSED):].strip()
            reason = re.sub(r"\d+", "N", re.split(r"[:;(]", reason, maxsplit=1)[0].strip())
            counts[(act["action"], reason)] += 1
    return [(a, r, n) for (a, r), n in counts.most_common(top)]


def objects_placed(records: list[dict]) -> tuple[list[str], list[str], dict]:
    """(scenes, methods, {(scene, method): (objects within tau at the end, objects)}) summed
    over the episodes (ground truth): how far failed episodes got, which a success rate of
    few trials does not show."""
    tau = config.task().success.tau_m
    placed: dict[tuple[str, str], list[int]] = {}
    for rec in records:
        errors = rec.get("errors") or {}
        if not errors:
            continue
        cell = placed.setdefault((rec["scene"], rec["method"]), [0, 0])
        cell[0] += sum(e < tau for e in errors.values())
        cell[1] += len(errors)
    scenes = _scene_order(s for s, _ in placed)
    methods = _method_order(m for _, m in placed)
    return scenes, methods, {k: (v[0], v[1]) for k, v in placed.items()}


def document(report: dict, command: str, commit: str, notes: str = "",
             source: str = "", records: list[dict] | None = None) -> str:
    rows = report["results"]
    trials = sorted({r["trials"] for r in rows})
    episodes = sum(r["trials"] for r in rows)
    wall = report.get("wall_s_this_run")
    lines = ["# Benchmark results (paper Sec. V-A, Tables I-IV)", "",
             f"Trials per scene and method: {'/'.join(map(str, trials))} (the paper: 51). "
             f"Episodes: {episodes}. Seed: {report.get('seed')}. Commit: `{commit}`.", "",
             "Reproduce:", "", f"    {command}", ""]
    if source:
        lines += [f"The tables and checks below: `python -m coordinator_node.results_doc "
                  f"--json {source}`" + ("; the notes at the end are written by hand." if notes
                                          else "."), ""]
    if wall is not None:
        lines += [f"Wall time of the run: {wall / 60:.1f} min with "
                  f"{report.get('workers', 2)} workers on this 2-core machine "
                  "(a resumed run counts only its own part).", ""]
    elif report.get("episode_wall_s_total"):
        total = report["episode_wall_s_total"]
        lines += [f"Episodes' wall time: {total / 60:.1f} min in all, about "
                  f"{total / 60 / report.get('workers', 2):.0f} min with "
                  f"{report.get('workers', 2)} workers on this 2-core machine.", ""]
    lines += ["Success: every object within tau = 3 cm of its goal at the end (ground truth), "
              "at most 2N planning steps (a step ends when the arm acts; a decision the actor "
              "refuses before moving is followed, in the same step, by the coordinator's next "
              "choice, until every object has been refused). Planning cost: "
              "push 1, pick-place 3, a push routed around an obstacle 3 (the paper's "
              "ungraspable object with no direct path, as the expert's plans are charged) for "
              "every action taken, failed episodes included; a decision the actor refused "
              "before moving costs nothing (column refused: refusals per episode).", "",
              tables(rows),
              "### Acceptance (issue 8)", "", "| check | met | figures |", "|---|---|---|"]
    lines += [f"| {name} | {'yes' if ok else 'no'} | {why} |"
              for name, ok, why in acceptance(rows)]
    lines += ["", "### Per scene and method", "",
              "| scene | method | trials | success % | cost | cost (successful) | steps "
              "| refused | decision ms | wall s / episode |", "|---" * 10 + "|"]
    for r in rows:
        ok_cost = r.get("planning_cost_successful")
        lines.append(f"| {r['scene']} | {r['method']} | {r['trials']} | "
                     f"{100 * r['success_rate']:.1f} | {r['planning_cost']:.2f} | "
                     f"{'' if ok_cost is None else f'{ok_cost:.2f}'} | {r['steps']:.1f} | "
                     f"{r.get('refused', 0):.1f} | "
                     f"{r['decision_ms_median']:.1f} | {r['wall_s_mean']:.1f} |")
    scenes, methods, placed = objects_placed(records or [])
    if placed:
        lines += ["", "### Objects within tau at the end", "",
                  "Objects within 3 cm of their goals when the episodes ended (ground truth), "
                  "of all objects, failed episodes included:", "",
                  "| | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
        for sc in scenes:
            cells = [f"{placed[(sc, m)][0]}/{placed[(sc, m)][1]}" if (sc, m) in placed else ""
                     for m in methods]
            lines.append(f"| {sc} | " + " | ".join(cells) + " |")
    reasons = refusal_reasons(records or [])
    if reasons:
        actions = [a for rec in records for a in rec.get("actions", [])]
        refused = sum(not a.get("success") and refusals.is_refusal(a.get("message", ""))
                      for a in actions)
        lines += ["", "### Why the actors refused", "",
                  f"Over these episodes the arm made {len(actions) - refused} actions and the "
                  f"actor refused {refused} decisions before moving. The most common reasons:",
                  "", "| action | reason | refusals |", "|---|---|---|"]
        lines += [f"| {a} | {r} | {n} |" for a, r, n in reasons]
    if notes:
        lines += ["", notes.strip()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="benchmark summary JSON, or "
                        "its OUT.episodes.jsonl (a run still going or stopped: its finished "
                        "episodes)")
    parser.add_argument("--seed", type=int, default=0, help="with an episodes file: the "
                        "run's --seed")
    parser.add_argument("--workers", type=int, default=2, help="with an episodes file: the "
                        "run's --workers")
    parser.add_argument("--doc", type=Path, default=Path("docs/results.md"))
    parser.add_argument("--command", help="the benchmark command line that made the run "
                        "(default: as the JSON records it)")
    parser.add_argument("--commit", help="the commit that made the run (default: as the "
                        "JSON records it, else HEAD)")
    parser.add_argument("--notes", type=Path, help="a markdown file appended to the page")
    args = parser.parse_args(argv)
    if not args.json.is_file():
        parser.error(f"--json {str(args.json)!r} does not exist (run the benchmark first)")
    episodes = args.json if args.json.suffix == ".jsonl" else \
        args.json.with_suffix(".episodes.jsonl")
    records = ([json.loads(line) for line in episodes.read_text().splitlines() if line]
               if episodes.is_file() else [])
    if args.json.suffix == ".jsonl":
        report = {"results": summarise(records), "seed": args.seed, "workers": args.workers,
                  "episode_wall_s_total": sum(r["wall_s"] for r in records)}
    else:
        report = json.loads(args.json.read_text())
    if not report.get("results"):
        parser.error(f"{args.json} holds no results")
    command = args.command or report.get("command") or "python -m coordinator_node.benchmark"
    commit = args.commit or report.get("commit") or git_commit()
    notes = args.notes.read_text() if args.notes else ""
    text = document(report, command, commit, notes, str(args.json), records)
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    args.doc.write_text(text)
    print(text)
    return text


if __name__ == "__main__":
    main()
