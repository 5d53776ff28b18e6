"""Views of a loaded task that a real cell's operator would capture by hand.

The empty-scene capture: perception models the cell without objects (its constraints and
background depth) from one frame of it, as an operator captures the cleared workspace once.
"""

from __future__ import annotations

from sim_bridge.camera import Frame, SimCamera
from sim_bridge.objects import place_body
from sim_bridge.tasks import LoadedTask, set_state

AWAY = (0.0, 0.0, -50.0)  # far below the floor, out of every view


def render_empty(world, camera: SimCamera, loaded: LoadedTask, restore_state: str) -> Frame:
    """Render the task's constraints alone, then put the objects back at ``restore_state``
    (at rest). Nothing is stepped in between, so nothing moves while the objects are away."""
    for i, body in enumerate(loaded.values()):
        place_body(world.client, body, (AWAY[0] + i, AWAY[1], AWAY[2]))
    frame = camera.render(world.client, noise=False, stamp=world.sim_time)
    set_state(world, loaded.task, loaded, restore_state)
    return frame
