"""Domain errors of the ``rl`` controller (ValueErrors, so the CLI and service show the message)."""

from __future__ import annotations


class RlExtraMissingError(ImportError):
    """The ``rl`` extra (torch, gymnasium, stable-baselines3) is not installed."""

    def __init__(self, missing: str) -> None:
        super().__init__(
            f"the rl controller needs the 'rl' extra, which is not installed here ({missing} is "
            "missing): pip install 'sloshless[rl]'"
        )
        self.missing = missing


class GoalOutOfReachError(ValueError):
    """A goal an arm-only learned controller (``rl``, ``rl-water``) cannot serve: the arm alone
    cannot reach it, base still.

    Attributes:
        reason: why, for the operator.
        goal: the goal in the world, m.
        controller: the controller's name.
    """

    def __init__(self, reason: str, goal: tuple[float, float, float],
                 controller: str = "rl") -> None:
        super().__init__(f"the {controller} controller cannot serve goal "
                         f"{tuple(round(g, 3) for g in goal)}: {reason}")
        self.reason = reason
        self.goal = goal
        self.controller = controller
