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

    @property
    def detour(self) -> bool:
        """A push routed around an obstacle (``Push.run``'s details): the paper charges it
        as an ungraspable object with no direct path."""
        return bool(self.details.get("detour", False))
