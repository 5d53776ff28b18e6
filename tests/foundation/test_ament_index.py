"""What `ros2 run` needs: the ament index finds each node package and every executable it
declares under lib/PKG, and scripts/ros2run starts them the same way."""

import configparser
import re
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

ROOT = Path(__file__).resolve().parents[2]
NODE_PACKAGES = ["sim_bridge", "perception_node", "coordinator_node", "actor_node"]


def declared_executables(package: str) -> list[str]:
    setup_py = (ROOT / "src" / package / "setup.py").read_text()
    return re.findall(r"'([A-Za-z0-9_]+) = [A-Za-z0-9_.]+:[A-Za-z0-9_]+'", setup_py)


@pytest.mark.parametrize("package", NODE_PACKAGES)
def test_package_prefix_and_executables(package):
    prefix = Path(get_package_prefix(package))
    assert (Path(get_package_share_directory(package)) / "package.xml").is_file()
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "src" / package / "setup.cfg")
    assert cfg["install"]["install_scripts"] == f"$base/lib/{package}"
    for exe in declared_executables(package):
        path = prefix / "lib" / package / exe
        assert path.is_file() and path.stat().st_mode & 0o111, f"{path} missing or not executable"


def test_node_packages_declare_executables():
    for package in NODE_PACKAGES:
        assert declared_executables(package), f"{package} declares no console script"


def test_ros2run_reports_unknown_package_and_executable():
    run = ROOT / "scripts" / "ros2run"
    out = subprocess.run([run, "no_such_pkg", "x"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "not found" in out.stderr
    out = subprocess.run([run, "actor_node", "no_such_exe"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode != 0 and "No executable found" in out.stderr
