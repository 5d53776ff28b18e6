"""relabel_dataset: replanning a group's stored pairs under the current rules."""

import json
import shutil
from pathlib import Path

import numpy as np

from sim_bridge import dataset as ds
from sim_bridge import relabel_dataset as rl

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "dataset_sample"


def _rewrite(path: Path, change) -> None:
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files if key != "meta"}
        meta = json.loads(str(data["meta"]))
    change(arrays, meta)
    ds.write_group(path, arrays, meta)


def test_relabel_reproduces_the_labels_and_skips_current_groups(tmp_path):
    shutil.copytree(SAMPLE, tmp_path / "data")
    path = ds.Dataset(tmp_path / "data").paths[0]
    with np.load(path) as data:
        want = {key: data[key] for key in rl.LABEL_KEYS}
    assert rl.relabel_group(path)["skipped"]  # the committed sample is labelled as config/ says

    def stale(arrays, meta):  # labelled under other rules: wrong labels, other settings
        for key in ("cost", "select", "push"):
            arrays[key] = np.zeros_like(arrays[key])
        meta["planner"] = {**meta["planner"], "path_obstacles": "constraints"}

    _rewrite(path, stale)
    res = rl.relabel_group(path)
    assert not res.get("skipped") and res["pairs"] == res["pairs_before"] == len(want["pair"])
    assert res["first_moves_changed"] == len(want["pair"])  # every zeroed selection is undone
    with np.load(path) as data:
        for key in rl.LABEL_KEYS:
            if key != "plan_ms":  # timing differs
                np.testing.assert_array_equal(data[key], want[key], err_msg=key)
        assert rl.is_current(json.loads(str(data["meta"])))
