"""Start a project executable the way `ros2 run` does, as its own process, and stop it cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def running(package: str, executable: str, *ros_args: str,
            log: Path | None = None) -> Iterator[subprocess.Popen]:
    """scripts/ros2run PACKAGE EXECUTABLE --ros-args ROS_ARGS..., stopped with SIGINT on exit."""
    cmd = [str(ROOT / "scripts" / "ros2run"), package, executable]
    if ros_args:
        cmd += ["--ros-args", *ros_args]
    out = open(log, "w") if log else subprocess.DEVNULL  # noqa: SIM115
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=os.environ.copy(),
                            start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        if log:
            out.close()
