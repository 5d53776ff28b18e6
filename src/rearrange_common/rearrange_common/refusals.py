"""Words of the actor's refusals that the coordinator acts on (the ROS contract carries an
outcome as a message string; these are the parts of it with a meaning on both sides)."""

import re

REFUSED = "refused:"
"""Every refusal starts with this: nothing was moved."""

GOAL_OCCUPIED = "goal occupied by another object"
"""The goal footprint meets another object: no action on this object can succeed until that
object moves, so the coordinator does not try the other action on it."""

PATH_BLOCKED_BY_OBJECT = "path blocked by another object"
"""A push's swept footprint meets another object (straight and around): that object has to
move before this push can."""

NO_GRASP = "no grasp candidate"
"""No grasp of the object fits where it stands (too wide or flat for the gripper, or no open
hand clears its neighbours): a pick-place of it to any other target is refused the same way."""

HIDDEN = "partly hidden from the camera"
"""Every grasp of the object would put a finger down where another object blocks the
camera's view (``actor_node.occlusion``): the object may go on there unseen. The refusal
names the objects in the way ("... hits object_2"), which the coordinator moves first."""


def is_refusal(message: str) -> bool:
    return message.startswith(REFUSED)


def goal_occupied(message: str) -> bool:
    return is_refusal(message) and GOAL_OCCUPIED in message


def _hit(message: str) -> list[str]:
    """Every name a message says was hit ("... hits object_3; ..."), in order."""
    return [m.rstrip(";,.") for m in re.findall(r"hits (\S+)", message)]


def occupant(message: str) -> str | None:
    """The id of the object a goal-occupied refusal names ("... the footprint at the goal
    hits object_3"), or None."""
    if not goal_occupied(message):
        return None
    return next(iter(_hit(message)), None)


def named_objects(message: str, ids) -> list[str]:
    """The ids among ``ids`` that a refusal names as hit ("swept footprint hits object_1",
    "panda_hand hits object_2 at the path's start"), in order, each once; none for a
    goal-occupied refusal (``occupant`` reads that one) or an answer that is not a refusal."""
    if not is_refusal(message) or goal_occupied(message):
        return []
    known = set(ids)
    return list(dict.fromkeys(m for m in _hit(message) if m in known))


def partly_hidden(message: str) -> bool:
    """A pick-place refused because another object hides where its fingers would go
    (``HIDDEN``)."""
    return is_refusal(message) and HIDDEN in message


def ungraspable_here(message: str) -> bool:
    """A pick-place refusal that holds for every target (``NO_GRASP``)."""
    return is_refusal(message) and NO_GRASP in message
