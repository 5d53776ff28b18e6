"""Bring the node graph up on localhost: sim_bridge, perception, actor, coordinator.

What `ros2 launch coordinator_node rearrange.launch.py` does on a real Jazzy install, for this
machine where `launch` is not installable: each node is its own process started the way
`ros2 run` starts it (ament-index lookup of lib/PKG/EXE); bring-up waits until each one's
interface is up (camera topic, goal service, actor action, /rearrange) and stops everything
cleanly (SIGINT, then SIGTERM/SIGKILL after a grace period) on exit, error or Ctrl-C.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.node import Node

from rearrange_common import config


@dataclass(frozen=True)
class NodeSpec:
    package: str
    executable: str
    ready: str  # "topic:NAME", "service:NAME" or "action:NAME"
    params: tuple[str, ...] = ()


def graph_nodes(sim_params: tuple[str, ...] = (), coordinator_params: tuple[str, ...] = (),
                actor_params: tuple[str, ...] = ()) -> list[NodeSpec]:
    names = config.cell().ros
    return [
        NodeSpec("sim_bridge", "sim_bridge", f"topic:{names.color_topic}", sim_params),
        NodeSpec("perception_node", "perception", f"service:{names.observe_goal_service}"),
        NodeSpec("actor_node", "actor", f"action:{names.execute_decision_action}", actor_params),
        NodeSpec("coordinator_node", "coordinator", f"service:{names.rearrange_service}",
                 coordinator_params),
    ]


def executable_path(package: str, executable: str) -> str:
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not path.is_file():
        raise FileNotFoundError(f"no executable {executable} in package {package} ({path})")
    return str(path)


def _is_up(node: Node, ready: str) -> bool:
    kind, name = ready.split(":", 1)
    if kind == "topic":
        return node.count_publishers(name) > 0
    if kind == "service":
        return any(n == name for n, _ in node.get_service_names_and_types())
    if kind == "action":
        return any(n == f"{name}/_action/send_goal" for n, _ in
                   node.get_service_names_and_types())
    raise ValueError(f"bad readiness check {ready!r}")


class Graph:
    """Running node processes; ``stop`` ends all of them, newest first."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[tuple[NodeSpec, subprocess.Popen]] = []

    def start(self, spec: NodeSpec) -> subprocess.Popen:
        cmd = [executable_path(spec.package, spec.executable)]
        if spec.params:
            cmd += ["--ros-args", *[a for p in spec.params for a in ("-p", p)]]
        log = open(self.log_dir / f"{spec.executable}.log", "w")  # noqa: SIM115
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, env=os.environ.copy())
        self.procs.append((spec, proc))
        return proc

    def stop(self, grace_s: float = 10.0) -> None:
        for _, proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for _, proc in reversed(self.procs):
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)
        self.procs.clear()

    def log_tail(self, spec: NodeSpec, lines: int = 20) -> str:
        path = self.log_dir / f"{spec.executable}.log"
        return "\n".join(path.read_text().splitlines()[-lines:]) if path.is_file() else ""


@contextmanager
def running_graph(specs: list[NodeSpec], log_dir: Path, ready_timeout_s: float = 90.0,
                  echo=print) -> Iterator[Graph]:
    """Start ``specs`` in order, each once the previous is up; stop all on exit."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    log_dir.mkdir(parents=True, exist_ok=True)
    graph = Graph(log_dir)
    ctx = Context()
    rclpy.init(context=ctx)
    probe = Node("bringup_probe", context=ctx)
    interrupted = threading.Event()
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    try:
        for spec in specs:
            t0 = time.monotonic()
            proc = graph.start(spec)
            while not _is_up(probe, spec.ready):
                if interrupted.is_set():
                    raise KeyboardInterrupt
                if proc.poll() is not None:
                    raise RuntimeError(f"{spec.package}/{spec.executable} exited with "
                                       f"{proc.returncode}:\n{graph.log_tail(spec)}")
                if time.monotonic() - t0 > ready_timeout_s:
                    raise TimeoutError(f"{spec.package}/{spec.executable} not ready within "
                                       f"{ready_timeout_s:.0f} s:\n{graph.log_tail(spec)}")
                time.sleep(0.2)
            echo(f"[bringup] {spec.package}/{spec.executable} ready "
                 f"({time.monotonic() - t0:.1f} s; log {log_dir / (spec.executable + '.log')})")
        signal.signal(signal.SIGINT, previous)
        yield graph
    finally:
        signal.signal(signal.SIGINT, previous)
        graph.stop()
        probe.destroy_node()
        rclpy.shutdown(context=ctx)
        echo("[bringup] all nodes stopped")


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log-dir", type=Path, default=Path("out/bringup"))
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    args = parser.parse_args(argv)
    specs = graph_nodes(sim_params=(f"real_time_factor:={args.real_time_factor}",))
    with running_graph(specs, args.log_dir):
        print("[bringup] the graph is up; Ctrl-C stops it")
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
