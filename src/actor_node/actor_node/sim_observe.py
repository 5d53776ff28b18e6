"""Observations of the simulated cell for the in-process tools (evaluation, grasp data,
tests): the target object's and the constraints' points from a rendered RGB-D frame.

A stand-in until perception lands: the object's pixels are picked by the renderer's
instance mask, then back-projected from the rendered depth with the camera intrinsics and
moved to the base frame, exactly the data the real pipeline would hand the actors.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

OBSERVATION_NOTE = "depth + simulator mask (stand-in until perception lands)"


class SimObserver:
    """Renders the world's camera and cuts out bodies' points (base frame)."""

    def __init__(self, world, camera=None) -> None:
        from sim_bridge.camera import SimCamera

        self.world = world
        self.camera = camera or SimCamera(world.cell.camera, renderer=world.renderer)
        self.renders = 0

    def frame(self):
        self.renders += 1
        return self.camera.render(self.world.client, stamp=self.world.sim_time)

    def points(self, frame, bodies: Iterable[int]) -> np.ndarray:
        """Base-frame points of the pixels whose mask is one of ``bodies``."""
        mask = np.isin(frame.mask, list(bodies)) & (frame.depth > 0)
        v, u = np.nonzero(mask)
        if len(u) == 0:
            return np.zeros((0, 3))
        cam = self.camera.backproject(frame.depth, np.column_stack([u, v]))
        return self.camera.camera_to_base(cam)

    def observe(self, body: int):
        """A closed-loop observation callback: a fresh render's points of ``body``."""
        return lambda: self.points(self.frame(), [body])
