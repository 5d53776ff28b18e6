"""The episode loop's Cell on an in-process simulated cell, for the benchmark and tools.

The same cores as the ROS graph, without the transport: the D415 image goes through
perception (segmentation against the empty-scene capture, shape codes, match features), the
decision goes to the actor core on the simulated Panda. Ground truth is read only to score
the episode (success within tau, per-object errors) and by baselines that the paper gives
ground truth (model, expert).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from coordinator_node.episode import (
    ActResult,
    Policy,
    Scene,
    SceneObject,
    StepDecision,
    run_episode,
)
from coordinator_node.footprint import seen_from_above, stacked_points
from rearrange_common import config, refusals


def scene_from_observation(obs) -> Scene:
    """perception_node.pipeline.Observation -> the loop's Scene."""
    objects = [SceneObject(o.id, o.shape_code, np.asarray(o.centroid, dtype=float),
                           o.match_features, o.pixel_count, **seen_from_above(o.points))
               for o in obs.objects]
    constraints = [(c.shape_code, np.asarray(c.centroid, dtype=float)) for c in obs.constraints]
    return Scene(objects, constraints,
                 constraint_points=stacked_points(c.points for c in obs.constraints))


class InProcessCell:
    """Camera -> perception -> Scene; decisions -> actor core on the simulated Panda."""

    def __init__(self, world, camera, perception, actor, seed: int = 0,
                 grasp_policy: str = "gsp") -> None:
        from actor_node.robot import SimRobot

        self.world, self.camera, self.perception, self.actor = world, camera, perception, actor
        self.robot = SimRobot(world)
        self.rng = np.random.default_rng(seed)
        self.grasp_policy = grasp_policy
        self.loaded = None
        self.last = None  # the perception Observation behind the last Scene
        self.goal_observation = None  # the perception Observation of the goal image
        self.actions: list[dict] = []

    def renew_world(self) -> None:
        """Replace the simulator client with a new one of the same renderer (before loading a
        task, 0.2 s), so that a task's physics does not depend on what the client simulated
        before: Bullet keeps solver and contact state across removed bodies."""
        from actor_node.robot import SimRobot
        from sim_bridge.camera import SimCamera
        from sim_bridge.world import SimWorld

        renderer = self.world.renderer
        self.world.close()
        self.world = SimWorld(renderer=renderer)
        self.camera = SimCamera(renderer=renderer)
        self.robot = SimRobot(self.world)
        self.loaded = self.last = self.goal_observation = None

    # ---- task set-up (the operator's part) --------------------------------------------------
    def load(self, task, seed: int | None = None) -> Scene:
        """Load ``task``: capture the empty scene, perceive the goal image, reset to the start.
        Returns the goal Scene (what a user's goal image gives the coordinator). ``seed``
        restarts the actor's random stream, so an episode does not depend on the episodes
        the cell ran before it (the benchmark's workers run them in any order)."""
        from sim_bridge.tasks import load_task, set_state
        from sim_bridge.views import render_empty

        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.loaded = load_task(self.world, task, "start")
        self.world.park()
        empty = render_empty(self.world, self.camera, self.loaded, "goal")
        self.perception.set_background([empty.depth])
        goal_frame = self._frame()
        self.goal_observation = self.perception.observe(goal_frame.color, goal_frame.depth)
        goal = scene_from_observation(self.goal_observation)
        set_state(self.world, task, self.loaded, "start")
        self.actions.clear()
        return goal

    # ---- Cell -------------------------------------------------------------------------------
    def _frame(self):
        """What the D415 gives: colour and depth, no ground-truth mask."""
        return self.camera.render(self.world.client, mask=False)

    def _perceive(self):
        frame = self._frame()
        return self.perception.observe(frame.color, frame.depth)

    def observe(self) -> Scene:
        if np.abs(self.world.arm_positions() - self.world.park_q).max() > 0.05:
            self.world.park(move=True)
        self.last = self._perceive()
        return scene_from_observation(self.last)

    def execute(self, decision: StepDecision, scene: Scene, goal: SceneObject) -> ActResult:
        from actor_node.executor import Decision

        obs = self.last
        obj = next(o for o in obs.objects if o.id == decision.object_id)
        # The other objects are obstacles to the arm as much as the constraints are, but
        # nothing to stand on or to measure a goal's height from: they go separately.
        constraints = np.concatenate([np.zeros((0, 3))] + [c.points for c in obs.constraints])
        others = {o.id: o.points for o in obs.objects if o.id != obj.id}
        reference = np.asarray(obj.match_features)

        def observe_target() -> np.ndarray:
            frame = self._frame()
            return self.perception.locate(frame.color, frame.depth, reference)

        t0, sim0 = time.perf_counter(), self.world.sim_time
        before = self.true_poses()
        truth_object = true_object_of(obj.points, before)
        # The matched goal object as perception saw it in the goal image (see
        # actor_node.executor.aim_at_goal).
        seen = next((o for o in self.goal_observation.objects if o.id == goal.id), None)
        out = self.actor.execute(Decision(decision.action, np.asarray(decision.target),
                                          obj.points,
                                          None if seen is None else seen.points,
                                          None if seen is None else np.asarray(seen.centroid)),
                                 self.robot, constraints,
                                 observe=observe_target, rng=self.rng, policy=self.grasp_policy,
                                 object_points=others)
        self.actions.append({"step": decision.step, "action": decision.action,
                             "object": decision.object_id, "success": out.success,
                             "message": out.message, "phase": out.phase,
                             "wall_s": round(time.perf_counter() - t0, 3),
                             "sim_s": round(self.world.sim_time - sim0, 3),
                             "details": _plain(out.details),
                             "truth_object": truth_object,
                             "target": [round(float(v), 3) for v in decision.target],
                             "aside": not np.allclose(decision.target, goal.z),
                             "named": self._named_truth(out.message, obs, before),
                             "truth": self._truth_trace(before)})
        return ActResult(out.success, out.message, out.detour)

    @staticmethod
    def _named_truth(message: str, obs, before: dict[str, tuple[float, ...]]) -> dict:
        """For the record only: the true object behind each perceived object an answer names
        (the occupant of a goal, an object in the way), so a failure report can say which."""
        points = {o.id: o.points for o in obs.objects}
        named = [refusals.occupant(message)] + refusals.named_objects(message, points)
        return {n: true_object_of(points[n], before) for n in named if n in points}

    def _truth_trace(self, before: dict[str, tuple[float, ...]]) -> dict:
        """For the record only (scoring and diagnosis; the system never sees it): each
        object that the action moved by more than 5 mm, with how far it moved and how far
        from its goal it ended (m), and how far its up axis turned (degrees: a tall box
        pushed over reads about 90), from the simulator."""
        from sim_bridge.tasks import up_turn_deg

        after, errors = self.true_poses(), self.true_errors()
        moved = {}
        for name, pose in after.items():
            shift = float(np.linalg.norm(np.subtract(pose[:3], before[name][:3])))
            if shift > 0.005:
                moved[name] = {"moved": round(shift, 4), "error": round(errors[name], 4),
                               "tilted_deg": round(up_turn_deg(before[name][3:], pose[3:]), 1)}
        return moved

    # ---- scoring (ground truth) -------------------------------------------------------------
    def true_errors(self) -> dict[str, float]:
        from sim_bridge.tasks import object_errors

        return object_errors(self.world, self.loaded.task, self.loaded)

    def true_poses(self) -> dict[str, tuple[float, ...]]:
        """Each object's pose [x, y, z, qx, qy, qz, qw] now, from the simulator: only for the
        baselines the paper gives full state (model, expert)."""
        import pybullet as p

        return {oid: tuple(float(v) for part in p.getBasePositionAndOrientation(
                    body, physicsClientId=self.world.client) for v in part)
                for oid, body in self.loaded.items()}


