"""Goals the goal image shows too little of to be located well.

Perception locates an object by its visible points. In a goal image where another object
hides most of one (a tuna can behind a cracker box: 175 pixels, 8 % of its apparent area in
the scene), the centre of what is left lies centimetres from the object's centre (3.7 cm
there), and the loop then places the object, and declares success, by a wrong goal: the
only benchmark task whose episodes succeeded as perceived and failed in truth (tabletop-5,
seed 2: 7 runs of it since 2026-12-22, 3.2-4.1 cm off). Of the 252 goals of the 42 tasks of
seeds 0-5, 5 show under 35 % of their object's view in the scene, 3 of them located 2.3-3.7
cm off; of the others none more than 2.2 cm (the other two are tall bottles whose tops show,
located within 4 mm: the note says how a goal was located, not that it is wrong). The loop
cannot see behind the occluder, but it can say so:
each matched object whose goal view shows less than ``decision.hidden_goal_fraction`` of the
area it shows in the scene (pixel counts scaled by the squared distance from the camera, so
that a goal farther away is not taken for a hidden one) is named in the episode's message.
"""

from __future__ import annotations

import numpy as np

from coordinator_node.loop_types import Scene
from rearrange_common import config


def apparent_area(pixels: int, z: np.ndarray, camera_xyz: np.ndarray) -> float:
    """Pixels times the squared distance from the camera: the same object shows about the
    same apparent area anywhere in the image when nothing hides it."""
    return float(pixels) * float(np.sum((np.asarray(z, float) - camera_xyz) ** 2))


def largest_views(areas: dict[int, float], scene: Scene, corr: np.ndarray) -> None:
    """Keep in ``areas`` (goal index -> apparent area) the largest view of each matched
    object so far: one frame may hide it too."""
    camera = np.asarray(config.cell().camera.translation, dtype=float)
    for k, g in enumerate(corr):
        here = scene.objects[k]
        if g >= 0 and here.pixels > 0:
            area = apparent_area(here.pixels, here.z, camera)
            areas[int(g)] = max(areas.get(int(g), 0.0), area)


def hidden_goals(goal: Scene, areas: dict[int, float],
                 fraction: float | None = None) -> list[str]:
    """One line per goal that shows less than ``fraction`` of its object's largest view in
    the scene (``areas``, from ``largest_views``), as ``"object_4's goal shows 7 % of
    it"``; goals without a pixel count or a view are skipped."""
    if fraction is None:
        fraction = config.coordinator().decision.hidden_goal_fraction
    camera = np.asarray(config.cell().camera.translation, dtype=float)
    out = []
    for g, there in enumerate(goal.objects):
        if there.pixels <= 0 or areas.get(g, 0.0) <= 0.0:
            continue
        seen = apparent_area(there.pixels, there.z, camera) / areas[g]
        if seen < fraction:
            out.append(f"{there.id}'s goal shows {100 * seen:.0f} % of it")
    return out


def hidden_note(lines: list[str]) -> str:
    """The message's addition for ``hidden_goals`` lines ("" for none)."""
    if not lines:
        return ""
    return ("; goal image hides most of an object, its goal is located from what shows ("
            + ", ".join(lines) + ")")
