"""evaluate_actors keeps every finished trial and a rerun reuses it: a long evaluation killed
part way is finished by running the same command again, and a changed setting starts afresh."""

from __future__ import annotations

import json
import re
import shutil

from actor_node import evaluate_actors as ea
from actor_node.gsp import model_path
from rearrange_common import config


def test_a_rerun_reuses_the_finished_trials_without_simulating(tmp_path, monkeypatch):
    parts = tmp_path / "parts"
    parts.mkdir()
    stored = {"trial": {"scene": "tabletop", "object": "from the checkpoint", "success": True},
              "ik_times": [0.001, 0.002], "traj_times": [0.003]}
    (parts / "tabletop-push-000.json").write_text(json.dumps(stored))

    def no_simulation(*_args, **_kwargs):
        raise AssertionError("a checkpointed trial was simulated again")

    monkeypatch.setattr(ea, "Evaluator", no_simulation)
    out = ea.run_scene("tabletop", 0, 1, 0, None, "tiny", "push", str(parts))
    assert out["trials"] == [stored["trial"]]
    assert out["ik_times"] == stored["ik_times"] and out["traj_times"] == stored["traj_times"]


def test_the_checkpoint_key_follows_the_seed_the_weights_and_the_config(tmp_path, monkeypatch):
    gsp = str(model_path())
    base = ea.run_key(0, 3, gsp, "egl")
    assert base == ea.run_key(0, 3, gsp, "egl")
    assert base != ea.run_key(1, 3, gsp, "egl")
    assert base != ea.run_key(0, 4, gsp, "egl")
    other_weights = tmp_path / "gsp.pt"
    other_weights.write_bytes(b"not the shipped weights")
    assert base != ea.run_key(0, 3, str(other_weights), "egl")
    cfg = tmp_path / "config"
    shutil.copytree(config.config_dir(), cfg)
    monkeypatch.setenv("REARRANGE_CONFIG_DIR", str(cfg))
    assert ea.run_key(0, 3, gsp, "egl") == base
    actors = cfg / "actors.yaml"
    changed = re.sub(r"random_yaw_fraction: [0-9.]+", "random_yaw_fraction: 0.35",
                     actors.read_text())
    assert changed != actors.read_text()
    actors.write_text(changed)
    assert ea.run_key(0, 3, gsp, "egl") != base
