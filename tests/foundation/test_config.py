"""Config validation: the shipped files load; a missing key, a wrong type and an
out-of-range value each fail with a message that names the key and the file."""

import shutil
from pathlib import Path

import pytest
import yaml

from rearrange_common import config
from rearrange_common.schema import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_config_loads():
    cell = config.load_file(ROOT / "config" / "cell.yaml")
    assert (cell.camera.width, cell.camera.height) == (640, 480)
    assert cell.gripper.max_width == pytest.approx(0.08)
    assert cell.robot.velocity[0] == pytest.approx(2.175)
    task = config.load_file(ROOT / "config" / "task.yaml")
    assert task.success.tau_m == pytest.approx(0.03)
    assert (task.costs.push, task.costs.pick_place) == (1.0, 3.0)
    assert task.step_limit(6) == 12
    for name in config.SCHEMAS:
        config.load_file(ROOT / "config" / name)


def _broken(tmp_path: Path, edit) -> Path:
    folder = tmp_path / "config"
    shutil.copytree(ROOT / "config", folder)
    data = yaml.safe_load((folder / "cell.yaml").read_text())
    edit(data)
    (folder / "cell.yaml").write_text(yaml.safe_dump(data))
    return folder / "cell.yaml"


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d["camera"].pop("fx"), r"cell\.yaml: camera\.fx: missing key"),
        (lambda d: d["camera"].update(width="640"), r"camera\.width: expected an integer"),
        (lambda d: d["gripper"].update(max_width=0.2), r"gripper\.max_width: 0\.2 is out of range"),
        (lambda d: d["robot"]["velocity"].append(1.0), r"robot\.velocity: expected 7 values"),
        (lambda d: d["robot"]["jerk"].__setitem__(2, -1.0), r"robot\.jerk\[2\]: -1\.0 is out of"),
        (lambda d: d["camera"].update(fxx=1.0), r"camera: unknown key 'fxx'"),
        (lambda d: d["workspace"].update(x=[0.8, 0.2]), r"workspace\.x: lower bound"),
        (lambda d: d["camera"]["noise"].update(enabled="yes"), r"noise\.enabled: expected true"),
    ],
)
def test_bad_config_names_the_key(tmp_path, edit, expected):
    path = _broken(tmp_path, edit)
    with pytest.raises(ConfigError, match=expected):
        config.load_file(path)


def test_bad_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "cell.yaml"
    bad.write_text("camera: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load_file(bad)
    with pytest.raises(ConfigError, match="file not found"):
        config.load_file(tmp_path / "task.yaml")
