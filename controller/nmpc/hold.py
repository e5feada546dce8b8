"""The NMPC's hold at the goal: how far the plan holds the robot still there, within the loop's
tolerance.

A mixin of :class:`controller.nmpc.controller.NmpcController`.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.angles import tilt_of, yaw_of
from sloshless.controller.interface import GoalTolerance
from sloshless.controller.nmpc.costs import hold_factor


class GoalHold:
    """The hold at the goal of :class:`~controller.nmpc.controller.NmpcController`."""

    def set_reach_tolerance(self, tolerance: GoalTolerance) -> None:
        """When the loop counts a goal reached (its :class:`sims.loop.ReachCriteria`): the
        hold's bounds are kept within ``weights.hold_tolerance_fraction`` of these
        (:meth:`hold_bounds`), so a tighter tolerance is not held outside."""
        self._reach_tolerance = tolerance

    def hold_bounds(self) -> tuple[float, float, float]:
        """The hold's bounds ``(m, tilt deg, heading deg)``: ``weights.hold_radius_m``,
        ``hold_tilt_deg`` and ``hold_yaw_deg``, each at most ``hold_tolerance_fraction`` of the
        loop's tolerance (:meth:`set_reach_tolerance`; the default 1 cm, 2 deg, 2 deg leaves
        8 mm, 1.5 deg, 1.5 deg as they are)."""
        w, tol = self.config.weights, self._reach_tolerance
        f = w.hold_tolerance_fraction
        return (min(w.hold_radius_m, f * tol.position_m), min(w.hold_tilt_deg, f * tol.level_deg),
                min(w.hold_yaw_deg, f * tol.yaw_deg))

    def _hold(self, p_tray: np.ndarray, R_tray: np.ndarray,
              arrived: float | None = None) -> float:
        """How far the plan holds the robot still at the goal now
        (:func:`controller.nmpc.costs.hold_factor`): the tray at ``p_tray`` (m) and ``R_tray``
        (world; the measured pose predicted over the known latency, as the guidance sees it);
        ``arrived``: the guidance's arrival now where the caller has it (else asked)."""
        if self.config.weights.hold_scale == 1.0:
            return 0.0
        g = self._guidance
        if arrived is None:
            arrived = g.arrival(np.zeros(1))[0]
        pos_err, yaw_err = g.goal.errors(p_tray, yaw_of(R_tray))
        return hold_factor(float(arrived), (pos_err, math.degrees(tilt_of(R_tray)), yaw_err),
                           self.hold_bounds())
