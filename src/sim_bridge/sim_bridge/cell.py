"""The simulated cell as one thread-safe object: the Panda world, the D415 and the loaded task.

The sim_bridge node serves it from several callback threads (camera timer, joint states,
trajectory and gripper actions, evaluation services). PyBullet is not thread safe and an EGL
render context belongs to the thread that made it, so one private *sim thread* owns the world
and the camera and runs every call, in order. While a trajectory runs, the sim thread keeps
serving camera renders at each feedback point, so the camera publishes while the arm moves;
with ``real_time_factor`` > 0 it also waits there until the wall clock catches up with
simulated time, as the real cell would. Between commands it advances physics at the same pace,
so released objects keep falling and settling.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from rearrange_common import config
from sim_bridge.camera import Frame, SimCamera
from sim_bridge.world import GripperResult, SimWorld, TrajectoryResult

IDLE_PERIOD_S = 0.02  # how often an idle sim thread advances physics


@dataclass(frozen=True)
class GroundTruth:
    """Evaluation-only truth about the loaded task (no system node may use it)."""

    object_ids: list[str]
    positions: list[np.ndarray]
    orientations: list[np.ndarray]
    goals: list[np.ndarray]
    errors: list[float]
    success: bool


class SimCell:
    """Panda + camera + task, all run on one sim thread; every method is safe to call from any."""

    def __init__(self, real_time_factor: float = 1.0, gui: bool = False,
                 noise: bool | None = None, seed: int = 0,
                 cell: config.CellConfig | None = None,
                 sim: config.SimConfig | None = None, renderer: str | None = None,
                 call_timeout_s: float = 120.0) -> None:
        if real_time_factor < 0:
            raise ValueError(f"real_time_factor must be >= 0 (0 = as fast as possible), "
                             f"got {real_time_factor}")
        self.real_time_factor = real_time_factor
        self.noise = noise
        self.call_timeout_s = call_timeout_s
        self._rng = np.random.default_rng(seed)
        self._commands: queue.Queue = queue.Queue()
        self._renders: queue.Queue = queue.Queue()
        self._closed = threading.Event()
        self._task = None
        self._bodies: dict[str, int] = {}
        self._render_cache: tuple[tuple, Frame] | None = None
        ready: Future = Future()
        self._thread = threading.Thread(
            target=self._run, args=(ready, cell, sim, gui, renderer), name="sim", daemon=True)
        self._thread.start()
        ready.result(timeout=call_timeout_s)  # re-raises a failed world start here

    # ---- the sim thread ---------------------------------------------------------------------
    def _run(self, ready: Future, cell, sim, gui, renderer) -> None:
        try:
            self.world = SimWorld(cell=cell, sim=sim, gui=gui, renderer=renderer)
            self.camera = SimCamera(self.world.cell.camera, renderer=self.world.renderer)
            self.world.home()
        except BaseException as err:  # noqa: BLE001 - handed to the constructor's caller
            ready.set_exception(err)
            return
        ready.set_result(None)
        last_idle = time.monotonic()
        while not self._closed.is_set():
            self._serve(self._renders)
            try:
                job = self._commands.get(timeout=IDLE_PERIOD_S)
            except queue.Empty:
                job = None
            if job is not None:
                self._execute(job)
            elif self.real_time_factor > 0:
                now = time.monotonic()
                steps = int(min(0.1, (now - last_idle) * self.real_time_factor) / self.world.dt)
                if steps:
                    self.world.step(steps)
            last_idle = time.monotonic()
        self.world.close()

    @staticmethod
    def _execute(job: tuple[Callable, Future]) -> None:
        fn, future = job
        if future.set_running_or_notify_cancel():
            try:
                future.set_result(fn())
            except BaseException as err:  # noqa: BLE001 - re-raised in the calling thread
                future.set_exception(err)

    def _serve(self, jobs: queue.Queue) -> None:
        while True:
            try:
                self._execute(jobs.get_nowait())
            except queue.Empty:
                return

    def _call(self, fn: Callable, renders: bool = False):
        """Run ``fn`` on the sim thread and return its result (or raise its exception)."""
        if threading.current_thread() is self._thread:
            return fn()
        if self._closed.is_set():
            raise RuntimeError("the simulated cell is closed")
        future: Future = Future()
        (self._renders if renders else self._commands).put((fn, future))
        return future.result(timeout=self.call_timeout_s)

    def _pace(self, sim_start: float, wall_start: float) -> None:
        """At a feedback point: serve camera renders and, if paced, wait for the wall clock."""
        while True:
            self._serve(self._renders)
            if self.real_time_factor <= 0:
                return
            delay = wall_start + (self.world.sim_time - sim_start) / self.real_time_factor \
                - time.monotonic()
            if delay <= 0:
                return
            try:
                self._execute(self._renders.get(timeout=delay))
            except queue.Empty:
                return

    def close(self) -> None:
        if not self._closed.is_set():
            self._closed.set()
            self._thread.join(timeout=10)

    # ---- state ------------------------------------------------------------------------------
    @property
    def task(self):
        return self._task

    @property
    def sim_time(self) -> float:
        return self.world.sim_time

    def joint_state(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        return self._call(self.world.joint_state, renders=True)

    def gripper_width(self) -> float:
        return self._call(self.world.gripper_width, renders=True)

    # ---- camera -----------------------------------------------------------------------------
    def _state_key(self) -> tuple:
        """Poses of everything that moves, to 0.1 mm / 0.1 mrad: a change below that moves
        nothing by a pixel (1.6 mm at 1 m), so equal keys render equal clean images."""
        _, q, _ = self.world.joint_state()
        poses = [np.concatenate(self.world.body_pose(b)) for b in self._bodies.values()]
        flat = np.concatenate([q, *poses]) if poses else q
        return tuple(np.round(flat, 4).tolist())

    def _render_clean(self) -> Frame:
        key = self._state_key()
        if self._render_cache is None or self._render_cache[0] != key:
            frame = self.camera.render(self.world.client, noise=False, stamp=self.world.sim_time,
                                       mask=False)
            self._render_cache = (key, frame)
        return self._render_cache[1]

    def render(self) -> Frame:
        """One RGB-D frame of the current state (no ground-truth mask: the node publishes
        what the D415 gives, and the mask costs a fifth more with egl).

        Rendering costs tens of milliseconds, so a static scene reuses its last clean render;
        depth noise, when on, is drawn afresh for every frame as a real sensor's would be.
        """
        clean = self._call(self._render_clean, renders=True)
        depth = clean.depth
        noisy = self.camera.cfg.noise.enabled if self.noise is None else self.noise
        if noisy:
            depth = self.camera.apply_noise(depth.copy(), self._rng, self.camera.cfg.noise)
        return Frame(color=clean.color, depth=depth, mask=clean.mask, stamp=clean.stamp)

    # ---- robot ------------------------------------------------------------------------------
    def execute_trajectory(
        self, times: Sequence[float], positions, velocities=None, accelerations=None,
        feedback: Callable[[float, np.ndarray, np.ndarray], None] | None = None,
        should_cancel: Callable[[], bool] | None = None,
    ) -> TrajectoryResult:
        """Run a joint trajectory (refused without motion when outside the Panda limits)."""

        def run() -> TrajectoryResult:
            sim_start, wall_start = self.world.sim_time, time.monotonic()

            def on_feedback(t: float, desired: np.ndarray, actual: np.ndarray) -> None:
                if feedback is not None:
                    feedback(t, desired, actual)
                self._pace(sim_start, wall_start)

            return self.world.execute_trajectory(times, positions, velocities, accelerations,
                                                 feedback=on_feedback, should_cancel=should_cancel)

        return self._call(run)

    def _paced(self, action: Callable[[], GripperResult]) -> GripperResult:
        def run() -> GripperResult:
            sim_start, wall_start = self.world.sim_time, time.monotonic()
            result = action()
            self._pace(sim_start, wall_start)
            return result

        return self._call(run)

    def gripper_move(self, width: float, speed: float | None = None) -> GripperResult:
        return self._paced(lambda: self.world.gripper_move(width, speed))

    def gripper_grasp(self, width: float, speed: float | None = None, force: float | None = None,
                      epsilon_inner: float = 0.005, epsilon_outer: float = 0.005) -> GripperResult:
        return self._paced(lambda: self.world.gripper_grasp(width, speed, force,
                                                            epsilon_inner, epsilon_outer))

    # ---- evaluation-only task handling -------------------------------------------------------
    def load_task(self, task, state: str = "start") -> list[str]:
        """Rebuild the scene with the task's objects at its start or goal poses, arm parked;
        ``empty``: the scene without its objects (what perception's empty-scene capture needs,
        as an operator clears a real cell's workspace once)."""
        from sim_bridge import tasks

        if state not in ("start", "goal", "empty"):
            raise ValueError(f"state must be 'start', 'goal' or 'empty', got {state!r}")

        def run() -> list[str]:
            loaded = tasks.load_task(self.world, task, state="start" if state == "empty"
                                     else state)
            if state == "empty":
                tasks.remove_objects(self.world, loaded)
            self._bodies = loaded
            self._task = task
            self._render_cache = None
            self.world.park()
            return list(self._bodies)

        return self._call(run)

    def ground_truth(self) -> GroundTruth:
        """True poses, goals, errors and success of the loaded task."""
        from sim_bridge import tasks

        if self._task is None:
            raise RuntimeError("no task loaded: call load_task first")

        def run() -> GroundTruth:
            errors = tasks.object_errors(self.world.client, self._task, self._bodies)
            ids = list(self._bodies)
            poses = [self.world.body_pose(self._bodies[i]) for i in ids]
            goals = {o.id: np.asarray(o.goal_pose[:3]) for o in self._task.objects}
            return GroundTruth(ids, [p[0] for p in poses], [p[1] for p in poses],
                               [goals[i] for i in ids], [float(errors[i]) for i in ids],
                               tasks.task_success(errors))

        return self._call(run, renders=True)
