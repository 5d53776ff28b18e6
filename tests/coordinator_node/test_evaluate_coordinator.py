"""evaluate_coordinator's report: overall, per scene and per object, consistent with each other."""

import shutil
from pathlib import Path

import pytest

from coordinator_node import evaluate_coordinator
from coordinator_node.graph import CURRENT
from coordinator_node.graph_data import load_graphs

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "dataset_sample"


def test_per_object_action_figures_add_up_to_the_overall_ones(tmp_path):
    data = tmp_path / "data"  # a copy: the feature cache is written next to the groups
    shutil.copytree(SAMPLE, data, ignore=shutil.ignore_patterns("features"))
    report = evaluate_coordinator.main(["--data", str(data), "--archs", "hetgnn",
                                        "--json", str(tmp_path / "e.json")])
    hetgnn = report["archs"]["hetgnn"]
    per_object = hetgnn["per_object"]
    graphs = load_graphs(data, progress=False)
    names = {n for g in graphs for n in g.object_names}
    assert set(per_object) <= names and per_object
    movable = sum(int((~g[CURRENT].at_goal).sum()) for g in graphs)
    assert sum(o["views"] for o in per_object.values()) == movable
    errors = 0
    for o in per_object.values():
        assert o["push_views"] + o["pick_place_views"] == o["views"]
        assert 0 <= o["push_errors"] <= o["push_views"]
        assert 0 <= o["pick_place_errors"] <= o["pick_place_views"]
        errors += o["push_errors"] + o["pick_place_errors"]
    assert 1.0 - errors / movable == pytest.approx(hetgnn["action_accuracy"], abs=1e-9)
    assert (tmp_path / "e.json").is_file()