def true_object_of(points: np.ndarray, poses: dict[str, tuple[float, ...]]) -> str:
    """For records only: the true object whose position is nearest, across the table, to
    the centre of a perceived object's points."""
    centre = np.asarray(points, dtype=float).mean(axis=0)
    return min(poses, key=lambda k: float(np.linalg.norm(np.subtract(poses[k][:2],
                                                                     centre[:2]))))


def _plain(details: dict) -> dict:
    """An action's details with numpy scalars as Python numbers (the records go to JSON)."""
    return {k: v.item() if isinstance(v, np.generic) else v for k, v in details.items()}


@dataclass
class EpisodeRecord:
    success: bool  # ground truth: every object within tau of its goal
    perceived_success: bool
    message: str
    steps: int
    planning_cost: float
    errors: dict[str, float]
    decisions: list[dict]
    actions: list[dict]
    decision_ms_median: float
    wall_s: float
    sim_s: float = 0.0
    refused: int = 0  # decisions the actor refused before moving (no cost)
    extra: dict = field(default_factory=dict)


def run_sim_episode(cell: InProcessCell, task, policy: Policy, tau: float,
                    max_steps: int = 0, seed: int | None = None) -> EpisodeRecord:
    """One full rearrangement of ``task`` in-process, scored against ground truth; ``seed``
    as in ``InProcessCell.load``."""
    t0, sim0 = time.perf_counter(), cell.world.sim_time
    goal = cell.load(task, seed)
    result = run_episode(goal, cell, policy, max_steps,
                         timeout_s=config.task().success.episode_timeout_s)
    errors = cell.true_errors()
    return EpisodeRecord(
        success=all(e < tau for e in errors.values()), perceived_success=result.success,
        message=result.message, steps=result.steps, planning_cost=result.planning_cost,
        errors={k: round(v, 4) for k, v in errors.items()},
        decisions=[{"step": d.step, "object": d.object_id, "action": d.action,
                    "p_o": round(d.p_o, 3), "p_a": round(d.p_a, 3)} for d in result.decisions],
        actions=list(cell.actions),
        decision_ms_median=1000 * float(np.median(result.decision_seconds))
        if result.decision_seconds else 0.0,
        wall_s=round(time.perf_counter() - t0, 2), sim_s=round(cell.world.sim_time - sim0, 2),
        refused=result.refused)
