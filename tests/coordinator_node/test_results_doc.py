"""results_doc: the paper's tables beside a run, and the acceptance checks computed from it."""

import json

from coordinator_node import results_doc


def _row(scene, method, success, cost):
    return {"scene": scene, "method": method, "trials": 5, "success_rate": success,
            "planning_cost": cost, "planning_cost_successful": cost, "steps": 4.0,
            "decision_ms_median": 3.0, "wall_s_mean": 30.0}


def _rows(ours_success=1.0, ours_cost=10.0):
    rows = []
    for scene in ("tabletop-5", "novel"):
        rows += [_row(scene, "model", 0.8, 14.0), _row(scene, "plan", 0.9, 13.0),
                 _row(scene, "gnn", 0.7, 15.0), _row(scene, "nerp_push", 0.9, 16.0),
                 _row(scene, "hetgnn", ours_success, ours_cost), _row(scene, "expert", 1.0, 9.5)]
    return rows


def test_tables_put_the_paper_beside_the_run():
    text = results_doc.tables(_rows())
    assert "| tabletop-5 | 80.00 (94.12) | 90.00 (98.04) |" in text
    assert "| tabletop-5 | 14.00 (12.33) |" in text
    # the paper has no simulated novel scene: our figure alone
    assert "| novel | 80.00 | 90.00 |" in text


def test_acceptance_met_and_missed():
    met = {name: ok for name, ok, _ in results_doc.acceptance(_rows())}
    assert all(met.values()) and len(met) == 2 + 2 * len(results_doc.BASELINES)
    # 95 % success and 1.2 x the expert's cost, dearer than plan: those checks fail
    missed = {name: (ok, why) for name, ok, why in
              results_doc.acceptance(_rows(ours_success=0.95, ours_cost=13.5))}
    assert missed["ours succeeds in at least 96 % in every scene"] == (
        False, "lowest 95.0 % (tabletop-5)")
    assert not missed["ours costs at most 1.10 x the expert in every scene"][0]
    assert not missed["ours is cheaper than plan in every scene"][0]
    # cheaper than model, but a cost check is met only where ours also succeeds enough
    cheaper = missed["ours is cheaper than model in every scene"]
    assert not cheaper[0] and cheaper[1].startswith("cheaper everywhere; ours succeeds in "
                                                    "under 96 %")
    cheap_enough = {name: ok for name, ok, _ in
                    results_doc.acceptance(_rows(ours_success=1.0, ours_cost=13.5))}
    assert cheap_enough["ours is cheaper than model in every scene"]


def test_main_writes_the_page(tmp_path):
    summary = tmp_path / "run.json"
    summary.write_text(json.dumps({"seed": 0, "workers": 2, "commit": "abc1234",
                                   "command": "python -m coordinator_node.benchmark --trials 5",
                                   "wall_s_this_run": 600.0, "results": _rows()}))
    doc = tmp_path / "results.md"
    results_doc.main(["--json", str(summary), "--doc", str(doc)])
    text = doc.read_text()
    assert "Commit: `abc1234`" in text and "--trials 5" in text and "10.0 min" in text


def test_main_reads_the_episodes_of_an_unfinished_run(tmp_path):
    episodes = tmp_path / "run.episodes.jsonl"
    lines = [{"scene": "tabletop-5", "method": m, "trial": t, "seed": t, "success": ok,
              "planning_cost": cost, "steps": 5, "refused": 1, "wall_s": 60.0,
              "decision_ms_median": 3.0}
             for t in range(2) for m, ok, cost in (("hetgnn", True, 9.0), ("expert", True, 8.0))]
    episodes.write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    doc = tmp_path / "results.md"
    results_doc.main(["--json", str(episodes), "--doc", str(doc), "--commit", "abc1234",
                      "--command", "python -m coordinator_node.benchmark --trials 2"])
    text = doc.read_text()
    assert "Episodes' wall time: 4.0 min in all, about 2 min with 2 workers" in text
    assert "| tabletop-5 | hetgnn | 2 | 100.0 | 9.00 |" in text
    assert "highest 1.12 x (tabletop-5)" in text


def test_refusals_are_counted_by_reason():
    records = [{"actions": [
        {"action": "push", "success": False,
         "message": "refused: path blocked by another object: swept footprint hits object_2"},
        {"action": "pick_place", "success": True, "message": "placed"},
        {"action": "push", "success": False,
         "message": "refused: path blocked by another object; no detour"},
        {"action": "pick_place", "success": False,
         "message": "refused: no reachable collision-free grasp among the 96 best (3 x lift)"},
        {"action": "push", "success": False, "message": "budget spent 12 mm from the goal"}]}]
    assert results_doc.refusal_reasons(records) == [
        ("push", "path blocked by another object", 2),
        ("pick_place", "no reachable collision-free grasp among the N best", 1)]
    page = results_doc.document({"results": _rows()}, "cmd", "abc", records=records)
    assert "the arm made 2 actions and the actor refused 3 decisions" in page


def test_objects_placed_counts_every_episodes_objects_within_tau():
    records = [{"scene": "shelf", "method": "hetgnn", "errors": {"a": 0.01, "b": 0.2}},
               {"scene": "shelf", "method": "hetgnn", "errors": {"a": 0.029, "b": 0.031}},
               {"scene": "tabletop-5", "method": "expert", "errors": {"a": 0.0}},
               {"scene": "shelf", "method": "expert", "message": "error: crashed"}]
    scenes, methods, placed = results_doc.objects_placed(records)
    assert scenes == ["tabletop-5", "shelf"] and methods == ["hetgnn", "expert"]
    assert placed == {("shelf", "hetgnn"): (2, 4), ("tabletop-5", "expert"): (1, 1)}
