"""What an actor answers for one decision, as the action server reports it (both actors)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ActionResult:
    """The outcome of one decision, as the action server reports it."""

    success: bool
    message: str
    phase: str
    planning_seconds: float = 0.0
    execution_seconds: float = 0.0
    details: dict = field(default_factory=dict)
