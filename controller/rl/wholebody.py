"""What the whole-body policy sees and how its actions move the robot.

The whole-body policy (the ``rl-wholebody`` controller, :mod:`controller.rl.wholebody_controller`)
drives the base and the arm together, as the NMPC does, and is distilled from it
(:mod:`sims.wholebody_distill`). Both sides of that share this module:

- :class:`AccelerationChain`: the command chain. The policy names an acceleration for every
  velocity input (base inputs then joints); the chain moves its acceleration towards it within
  the jerk limits and integrates the velocity, exactly as the NMPC's own command chain
  integrates its jerk (``nu += acc tau + jerk tau^2 / 2``, ``acc += jerk tau``, each clipped to
  its limit). So the policy's motion is as smooth as the NMPC's by construction, and the NMPC's
  decision in a state is one action: the acceleration its chain reaches by the next tick.
- :class:`WholeBodyObservation`: the observation, sized by the robot. Everything is in
  ``base_link`` axes (x forward, z up), so it does not depend on where in the world the robot
  stands: the tray's error to the goal at two scales (m, and ``tanh`` of it over 5 cm), the
  tray's heading error (sin, cos), the tray's position on the robot (m), the goal's distance
  (``tanh`` over 1 m and over 5 cm), the joints (sin, cos), the chain's velocity and
  acceleration over their limits, the water of the first liquid (its pendulum angles, rad,
  and rates over the natural frequency, the estimate the service makes from the robot's motion:
  :class:`controller.water_drive.WaterDrive`) and the time since the goal was set (``tanh`` over
  :data:`TIME_SCALE_S`: the NMPC's reference moves on with time).

Units: m, rad, s; the world frame z up.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.angles import wrap_angle, yaw_of
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import WaterDrive, container_motion

#: Scale of the fine copies of the position error and the distance, m.
FINE_M = 0.05
#: Scale of the coarse distance, m.
COARSE_M = 1.0
#: Scale of the time since the goal was set, s.
TIME_SCALE_S = 2.0


class AccelerationChain:
    """The command chain of the whole-body policy (module docstring).

    Args:
        robot: the robot (its base inputs, then its joints).
        velocity, acceleration, jerk: the limits per input (default: the NMPC's planning
            limits for this robot, :meth:`NmpcConfig.for_robot`), m/s, rad/s and so on.
    """

    def __init__(self, robot: RobotModel, velocity: np.ndarray | None = None,
                 acceleration: np.ndarray | None = None, jerk: np.ndarray | None = None) -> None:
        lim = NmpcConfig().for_robot(robot.description).limits
        self.robot = robot
        self.nu_max = np.asarray(lim.velocity if velocity is None else velocity, float)
        self.acc_max = np.asarray(lim.acceleration if acceleration is None else acceleration,
                                  float)
        self.jerk_max = np.asarray(lim.jerk if jerk is None else jerk, float)
        self.n_base = robot.n_base_inputs
        self.n = self.n_base + robot.n_arm
        if not len(self.nu_max) == len(self.acc_max) == len(self.jerk_max) == self.n:
            raise ValueError(f"limits: {self.n} values each expected (the robot's "
                             f"{self.n_base} base inputs and {robot.n_arm} joints)")
        self.nu = np.zeros(self.n)
        self.acc = np.zeros(self.n)

    def reset(self, nu: np.ndarray | None = None) -> None:
        """Start at the velocity ``nu`` (default: at rest), accelerating at nothing."""
        self.nu = np.zeros(self.n) if nu is None else np.clip(np.asarray(nu, float),
                                                               -self.nu_max, self.nu_max)
        self.acc = np.zeros(self.n)

    def jerk_towards(self, acc_target: np.ndarray, tau: float) -> np.ndarray:
        """The jerk (per input) that moves the acceleration towards ``acc_target`` in ``tau``
        s, within the jerk limits."""
        target = np.clip(np.asarray(acc_target, float), -self.acc_max, self.acc_max)
        return np.clip((target - self.acc) / tau, -self.jerk_max, self.jerk_max)

    def advance(self, jerk: np.ndarray, tau: float) -> np.ndarray:
        """Integrate ``jerk`` over ``tau`` s (the NMPC's chain); the new velocity."""
        nu = self.nu + self.acc * tau + 0.5 * jerk * tau * tau
        self.acc = np.clip(self.acc + jerk * tau, -self.acc_max, self.acc_max)
        self.nu = np.clip(nu, -self.nu_max, self.nu_max)
        return self.nu

    def action_of(self, acc: np.ndarray) -> np.ndarray:
        """An acceleration as the policy's action (over the limits, in [-1, 1])."""
        return np.clip(np.asarray(acc, float) / self.acc_max, -1.0, 1.0)

    def command(self) -> Command:
        """The chain's velocity as a command."""
        b = self.n_base
        return Command.of_inputs(self.robot.base_motion, self.nu[:b], self.nu[b:])


class WholeBodyObservation:
    """The whole-body policy's observation (module docstring) and the water estimate it holds.

    Args:
        robot: the robot.
        chain: the command chain whose velocity and acceleration are observed.
        cup: the liquid whose water is estimated (its place ``cup_xy`` on the tray, m).
    """

    def __init__(self, robot: RobotModel, chain: AccelerationChain, cup: CupConfig,
                 cup_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        self.robot = robot
        self.chain = chain
        self.params = SloshParams.from_cup(cup)
        self.water = WaterDrive(self.params)
        self.cup_base = np.array([cup_xy[0], cup_xy[1], 0.0])
        #: the observation's length: position error (3, at two scales), heading (2), tray on
        #: the robot (3), distance (2), joints (sin, cos), chain (velocity, acceleration),
        #: water (the pendulum's state), time (1)
        self.size = (3 * 2 + 2 + 3 + 2 + 2 * robot.n_arm + 2 * chain.n
                     + self.water.sim.x.size + 1)
        self._t: float | None = None
        self._t_goal = 0.0
        #: the tray's distance from the goal at the last observation, m
        self.distance_m = float("nan")

    def tray(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """The tray frame's pose ``(p, R)`` in the world."""
        return self.robot.frame_pose(state.base_pose, state.q, TRAY_FRAME)

    def reset(self, state: RobotState) -> None:
        """A goal set at ``state``: calm water at the tray's orientation now."""
        _, R = self.tray(state)
        self.water.reset(R)
        self._t = self._t_goal = float(state.t)

    def update_water(self, state: RobotState) -> None:
        """Step the water estimate to ``state`` (the tray's measured motion)."""
        p, R = self.tray(state)
        nu = np.concatenate([np.asarray(state.base_twist, float), np.asarray(state.dq, float)])
        J = self.robot.whole_body_jacobian(state.base_pose, state.q, TRAY_FRAME)
        twist = J @ nu
        t = float(state.t)
        h = 0.01 if self._t is None else t - self._t
        self._t = t
        if h <= 0.0:
            return
        _, Rc, vc, wc = container_motion(p, R, twist[:3], twist[3:], self.cup_base)
        self.water.update(t, h, Rc, vc, wc)

    def __call__(self, state: RobotState, goal: Goal) -> np.ndarray:
        """The observation at ``state`` for ``goal`` (the water as last updated)."""
        p, R = self.tray(state)
        x, y, yaw = (float(v) for v in state.base_pose)
        c, s = math.cos(yaw), math.sin(yaw)
        to_base = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        err = to_base @ (p - np.asarray(goal.position, float))
        tray_b = to_base @ (p - np.array([x, y, 0.0]))
        dyaw = wrap_angle(yaw_of(R) - goal.yaw)
        d = self.distance_m = float(np.linalg.norm(err))
        q = np.asarray(state.q, float)
        a, b, da, db = self.water.sim.x
        w = self.params.omega_n
        ch = self.chain
        return np.concatenate([
            err, np.tanh(err / FINE_M), [math.sin(dyaw), math.cos(dyaw)], tray_b,
            [math.tanh(d / COARSE_M), math.tanh(d / FINE_M)], np.sin(q), np.cos(q),
            ch.nu / ch.nu_max, ch.acc / ch.acc_max, [a, b, da / w, db / w],
            [math.tanh((float(state.t) - self._t_goal) / TIME_SCALE_S)],
        ])
