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
that a goal farther away is not taken for a hidden one) and less than
``decision.hidden_goal_top_fraction`` of its top (the top outline's area, where the views
have one) is named in the episode's message. The second test spares tall objects whose top
shows: the solid under a visible top reaches down to the support, and two bottles shown at
11 % and 33 % were located within 4 mm (their whole tops show). With both tests, against each
object's view in the start scene, the 42 tasks' goals give the three located 2.3-3.7 cm off
and no other (a scratch scan of 231 goal-start pairs).
"""

from __future__ import annotations

import cv2
import numpy as np

from coordinator_node.loop_types import Scene, SceneObject
from rearrange_common import config


def apparent_area(pixels: int, z: np.ndarray, camera_xyz: np.ndarray) -> float:
    """Pixels times the squared distance from the camera: the same object shows about the
    same apparent area anywhere in the image when nothing hides it."""
    return float(pixels) * float(np.sum((np.asarray(z, float) - camera_xyz) ** 2))


def top_area(obj: SceneObject) -> float:
    """Area (m^2) of the object's top outline as seen; 0 where it has none."""
    top = obj.top_outline
    if top is None or len(top) < 3:
        return 0.0
    return float(cv2.contourArea(np.asarray(top, dtype=np.float32).reshape(-1, 1, 2)))


def largest_views(views: dict[int, tuple[float, float]], scene: Scene,
                  corr: np.ndarray) -> None:
    """Keep in ``views`` (goal index -> (apparent area, top area)) the largest of each seen
    of each matched object so far: one frame may hide it too."""
    camera = np.asarray(config.cell().camera.translation, dtype=float)
    for k, g in enumerate(corr):
        here = scene.objects[k]
        if g >= 0 and here.pixels > 0:
            area, top = views.get(int(g), (0.0, 0.0))
            views[int(g)] = (max(area, apparent_area(here.pixels, here.z, camera)),
                             max(top, top_area(here)))


def hidden_goals(goal: Scene, views: dict[int, tuple[float, float]],
                 fraction: float | None = None, top_fraction: float | None = None
                 ) -> list[str]:
    """One line per goal that shows less than ``fraction`` of its object's largest view in
    the scene and less than ``top_fraction`` of its largest top (``views``, from
    ``largest_views``; the top test is skipped where no view had a top outline), as
    ``"object_4's goal shows 7 % of it"``; goals without a pixel count or a view are
    skipped."""
    decision = config.coordinator().decision
    fraction = decision.hidden_goal_fraction if fraction is None else fraction
    top_fraction = decision.hidden_goal_top_fraction if top_fraction is None else top_fraction
    camera = np.asarray(config.cell().camera.translation, dtype=float)
    out = []
    for g, there in enumerate(goal.objects):
        area, top = views.get(g, (0.0, 0.0))
        if there.pixels <= 0 or area <= 0.0:
            continue
        seen = apparent_area(there.pixels, there.z, camera) / area
        top_seen = top_area(there) / top if top > 0.0 else 0.0
        if seen < fraction and top_seen < top_fraction:
            out.append(f"{there.id}'s goal shows {100 * seen:.0f} % of it")
    return out


def hidden_note(lines: list[str]) -> str:
    """The message's addition for ``hidden_goals`` lines ("" for none)."""
    if not lines:
        return ""
    return ("; goal image hides most of an object, its goal is located from what shows ("
            + ", ".join(lines) + ")")
