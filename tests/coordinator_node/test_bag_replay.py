"""Bag replay regression: the shipped bags' camera frames, fed to perception + coordinator,
give the decisions recorded with them (object and action, p_o and p_a to 1e-3).

No camera, no simulator and no robot: the test plays the bag's empty-cell frames while
perception takes its empty-scene model, calls /rearrange with the bag's goal image pair, and
serves the actor's action itself as a dry run that answers with the outcome recorded for each
step. After decision k it holds the camera until perception is idle, then plays the frame of
decision k + 1 and answers only once perception has published an observation of that frame,
so every decision is taken on the frame it was recorded on (the coordinator stamps a decision
with its frame, and the test checks that too). The bags are rewritten by
`record_regression` (tests/data/bags/README.md); a bag recorded with other weights than the
ones it names fails here with that command in the message.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from coordinator_node.bringup import graph_nodes, running_graph
from coordinator_node.policy import weights_path
from coordinator_node.record_regression import (
    DEFAULT_OUT,
    ROOT,
    camera_topics,
    file_digest,
    header_stamp_ns,
    load_bag,
    shipped_bags,
)
from rearrange_common import config
from rearrange_interfaces.action import ExecuteDecision
from rearrange_interfaces.msg import Observation
from rearrange_interfaces.srv import Rearrange
from tests.coordinator_node.graph_helpers import call_async, wait_for
from tests.ros_fixtures import ros_nodes

NAMES = config.cell().ros
BAGS = shipped_bags()
REGENERATE = "regenerate the bags: `ros2run coordinator_node record_regression`"
MAX_TOTAL_BYTES = 8_000_000
QUIET_S = 1.5  # the camera is off and perception has published nothing this long
SETTLE_S = 10.0  # the longest wait for perception's observation of a frame just shown


def test_bags_are_shipped_and_small():
    assert BAGS, f"no regression bags in {DEFAULT_OUT}: {REGENERATE}"
    total = sum(f.stat().st_size for bag in BAGS for f in bag.rglob("*") if f.is_file())
    assert total < MAX_TOTAL_BYTES, f"the bags take {total / 1e6:.1f} MB"
    for path in BAGS:
        bag = load_bag(path)
        assert bag.decisions and len(bag.decisions) == len(bag.meta["decisions"])
        assert set(bag.goal) == {"color", "depth", "info"}
        assert len(bag.background) == len(bag.meta["background_stamps_ns"]) > 0
        for k in range(len(bag.decisions)):
            assert set(bag.decision_frame(k)) == {"color", "depth", "info"}


def bag_weights(meta: dict) -> Path:
    """The weights a bag was recorded with, checked against the digest it names."""
    path = weights_path(meta["arch"]) if meta["weights"] == "shipped" else ROOT / meta["weights"]
    if not path.is_file():
        pytest.fail(f"the bags were recorded with {meta['weights']} weights, not found at "
                    f"{path}: {REGENERATE}")
    if file_digest(path) != meta["weights_sha256"]:
        pytest.fail(f"{path} is not the weights file the bags were recorded with (sha256 "
                    f"{meta['weights_sha256'][:12]}): {REGENERATE}")
    return path


class CameraPump:
    """Plays one frame (raw CDR of info, depth, colour) again and again, as a static camera
    would; ``show(None)`` stops it."""

    def __init__(self, node, period: float = 0.25) -> None:
        topics = camera_topics()
        types = {"color": Image, "depth": Image, "info": CameraInfo}
        self.pubs = {k: node.create_publisher(types[k], topic, qos_profile_sensor_data)
                     for k, topic in topics.items()}
        self.period = period
        self._frame: dict[str, bytes] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def show(self, frame: dict[str, bytes] | None) -> None:
        with self._lock:
            self._frame = frame

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            with self._lock:
                frame = self._frame
            if frame is not None:
                for key in ("info", "depth", "color"):
                    self.pubs[key].publish(frame[key])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


class DryRunActor:
    """The actor's action served in the test: records each decision, answers with the outcome
    the bag recorded for that step, and moves the camera on to the next recorded frame.

    Its action server lives as long as the fixture's node: tests.ros_fixtures.ros_nodes
    destroys it with the node, after the executor has stopped."""

    def __init__(self, node, pump: CameraPump) -> None:
        self.pump = pump
        self.last_observation = 0.0
        self.observed: dict[int, float] = {}  # frame stamp (ns) -> last observation received
        self.problems: list[str] = []
        self.bag = None
        self.received: list = []
        self.goals: list = []  # the matched goal object each decision came with
        group = ReentrantCallbackGroup()
        node.create_subscription(Observation, NAMES.observation_topic, self._observed, 5,
                                 callback_group=group)
        self.server = ActionServer(node, ExecuteDecision, NAMES.execute_decision_action,
                                   self._execute, callback_group=group)

    def _observed(self, msg: Observation) -> None:
        now = time.monotonic()
        self.observed[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = now
        self.last_observation = now

    def show_settled(self, frame: dict[str, bytes]) -> bool:
        """Show ``frame`` once no other frame is in flight, and wait until perception has
        published an observation of it (False, and a problem noted, if it does not).

        Perception perceives the newest frame pair on one worker thread and drops older ones,
        so once an observation of ``frame`` is out every frame shown before it has been
        published or dropped: the next observation the coordinator takes is of ``frame``.
        Silence alone proves nothing: right after the empty-scene capture perception has
        published nothing yet while it still works on a leftover empty-cell frame, whose
        0-object observation would then be taken for the first decision's frame. The camera
        is stopped first until perception is quiet, so that no older frame can still be
        queued behind this one in perception's subscriptions."""
        self.pump.show(None)
        stopped = time.monotonic()
        wait_for(lambda: time.monotonic() - max(self.last_observation, stopped) > QUIET_S,
                 10.0)
        stamp = header_stamp_ns(frame["color"])
        shown = time.monotonic()
        self.pump.show(frame)
        if wait_for(lambda: self.observed.get(stamp, 0.0) > shown, SETTLE_S):
            return True
        self.problems.append(f"perception published no observation of the replayed frame "
                             f"{stamp} within {SETTLE_S:.0f} s")
        return False

    def start(self, bag) -> bool:
        self.bag, self.received, self.goals, self.problems = bag, [], [], []
        return self.show_settled(bag.decision_frame(0))

    def _execute(self, goal_handle):
        k = len(self.received)
        self.received.append(goal_handle.request.decision)
        self.goals.append(goal_handle.request.goal)
        recorded = self.bag.meta["decisions"]
        outcome = recorded[k]["actor_success"] if k < len(recorded) else False
        nxt = min(k + 1, len(self.bag.decisions) - 1)
        self.show_settled(self.bag.decision_frame(nxt))
        result = ExecuteDecision.Result(success=bool(outcome))
        said = recorded[k].get("actor_message") if k < len(recorded) else None
        if outcome is None:
            result.message = "fatal: replayed: the recorded actor never finished this step"
        elif not outcome:  # the loop acts on the message (a refused push: a pick-place next)
            result.message = said or "replayed: the recorded actor failed this step"
        (goal_handle.succeed if outcome else goal_handle.abort)()
        return result


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    if not BAGS:
        pytest.fail(f"no regression bags: {REGENERATE}")
    metas = [load_bag(p).meta for p in BAGS]
    specs = {(m["arch"], m["weights"], m["weights_sha256"]) for m in metas}
    assert len(specs) == 1, f"the bags were recorded with different weights {specs}: " \
                            f"{REGENERATE}"
    weights = bag_weights(metas[0])
    _, perception, _, coordinator = graph_nodes(coordinator_params=(
        f"arch:={metas[0]['arch']}", f"weights:={weights}", "observation_timeout_s:=10.0",
        "actor_timeout_s:=30.0"))
    log_dir = tmp_path_factory.mktemp("bag_replay")
    with running_graph([perception, coordinator], log_dir, ready_timeout_s=120.0,
                       echo=lambda _: None), ros_nodes("bag_replay") as (node,):
        pump = CameraPump(node)
        try:
            yield node, pump, DryRunActor(node, pump)
        finally:
            pump.close()


