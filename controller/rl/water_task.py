"""The water-carrying arm task: its settings and what its policy sees.

The task is the seed's waiter problem: the base stands still, a cup of water stands on the tray,
and the arm carries the tray to a goal within reach without spilling. The policy commands joint
accelerations (:class:`controller.rl.servo.AccelerationServo`, jerk-limited as the NMPC's inputs
are), so its motion is smooth by construction.

The observation (:func:`water_observation`, float32, length :func:`observation_size`) holds what
the robot can know:

- ``sin q``, ``cos q`` (n each), ``dq / v_max``, ``ddq / a_max`` (n each): the arm's state;
- the water's pendulum ``(a, b)`` (rad) and rates over the natural frequency: the water
  simulator's state in training, the service's estimate from motion at run time (the same
  :class:`controller.water_drive.WaterDrive`);
- the cup's place on the tray ``(x, y)`` over the cup radius (0: standing at the tray origin);
- the tray-to-goal vector ``e`` twice: ``e / 0.1 m`` and ``tanh(e / 0.02 m)`` (the second
  resolves the last centimetres), and the tray position (m);
- the joint step to the level-tray posture at the goal nearest the current one
  (:class:`controller.rl.level_ik.LevelIk`), twice: over 0.5 rad and ``tanh(step / 0.05 rad)``.
  It is what the robot's kinematics say about the goal (the reach check every goal passes
  solves the same problem), not a command: the network decides the motion.

Frames: tray frame origin positions in the arm base frame (z up: the arm is mounted level).
Angles rad, times s.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt

from sloshless.controller.rl.config import ReachTaskConfig, ServoConfig, WorkspaceConfig

#: Scales of the tray-to-goal vector in the observation, m.
GOAL_SCALE_M = 0.1
FINE_SCALE_M = 0.02
#: Scales of the IK step in the observation, rad.
STEP_SCALE_RAD = 0.5
FINE_STEP_RAD = 0.05


class WaterTaskConfig(ReachTaskConfig):
    """The water task: a :class:`ReachTaskConfig` with the water's terms and its own defaults.

    One step lasts ``dt`` (0.02 s, 50 decisions a second) with ``substeps`` servo and water
    updates; 1000 steps make the 20 s of the loop's reach criterion.
    """

    action_mode: Literal["acceleration"] = Field(
        "acceleration", description="actions are joint accelerations over the servo's limits "
        "(jerk-limited, integrated by :class:`AccelerationServo`)")
    dt: PositiveFloat = Field(0.02, le=1.0, description="length of one step, s")
    substeps: PositiveInt = Field(2, le=1000, description="servo and water updates per step")
    max_steps: PositiveInt = Field(1000, description="steps per episode (truncation)")
    reward_type: Literal["sparse", "continuous"] = Field(
        "continuous", description="sparse: -1 unless within distance_threshold, else 0; "
        "continuous: minus the distance in m")
    workspace: WorkspaceConfig = WorkspaceConfig(max_tilt_deg=5.0)
    servo: ServoConfig = ServoConfig(jerk_limit=10.0)
    physics: Literal["kinematic", "twin"] = Field(
        "kinematic",
        description="kinematic: the arm follows the servo exactly and the water is the slosh "
        "model at the tray origin (fast, for training); twin: the project's pybullet twin, with "
        "the cup a free body that can slide and tip (for evaluation)")
    tilt_source: Literal["water"] = Field(
        "water", description="the goals' fourth slot is the water's slosh angle (rad)")
    tilt_weight: NonNegativeFloat = Field(
        0.1, description="reward penalty per rad of slosh angle, per step")
    spill_penalty: NonNegativeFloat = Field(
        10.0, description="reward penalty of a spill (the episode ends)")
    arrive_distance: PositiveFloat = Field(
        0.01, description="the loop's reach radius: arrived when this close and at rest, m")
    rest_speed: PositiveFloat = Field(
        0.01, description="tray speed below which the arm is at rest, m/s")
    rest_rate: PositiveFloat = Field(
        0.02, description="joint rate below which the arm is at rest, rad/s")


def observation_size(n_joints: int) -> int:
    """Length of the observation for an arm of ``n_joints``."""
    return 6 * n_joints + 4 + 2 + 9


def water_observation(q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, v_max: np.ndarray,
                      a_max: np.ndarray, water_x: np.ndarray, omega_n: float,
                      cup_xy: np.ndarray, p_tray: np.ndarray, p_goal: np.ndarray,
                      step: np.ndarray) -> np.ndarray:
    """The policy's input (see the module).

    Args:
        q, dq, ddq: joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
        v_max, a_max: the servo's rate and acceleration limits.
        water_x: the pendulum state ``(a, b, da, db)`` (rad, rad/s).
        omega_n: the pendulum's natural frequency, rad/s.
        cup_xy: the cup's place on the tray over its radius.
        p_tray, p_goal: tray and goal positions, m.
        step: the IK's joint step to the goal at this state, rad.
    """
    x = np.asarray(water_x, dtype=float)
    e = np.asarray(p_goal, dtype=float) - np.asarray(p_tray, dtype=float)
    parts = [
        np.sin(q), np.cos(q),
        np.clip(np.asarray(dq) / v_max, -1.0, 1.0), np.clip(np.asarray(ddq) / a_max, -1.0, 1.0),
        x[:2], x[2:] / omega_n, np.asarray(cup_xy, dtype=float),
        np.clip(np.asarray(step) / STEP_SCALE_RAD, -1.0, 1.0),
        np.tanh(np.asarray(step) / FINE_STEP_RAD),
        e / GOAL_SCALE_M, np.tanh(e / FINE_SCALE_M), np.asarray(p_tray, dtype=float),
    ]
    return np.concatenate(parts).astype(np.float32)
