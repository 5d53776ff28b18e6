"""Whether a task is achievable by these actors at all, on the simulator's true geometry.

The paper re-initialises a rearrangement that is not achievable (Sec. V-A: "lifting a
non-graspable object from the ground to the upper shelf"). The task sampler applies the
level rule; this module adds the one a push-only object needs beyond it: with every other
object out of the way, the push actor must have a way from its start to its goal among the
constraints, straight or through one via point, with a pusher pose that fits (a tuna can
against a bin wall has none, whatever the policy does). It plans with the actor's own
``Push.route`` on the scene's true boxes and the object's true points, so a task that passes
can still fail in an episode (other objects, the perceived geometry), never the other way.

Ground truth is used here as it is for labels and scoring: to choose which tasks are posed,
never by the system that solves them.
"""

from __future__ import annotations

import functools

import numpy as np

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene
from sim_bridge import objects as ob
from sim_bridge import scenes as sc
from sim_bridge.tasks import Task, TaskObject


@functools.cache
def push_planner():
    """The push actor's planner, for its checks only (its Pinocchio model: once a process)."""
    from actor_node.pushing import Push

    return Push()


def true_estimate(obj: TaskObject, state: str = "start") -> pc.ObjectEstimate:
    """The object's footprint estimate from its true points at ``state``'s pose."""
    pose = obj.pose(state)
    return pc.estimate(ob.world_points(obj.spec, pose[3:]) + np.asarray(pose[:3]))


def push_only(obj: TaskObject) -> bool:
    """Whether no top-down grasp fits the object as it stands at its start (the expert's
    graspability criterion): only a push can move it."""
    return not ob.is_graspable(obj.spec, obj.start[3:])


def constraint_scene(task: Task) -> ConstraintScene:
    """The scene's constraints as their true boxes."""
    return ConstraintScene.from_scene_boxes(sc.scene_layout(task.scene, task.scene_params).boxes)


def unpushable(task: Task, rng_seed: int = 0) -> str | None:
    """Why some push-only object of ``task`` cannot be pushed to its goal even with the
    other objects away ("<id>: <reason>"), or None when every one of them can."""
    planner = push_planner()
    constraints = None
    for obj in task.objects:
        if not push_only(obj):
            continue
        if obj.start_surface != obj.goal_surface:
            return f"{obj.id}: push-only, and its goal is on another level"
        if constraints is None:
            constraints = constraint_scene(task)
        legs, why = planner.route(true_estimate(obj), np.asarray(obj.goal[:2]), constraints,
                                  None, constraints, np.random.default_rng(rng_seed))
        if legs is None:
            return f"{obj.id}: {why}"
    return None
