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


def test_the_key_follows_the_objects_and_keeps_old_checkpoints_without_them():
    gsp = str(model_path())
    base = ea.run_key(0, 3, gsp, "egl")
    assert ea.run_key(0, 3, gsp, "egl", []) == base
    assert ea.run_key(0, 3, gsp, "egl", ["mug"]) != base
    assert ea.run_key(0, 3, gsp, "egl", ["mug", "bowl"]) == ea.run_key(0, 3, gsp, "egl",
                                                                        ["bowl", "mug"])


def test_the_summary_counts_upright_set_downs_per_object():
    """A pick-place within tau that left the object on its side is a success by position and
    not upright; trials recorded before the tilt was measured are left out of the share."""

    def pick(obj: str, success: bool, tilt: float | None) -> dict:
        run = {"success": success, "actor_success": success, "planning_s": 1.0,
               "execution_wall_s": 1.0, "execution_sim_s": 2.0, "limit_violations": 0,
               "constraint_contact_steps": 0}
        if tilt is not None:
            run.update(tilt_deg=tilt, upright=tilt <= ea.UPRIGHT_DEG)
        return {"scene": "tabletop", "object": obj, "gsp": run, "random": dict(run)}

    picks = [pick("mug", True, 90.0), pick("mug", True, 2.0), pick("can", True, 1.0),
             pick("can", False, None)]
    s = ea.summarise(picks, [], [], [], {})
    assert s["pick_place_success"] == 0.75
    assert s["pick_place_upright"] == round(2 / 3, 4)
    assert s["per_object"]["mug"] == {"trials": 2, "success": 1.0, "upright": 0.5,
                                      "tilt_deg_max": 90.0}
    assert s["per_object"]["can"]["upright"] == 1.0 and s["per_object"]["can"]["trials"] == 2
    assert s["per_scene"]["tabletop"]["pick_place_upright"] == round(2 / 3, 4)
