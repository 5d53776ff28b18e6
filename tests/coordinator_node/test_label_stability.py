"""label_stability: the perception noise measured from repeated views, and the expert's
labels replanned under it."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from coordinator_node import label_stability as ls

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "dataset_sample"


def _quat(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def test_an_offset_that_turns_with_the_object_is_removed_and_the_rest_is_the_noise():
    rng = np.random.default_rng(0)
    k, sigma = 400, 0.004
    yaws = rng.uniform(-math.pi, math.pi, size=(k, 2))
    poses = np.zeros((k, 2, 7))
    poses[..., :2] = rng.uniform(0.3, 0.6, size=(k, 2, 2))
    poses[..., 3:] = [[_quat(y) for y in row] for row in yaws]
    offset = np.array([[0.03, -0.01], [0.0, 0.02]])  # in each object's own frame
    loc = np.zeros((k, 2, 3))
    for i in range(2):
        c, s = np.cos(yaws[:, i]), np.sin(yaws[:, i])
        world = np.stack([c * offset[i, 0] - s * offset[i, 1],
                          s * offset[i, 0] + c * offset[i, 1]], axis=1)
        loc[:, i, :2] = poses[:, i, :2] + world + rng.normal(0.0, sigma, size=(k, 2))
    loc[0, 1] = np.nan  # unseen in one image: left out
    res = ls.location_residuals(loc, poses, ["mug", "bowl"])
    assert res.shape == (2 * k - 1, 2)
    assert ls.noise_sigma(res) == pytest.approx(sigma, rel=0.1)
    with pytest.raises(ValueError, match="too few"):
        ls.noise_sigma(res[:1])


def test_the_best_choice_is_the_object_most_often_optimal_among_the_movable():
    movable = np.array([True, True, False, True])
    rows = [np.array([1, 0, 1, 0]), np.array([1, 1, 1, 0]), np.array([0, 1, 1, 1]),
            np.array([0, 1, 1, 0])]
    assert ls.best_choice(rows, movable) == 1  # the third object is at its goal
    assert ls.best_choice(rows[:2], movable) == 0
    assert ls.best_choice([], movable) is None


def test_without_noise_the_ceiling_is_the_stored_labels(tmp_path):
    """Replanned at the stored poses, every pair's best choice is one of its optimal first
    objects and every push label agrees: the tool replans as the dataset was labelled."""
    out = tmp_path / "stability.json"
    report = ls.main(["--data", str(SAMPLE), "--json", str(out), "--sigma-m", "0",
                      "--samples", "1", "--pairs", "1000"])
    assert report["pairs"] > 0
    assert report["object_selection_ceiling"] == 1.0
    assert report["action_ceiling"] == 1.0
    assert report["select_set_changed"] == 0.0
    assert json.loads(out.read_text())["sigma_m"] == 0.0


def test_large_noise_changes_the_labels(tmp_path):
    report = ls.main(["--data", str(SAMPLE), "--json", str(tmp_path / "s.json"),
                      "--sigma-m", "0.05", "--samples", "2", "--pairs", "8", "--seed", "1"])
    assert report["select_set_changed"] > 0.0
    assert report["object_selection_ceiling"] <= 1.0


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        ls.main(["--data", str(SAMPLE), "--json", str(tmp_path / "s.json"), "--samples", "0"])
    with pytest.raises(SystemExit):
        ls.main(["--data", str(SAMPLE), "--json", str(tmp_path / "s.json"),
                 "--sigma-m", "-1"])
