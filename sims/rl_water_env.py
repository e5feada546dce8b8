"""The water-carrying arm environment: the seed's waiter task (``sloshless/WaterCarry-v0``).

The base stands still, an open cup of water stands on the tray and the arm carries the tray to a
goal within reach (:class:`controller.rl.water_task.WaterTaskConfig`). Actions are joint
accelerations, integrated with the robot's jerk limits by
:class:`controller.rl.servo.AccelerationServo`; the observation is
:func:`controller.rl.water_task.water_observation` in gymnasium's goal-env dict (the achieved
goal's fourth slot is the water's slosh angle, rad, so the reward penalises sloshing and HER can
relabel it).

Two plants (``physics``):

- ``kinematic`` (training): the arm follows the servo exactly (pybullet screens postures for
  collisions, as in :class:`sims.rl_env.KinovaReachEnv`) and the water is the slosh pendulum of a
  cup standing at the tray origin, driven by the tray's motion. About 2 ms a step (mostly the
  observation's IK).
- ``twin`` (evaluation): the project's pybullet twin (:class:`sims.twin.Twin`), the cup a free
  body on the tray by friction (it can slide, tip and fall) with the twin's water. The policy
  sees the water as the service does: a :class:`controller.water_drive.WaterDrive` driven by the
  measured arm motion.

``info`` holds ``distance`` (m), ``is_success`` (within ``distance_threshold``), ``at_rest``,
``arrived`` (the loop's criterion: within ``arrive_distance`` and at rest), ``spilled``
(latched), ``spill_margin``, ``slosh_deg``, ``cup_slip_m`` and ``cup_fell``. A spill or a fallen
cup ends the episode; so does arriving with ``terminate_on_success``.

Frames: positions in the arm base frame (the world's axes; the base is at the origin).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.rl.level_ik import LevelIk
from sloshless.controller.rl.servo import AccelerationServo
from sloshless.controller.rl.spaces import goal_vector
from sloshless.controller.rl.water_task import (
    WaterTaskConfig,
    observation_size,
    water_observation,
)
from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import WaterDrive
from sloshless.sims.rl_env import KinovaReachEnv, twin_config, twin_info


class WaterCarryEnv(KinovaReachEnv):
    """Carry a cup of water to a tray goal with the arm, base still (see the module).

    Args:
        config: task settings (:class:`WaterTaskConfig` or its dict); keyword arguments
            override single fields.
        robot: the robot model (default: the shipped robot).
        render_mode: only ``None``.
        cup: the cup and water (default :class:`controller.cup.CupConfig`).
        twin: extra :class:`sims.config.TwinConfig` fields for ``physics="twin"``.

    ``reset(options=...)`` accepts ``{"goal": (x, y, z)}`` and ``{"q": angles}``.
    """

    task_class = WaterTaskConfig

    def __init__(self, config: WaterTaskConfig | dict | None = None,
                 robot: RobotModel | None = None, render_mode: str | None = None,
                 cup: Any = None, twin: dict[str, Any] | None = None,
                 **overrides: Any) -> None:
        super().__init__(config, robot, render_mode, cup=cup, **overrides)
        n = self.robot.n_arm
        self.servo = AccelerationServo(self.task, self.robot)
        self.ik = LevelIk(self.robot, self.servo.lower, self.servo.upper, self.workspace)
        self.params = SloshParams.from_cup(self.cup)
        self._water = WaterDrive(self.params)
        self._ddq = np.zeros(n)
        lim = np.array([2.0, 2.0, 2.0, np.pi], dtype=np.float32)
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(-np.inf, np.inf, shape=(observation_size(n),),
                                      dtype=np.float32),
            "achieved_goal": spaces.Box(-lim, lim, dtype=np.float32),
            "desired_goal": spaces.Box(-lim, lim, dtype=np.float32),
        })
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self._twin = None
        if self.task.physics == "twin":
            from sloshless.sims.twin import Twin

            self.twin_config = twin_config(self.task, twin)
            self._make_twin = lambda: Twin(self.robot, self.cup, self.twin_config)
        self._telemetry = None

    # ------------------------------------------------------------------ plant
    def _reset_sim(self) -> None:
        self._ddq = np.zeros(self.robot.n_arm)
        super()._reset_sim()  # the arm in the screening world, calm water
        if self.task.physics == "twin":
            # A fresh pybullet world per episode (see KinovaCupReachEnv._reset_sim).
            if self._twin is not None:
                self._twin.close()
            self._twin = self._make_twin()
            self._twin.reset((0.0, 0.0, 0.0), self._q)
            self._telemetry = self._twin.telemetry()

    def _advance(self, action: np.ndarray) -> bool:
        """Run the servo (and the plant) for one step; whether a collision stopped the arm."""
        n = self.robot.n_arm
        h = self.task.dt / self.task.substeps
        q, dq, ddq = self._q, self._dq, self._ddq
        path = []
        for _ in range(self.task.substeps):
            q, dq, ddq = self.servo.update(action, q, dq, ddq, h)
            path.append((q, dq, ddq))
        self._set_arm(q, dq)
        collision = self._in_collision()
        if collision:  # not commanded: the arm stops where it was (the water feels the stop)
            path = [(self._q, np.zeros(n), np.zeros(n))] * self.task.substeps
            self._set_arm(self._q, np.zeros(n))
        if self._twin is not None:
            from sloshless.controller.interface import Command

            for _, rate, _ in path:
                self._twin.apply(Command(0.0, 0.0, rate))
                self._twin.step()
            self._telemetry = self._twin.telemetry()
            q_meas = self._twin.state().q.copy()
            path[-1] = (q_meas, path[-1][1], path[-1][2])
        for qk, dqk, _ in path:  # the water as the robot estimates it from the arm's motion
            self._step_water(qk, dqk, h)
        self._q, self._dq, self._ddq = (v.copy() for v in path[-1])
        self._set_arm(self._q, self._dq)
        return collision

    # ------------------------------------------------------------------ what it sees
    def _tray_position(self) -> np.ndarray:
        if self._twin is not None:
            tel = self._telemetry
            return self._R_world_armbase.T @ (tel.p_world_tray - self._p_world_armbase)
        return self.robot.arm_fk(self._q, TRAY_FRAME)[0]

    def _achieved(self) -> np.ndarray:
        if self._twin is not None:
            slosh = np.radians(self._telemetry.slosh_deg)
        else:
            slosh = np.radians(self._water.sim.angle_deg)
        return goal_vector(self._tray_position(), slosh)

    def _cup_xy(self) -> np.ndarray:
        if self._twin is not None:
            return np.asarray(self._telemetry.p_tray_cup[:2], dtype=float) / self.cup.radius
        return np.zeros(2)

    def _obs(self, achieved: np.ndarray) -> dict[str, np.ndarray]:
        step = self.ik.solve(self._q, self._goal[:3]) - self._q
        obs = water_observation(
            self._q, self._dq, self._ddq, self.servo.v_max, self.servo.a_max,
            self._water.sim.x, self.params.omega_n, self._cup_xy(), achieved[:3], self._goal[:3],
            step)
        return {"observation": obs, "achieved_goal": achieved,
                "desired_goal": self._goal.copy()}

    def _at_rest(self) -> bool:
        J = self.robot.arm_jacobian(self._q, TRAY_FRAME)
        speed = float(np.linalg.norm(J[:3] @ self._dq))
        return speed < self.task.rest_speed and bool(np.all(np.abs(self._dq) < self.task.rest_rate))

    def _extra_info(self, info: dict[str, Any]) -> None:
        rest = self._at_rest()
        info.update(at_rest=rest,
                    arrived=rest and info["distance"] <= self.task.arrive_distance)
        if self._twin is not None:
            info.update(twin_info(self._telemetry))
        else:
            sim = self._water.sim
            info.update(spilled=bool(sim.spilled or self._water_lost),
                        spill_margin=float(sim.spill_margin), slosh_deg=float(sim.angle_deg),
                        cup_slip_m=0.0, cup_fell=False)

    # ------------------------------------------------------------------ episode end
    def _succeeded(self, info: dict[str, Any]) -> bool:
        return bool(info["arrived"])

    def _failed(self, info: dict[str, Any]) -> bool:
        return bool(info["spilled"] or info["cup_fell"])

    def _failure_penalty(self) -> float:
        return float(self.task.spill_penalty)

    @property
    def joint_acceleration(self) -> np.ndarray:
        """The servo's joint accelerations, rad/s^2."""
        return self._ddq.copy()

    def close(self) -> None:
        if self._twin is not None:
            self._twin.close()
            self._twin = None
        super().close()
