"""goal_occupancy's check of one frame: a goal with a neighbour 2 cm away is free, one whose
neighbour stands across the object's footprint is called occupied, and the true object is
named (a stand-in observation: dense boxes as perceived points)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from coordinator_node.goal_occupancy import _check_frame
from tests.actor_node.test_clutter import _dense_box, _table


@pytest.fixture(scope="module")
def actor():
    from actor_node.executor import Actor

    return Actor(load_gsp=False)


def _frame(centres):
    objects = [SimpleNamespace(id=f"object_{k}", points=_dense_box(c, (0.05, 0.05, 0.10)),
                               centroid=np.array([c[0], c[1], 0.05]))
               for k, c in enumerate(centres)]
    return SimpleNamespace(objects=objects, constraints=[SimpleNamespace(points=_table())])


def test_a_free_goal_passes_and_an_overlapped_one_is_occupied(actor):
    truth = {"a": (0.40, 0.20, 0.05), "b": (0.47, 0.20, 0.05)}
    free = _check_frame(actor, _frame([(0.40, 0.20), (0.47, 0.20)]), truth)
    assert [r["object"] for r in free] == ["a", "b"]
    assert all(r["pick_place_at_goal"] is None and r["push"] is None for r in free)
    # 3 cm apart, the 5 cm boxes overlap: no spot within the slack frees them either
    taken = _check_frame(actor, _frame([(0.40, 0.20), (0.43, 0.20)]), truth)
    assert all(r["pick_place_at_goal"] and r["push"] for r in taken)
    assert all(r["pick_place_with_slack"] for r in taken)
