"""The episode loop's types: what a Cell observes (Scene, SceneObject), what the policy
decides (StepDecision) and the actor answers (ActResult), and what an episode reports
(EpisodeResult). ``episode`` re-exports them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

PUSH, PICK_PLACE = "push", "pick_place"


class EpisodeError(RuntimeError):
    """The episode cannot start or go on; the message says why (for the /rearrange reply)."""


@dataclass(frozen=True)
class SceneObject:
    """One perceived object: what the graph and the matcher need."""

    id: str
    code: np.ndarray  # (12,) shape code E_phi(V)
    z: np.ndarray  # (3,) location in the robot base frame
    match: np.ndarray  # (10,) Siamese embedding
    pixels: int = 0
    width: float = 0.0  # least horizontal width of the visible footprint (m); 0 = unknown
    outline: np.ndarray | None = None  # (K, 2) convex outline seen from above; None = unknown
    bottom: float | None = None  # height of its lowest visible points; None = unknown
    top_outline: np.ndarray | None = None  # (K, 2) outline of its top (footprint.top_outline)


@dataclass(frozen=True)
class Scene:
    """One perceived frame: objects and constraints (constraint = (code, z)), and the
    constraints' points (N, 3), where given: the levels an object set aside stays on."""

    objects: list[SceneObject]
    constraints: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    stamp: float = 0.0
    constraint_points: np.ndarray | None = None


@dataclass(frozen=True)
class StepDecision:
    step: int
    object_id: str
    action: str  # PUSH | PICK_PLACE
    p_o: float
    p_a: float
    target: np.ndarray  # goal location z of the object


@dataclass(frozen=True)
class ActResult:
    success: bool
    message: str = ""
    detour: bool = False  # a push around an obstacle: costs.ungraspable_no_direct_path, not push


class Cell(Protocol):
    def observe(self) -> Scene: ...

    def execute(self, decision: StepDecision, scene: Scene, goal: SceneObject) -> ActResult: ...


class Policy(Protocol):
    def choose(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> tuple[int, bool, float, float]:
        """(current index, push?, p_o, p_a).

        A policy may also define ``target_for(scene, goal, correspondence, index)`` returning
        where the chosen object is to go (a buffer spot, say), or None for its matched goal;
        the loop calls it right after ``choose``. Without it the target is the matched goal.
        """
        ...


@dataclass
class EpisodeResult:
    success: bool
    message: str
    steps: int
    planning_cost: float
    decisions: list[StepDecision]
    object_ids: list[str]
    final_errors: list[float]
    decision_seconds: list[float] = field(default_factory=list)
    wall_seconds: float = 0.0
    outcomes: list[ActResult] = field(default_factory=list)  # the actor's answer per decision
    refused: int = 0  # decisions the actor refused before moving (no cost)