@pytest.mark.parametrize("path", BAGS, ids=[p.name for p in BAGS])
def test_replay_gives_the_recorded_decisions(replay, path):
    node, pump, actor = replay
    bag = load_bag(path)
    # Perception sees only the empty cell before it takes its model: no frame of the
    # previous bag is left to be taken for one of this bag's empty-cell frames.
    assert actor.show_settled(bag.background[0]), actor.problems
    done, future, _ = call_async(node, Trigger, NAMES.capture_background_service,
                                 Trigger.Request())
    assert done.wait(20.0), "perception took no empty-scene model from the replayed frames"
    assert future.result().success, future.result().message

    request = Rearrange.Request(max_steps=bag.meta["case"]["steps"])
    request.goal_color = deserialize_message(bag.goal["color"], Image)
    request.goal_depth = deserialize_message(bag.goal["depth"], Image)
    request.goal_camera_info = deserialize_message(bag.goal["info"], CameraInfo)
    assert actor.start(bag), actor.problems
    done, future, _ = call_async(node, Rearrange, NAMES.rearrange_service, request)
    assert done.wait(30.0 + 15.0 * len(bag.decisions)), "/rearrange did not answer"
    pump.show(None)
    reply = future.result()
    assert not actor.problems, f"{reply.message}; " + "; ".join(actor.problems)
    recorded = [(d.object_id, d.action) for d in bag.decisions]
    replayed = [(d.object_id, d.action) for d in reply.decisions]
    assert replayed[:len(recorded)] == recorded, f"{reply.message}; recorded {recorded}"
    for want, got in zip(bag.decisions, reply.decisions, strict=False):
        assert got.header.stamp == want.header.stamp, "decided on another frame than recorded"
        assert got.p_o == pytest.approx(want.p_o, abs=1e-3)
        assert got.p_a == pytest.approx(want.p_a, abs=1e-3)
    assert [(d.object_id, d.action) for d in actor.received] == replayed
    # Each decision carries its matched goal object as perception saw it in the goal image
    # (the actor aims at its points' footprint centre, executor.aim_at_goal).
    assert all(len(g.id) and len(g.points) >= 3 * 20 for g in actor.goals), \
        [(g.id, len(g.points)) for g in actor.goals]
