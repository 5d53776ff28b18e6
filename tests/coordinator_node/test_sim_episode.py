"""The benchmark's in-process cell starts every episode from a simulator that remembers
nothing of the episodes before."""

from __future__ import annotations

import numpy as np
import pybullet as p

from coordinator_node.sim_episode import InProcessCell
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld


def _tumbling_stack(world: SimWorld, steps: int = 480) -> np.ndarray:
    """Three boxes stacked askew, the top one shoved: their poses once it has tumbled (the
    bodies are removed again, as a task's objects are)."""
    c = world.client
    bodies = []
    for k, (x, y, z) in enumerate([(0.5, 0.0, 0.03), (0.5, 0.005, 0.09), (0.53, 0.02, 0.15)]):
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.03, 0.05, 0.03],
                                       physicsClientId=c)
        bodies.append(p.createMultiBody(0.2, shape, basePosition=[x, y, z],
                                        baseOrientation=p.getQuaternionFromEuler(
                                            [0.1 * k, 0.05, 0.2 * k]), physicsClientId=c))
    p.resetBaseVelocity(bodies[2], [0.3, 0.0, 0.0], [0.0, 0.0, 1.0], physicsClientId=c)
    world.step(steps)
    poses = [np.concatenate(p.getBasePositionAndOrientation(b, physicsClientId=c))
             for b in bodies]
    for b in bodies:
        p.removeBody(b, physicsClientId=c)
    return np.concatenate(poses)


def test_a_renewed_cell_simulates_like_a_new_one():
    """Bullet keeps solver and contact state across removed bodies: in one client the same
    scene settles millimetres apart after other scenes ran (in the benchmark, the same task
    went another way from its fourth action after another task had run first)."""
    fresh = SimWorld(renderer="tiny")
    want = _tumbling_stack(fresh)
    fresh.close()
    cell = InProcessCell(SimWorld(renderer="tiny"), SimCamera(renderer="tiny"),
                         perception=None, actor=None)
    _tumbling_stack(cell.world, 200)  # an earlier episode
    assert np.abs(_tumbling_stack(cell.world) - want).max() > 1e-4  # history shows
    old = cell.world
    cell.renew_world()
    assert old.client == -1 and cell.world is not old  # closed (PyBullet reuses client ids)
    assert cell.robot.world is cell.world and cell.loaded is None
    np.testing.assert_array_equal(_tumbling_stack(cell.world), want)
    cell.world.close()
