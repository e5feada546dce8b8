"""The loop's e-stop braking: the stopping MPC where an NMPC is built, else cup-safe proportional
braking, never reversing an axis.

:class:`Brakes` is what :class:`sims.closed_loop.ClosedLoop` commands while an e-stop is engaged
and when a controller breaks: the e-stop starts the NMPC's stopping MPC
(:meth:`controller.nmpc.NmpcController.emergency_stop`, a time-optimal stop within every contact
and water constraint) on the active NMPC (its own command chain) or on the built NMPC from the last
command; without one, or when it fails, :class:`controller.nmpc.safe_stop.SafeStop` brakes
jerk-limited from the last command toward rest, the tray decelerating along its own velocity
within what friction and tipping allow. Every axis also stays within :class:`BrakeLimits`, the
deployment's braking decelerations, where they are given.

The limits are the NMPC's own (``NmpcConfig.limits`` of the scene's NMPC config): one place.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from sloshless.controller.base_motion import BaseMotion
from sloshless.controller.interface import Command, Controller, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.nmpc import NmpcController
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.safe_stop import SafeStop
from sloshless.controller.payload import Payload
from sloshless.sims.loop import BrakeLimits, one_line

log = logging.getLogger(__name__)


def command_nu(cmd: Command, base: BaseMotion) -> np.ndarray:
    """The generalized velocity ``(base inputs..., dq_1..dq_n)`` of a command to a robot whose
    base moves as ``base``."""
    return np.array([*cmd.base_inputs(base), *np.asarray(cmd.dq, float).ravel()], dtype=float)


def nu_command(nu: np.ndarray, base: BaseMotion) -> Command:
    """The command of a generalized velocity (:func:`command_nu`)."""
    return Command.of_inputs(base, nu[:base.n], np.asarray(nu[base.n:], float))


def nmpc_config(config: Any | None) -> NmpcConfig:
    """The NMPC's configuration from a scene's (``None``: the defaults).

    Raises:
        ValueError: a bad config, in one line (``controller 'nmpc': field: message``).
    """
    if isinstance(config, NmpcConfig):
        return config
    try:
        return NmpcConfig.model_validate(config or {})
    except ValueError as exc:
        raise ValueError(f"controller 'nmpc': {one_line(exc)}") from None


class Brakes:
    """Brakes the robot tick by tick (module docstring).

    Args:
        robot: the kinematic model.
        payload: what the controllers plan with (the scene's model payload).
        config: the NMPC's configuration (its limits and margins).
        limits: the deployment's braking decelerations (None: the NMPC's acceleration limits).
    """

    def __init__(self, robot: RobotModel, payload: Payload, config: NmpcConfig,
                 limits: BrakeLimits | None = None) -> None:
        self.robot = robot
        self._base = robot.base_motion
        config = config.for_robot(robot.description)  # one limit per base input and joint
        acc = np.asarray(config.limits.acceleration, float)
        self.acc_limit = None if limits is None else limits.vector(robot)
        if self.acc_limit is not None:
            acc = np.minimum(acc, self.acc_limit)
        self._safe_stop = SafeStop(robot, payload, config.model_copy(update={
            "limits": config.limits.model_copy(
                update={"acceleration": tuple(float(a) for a in acc)})}))
        self._stopper: NmpcController | None = None
        self._tried = False

    @property
    def stopping_mpc(self) -> NmpcController | None:
        """The NMPC running its stopping MPC now, if any."""
        return self._stopper

    def reset(self) -> None:
        """Forget the stop (the e-stop was released or a new one begins)."""
        self._stopper, self._tried = None, False

    def start(self, state: RobotState, active: Controller | None, nmpc: Controller | None,
              last_nu: np.ndarray, last_acc: np.ndarray) -> None:
        """Begin a stop once: the stopping MPC on ``active`` if it is the NMPC (its own command
        chain), else on the built ``nmpc`` from the last command ``last_nu`` and its rate
        ``last_acc`` (per s); none without an NMPC (proportional braking then)."""
        if self._tried:
            return
        self._tried = True
        own = active if isinstance(active, NmpcController) else None
        ctrl = own or nmpc
        if not isinstance(ctrl, NmpcController):
            return
        try:
            if own is not None:
                ctrl.emergency_stop(state, acc_limit=self.acc_limit)
            else:
                ctrl.emergency_stop(state, last_nu, last_acc, self.acc_limit)
        except Exception:
            log.exception("starting the stopping MPC")
            return
        self._stopper = ctrl

    def command(self, state: RobotState, last_nu: np.ndarray, last_acc: np.ndarray,
                dt: float) -> Command:
        """One period of the stop (s ``dt``): the stopping MPC where there is one, else the safe
        stop from the last command ``last_nu`` (its rate ``last_acc``, per s)."""
        if self._stopper is not None:
            try:
                nu = command_nu(self._stopper.step(state), self._base)
                if np.all(np.isfinite(nu)):
                    # the base never reverses past rest (the stop's own rule, again here)
                    b = self._base.n
                    nu[:b] = np.where(nu[:b] * last_nu[:b] < 0.0, 0.0, nu[:b])
                    return nu_command(nu, self._base)
            except Exception:
                log.exception("stopping MPC step")
            self._stopper = None  # the proportional braking takes over
        nu, _, _ = self._safe_stop.step(np.asarray(state.base_pose, float),
                                        np.asarray(state.q, float), last_nu, last_acc, dt)
        # Braking never reverses an axis nor speeds it up: the jerk-limited landing may
        # overshoot zero by a few mm/s, which an e-stop must not turn into motion.
        nu = np.where(nu * last_nu <= 0.0, 0.0,
                      np.sign(last_nu) * np.minimum(np.abs(nu), np.abs(last_nu)))
        return nu_command(nu, self._base)
