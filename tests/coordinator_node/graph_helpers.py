"""Shared pieces of the coordinator's graph tests: weights that do not depend on a training run,
hand-written tasks, and waiting with a deadline."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import torch

from coordinator_node.models import make_model
from rearrange_common import config


def init_weights(path: Path, arch: str = "hetgnn", seed: int = 0) -> Path:
    """A seeded, untrained ``arch`` network saved where the coordinator's ``weights``
    parameter can load it. Fault handling does not depend on what the network learned, and
    the shipped weights are retrained independently of these tests (they may not even fit
    the network code of a working tree in mid-change), so the graph tests bring their own."""
    torch.manual_seed(seed)
    model = make_model(arch, config.coordinator())
    torch.save({"model": model.state_dict()}, path)
    return path


def box(oid: str, dims: tuple[float, float, float], color: tuple[float, float, float],
        start: tuple[float, float, float], goal: tuple[float, float, float],
        start_surface: str = "table", goal_surface: str = "table") -> dict:
    """A task object: a box of full sizes ``dims`` whose base frame is at its centre;
    ``start``/``goal`` give the centre (z = surface height + half its height)."""
    return {"id": oid, "name": oid, "shape": "box", "dims": list(dims),
            "color": [*color, 1.0], "mass": 0.2,
            "start": [*start, 0.0, 0.0, 0.0, 1.0], "goal": [*goal, 0.0, 0.0, 0.0, 1.0],
            "start_surface": start_surface, "goal_surface": goal_surface}


def write_task(folder: Path, name: str, scene: str, objects: list[dict]) -> Path:
    path = folder / f"{name}.json"
    path.write_text(json.dumps({"version": 1, "scene": {"name": scene, "params": {}},
                                "seed": 0, "tau": 0.03, "objects": objects}))
    return path


def wait_for(predicate: Callable[[], bool], timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def call_async(node, srv_type, name: str, request):
    """Start a service call; returns (done event, future, start time)."""
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=10.0), f"{name} is not available"
    done = threading.Event()
    t0 = time.monotonic()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    return done, future, t0
