"""Where pushes need the table free: the corridor a push sweeps, the corridors and goals of
the objects that wait for one to move (where it must not be set aside), and the push-only
objects whose corridor another object's goal lies on (that one goes first). Used by the
episode loop (``episode``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from coordinator_node.footprint import push_sweep
from coordinator_node.free_space import on_outlines
from rearrange_common import config

if TYPE_CHECKING:
    from coordinator_node.loop_types import Scene, SceneObject


def corridor(obj: SceneObject, target: np.ndarray) -> list[np.ndarray]:
    """Where an object set aside for ``obj``'s push to ``target`` must not stand: the
    outline swept from ``free_space.pusher_room_m`` behind its start (where the pusher comes
    down) to the target; none where the outline is unknown."""
    if obj.outline is None or len(obj.outline) < 3:
        return []
    along = np.asarray(target, dtype=float)[:2] - obj.z[:2]
    return [push_sweep(obj.outline, along, config.coordinator().free_space.pusher_room_m)]


def waiting_corridors(scene: Scene, goal: Scene, corr: np.ndarray, index: int,
                      waiting: dict[int, int]) -> list[np.ndarray]:
    """The corridors (``corridor``) of the objects waiting for object ``index``: where
    ``index`` must not be set aside."""
    out = []
    for k, o in enumerate(scene.objects):
        if corr[k] >= 0 and waiting.get(int(corr[k])) == int(corr[index]):
            out += corridor(o, goal.objects[corr[k]].z)
    return out


def push_only_width(tolerance: float | None = None) -> float:
    """The perceived footprint width above which an object is certainly too wide for the
    gripper (cell.yaml's usable width less the grasp margin, plus ``tolerance``, by default
    ``decision.grasp_width_tolerance_m``, for the error of a perceived width)."""
    grip = config.cell().gripper
    if tolerance is None:
        tolerance = config.coordinator().decision.grasp_width_tolerance_m
    return grip.usable_width - grip.grasp_margin + tolerance


def path_first(scene: Scene, goal: Scene, corr: np.ndarray, index: int,
               candidates: np.ndarray) -> int | None:
    """One of the ``candidates`` (a mask: the objects offered) that can only be pushed
    (``push_only_width``) whose corridor to its goal (``corridor``) covers the goal of
    object ``index``, or None: it should go first, since with ``index`` placed across its
    only path it could reach its goal by no action (a plate pushed onto its goal across a
    flat box's path, tabletop-5: the box then stayed 44 cm off, refused, for the last five
    steps)."""
    home = goal.objects[corr[index]]
    if home.outline is None or len(home.outline) < 3:
        return None
    wide = push_only_width()
    for k, o in enumerate(scene.objects):
        if k == index or not candidates[k] or corr[k] < 0 or o.width <= wide:
            continue
        if on_outlines(home, [home.z], corridor(o, goal.objects[corr[k]].z))[0]:
            return k
    return None


def waiting_goals(goal: Scene, index_goal: int, waiting: dict[int, int]) -> list[np.ndarray]:
    """The goal outlines of the objects that wait for the object on goal ``index_goal``: a
    spot aside on one of them would keep that object waiting."""
    return [goal.objects[g].outline for g, o in waiting.items()
            if o == index_goal and goal.objects[g].outline is not None]
