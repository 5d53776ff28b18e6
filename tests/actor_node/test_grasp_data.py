"""The GSP's data and training pipeline end to end, on a tiny run: simulated grasp trials are
written in shards that a rerun skips, the data records the candidate sampler and the
training objects it was drawn with, and the trained model's card quotes it (a GSP is only
as good as the match between the candidates it scores and those it was trained on)."""

from __future__ import annotations

import json

import numpy as np

from actor_node import generate_grasp_data, train_grasp
from rearrange_common import config


def test_grasp_trials_record_their_sampler_resume_and_train(tmp_path, capsys):
    data = tmp_path / "trials"
    args = ["--trials", "8", "--out", str(data), "--seed", "3", "--per-observation", "2",
            "--shard-size", "2", "--object-set", "train_full"]
    assert generate_grasp_data.main(args) == 0
    shards = sorted(data.glob("shard_*.npz"))
    assert len(shards) == 2
    with np.load(shards[0]) as z:
        n = len(z["label"])
        assert n >= 1 and z["pose"].shape == (n, 4, 4)
        assert set(np.unique(z["label"])) <= {0, 1}
        assert len(z["offsets"]) == len(z["centres"]) + 1
        shapes = {json.loads(s)["shape"] for s in z["specs"]}
        assert shapes <= {"box", "cylinder"}  # training blocks and cylinders, never test objects
    summary = json.loads((data / "generation.json").read_text())
    grasp = config.actors().grasp
    assert summary["sampler"]["max_tilt_deg"] == grasp.max_tilt_deg
    assert summary["sampler"]["random_yaw_fraction"] == grasp.random_yaw_fraction
    assert summary["object_set"] == "train_full"

    before = [s.stat().st_mtime_ns for s in shards]
    capsys.readouterr()
    assert generate_grasp_data.main(args) == 0
    assert "2 already done" in capsys.readouterr().out
    assert [s.stat().st_mtime_ns for s in shards] == before

    out = tmp_path / "gsp.pt"
    assert train_grasp.main(["--data", str(data), "--out", str(out), "--max-epochs", "1",
                             "--threads", "1"]) == 0
    assert out.is_file()
    card = out.with_suffix(".md").read_text()
    assert "candidate sampler" in card and f"`max_tilt_deg` {grasp.max_tilt_deg}" in card
    assert "object set `train_full`" in card

    # Two folders train together, each named on the card with how it was made.
    other = tmp_path / "trials_b"
    assert generate_grasp_data.main(["--trials", "4", "--out", str(other), "--seed", "4",
                                     "--per-observation", "2", "--shard-size", "2"]) == 0
    both = tmp_path / "gsp_both.pt"
    capsys.readouterr()
    assert train_grasp.main(["--data", str(data), str(other), "--out", str(both),
                             "--max-epochs", "1", "--threads", "1"]) == 0
    n_other = sum(len(np.load(s)["label"]) for s in other.glob("shard_*.npz"))
    meta = json.loads(both.with_suffix(".json").read_text())
    assert meta["data"]["trials"] == n + sum(
        len(np.load(s)["label"]) for s in shards[1:]) + n_other
    card = both.with_suffix(".md").read_text()
    assert str(other) in card and "object set `train`" in card
