"""Gymnasium environments of the arm-reaching task on pybullet (any robot's arm, its base still).

``KinovaReachEnv`` (``sloshless/KinovaReach-v0``): the tray frame origin must reach a 3D goal.
``KinovaCupReachEnv`` (``sloshless/KinovaCupReach-v0``): the same with a free cup of water standing
on the tray (pybullet rigid-body contact plus the equivalent-pendulum water model), a tilt
penalty and ``spilled`` in ``info``. Both are registered by importing :mod:`controller.rl`::

    import sloshless.controller.rl
    env = gymnasium.make("sloshless/KinovaReach-v0")

Spaces and rewards are defined in :mod:`controller.rl.spaces`; the task settings
(:class:`controller.rl.config.ReachTaskConfig`) are keyword arguments of ``gymnasium.make``.

A step lasts ``dt`` (0.15625 s: 128 steps = 20 s); the action is held for the whole step while
the joint servo (:class:`controller.rl.servo.JointServo`) runs ``substeps`` times. Episodes are
truncated after ``max_steps`` (128) and end early at success only with
``terminate_on_success=True`` (off by default: HER wants fixed-length episodes).

Every size, joint name, limit and posture comes from the robot (:class:`RobotModel`, its robot
file): the observation has three entries per arm joint, the action one.

Reach env arm model: kinematic. The arm is velocity-controlled (the Jaco2's driver, ros2_control's
forward velocity controller) and tracks joint-rate commands closely, so the arm follows the
servo's rate commands exactly (``resetJointState``), and pybullet supplies forward kinematics and
collision detection. A step whose end posture collides (arm with itself, the base or the ground)
is undone and the arm stops (``info["collision"]``). This makes a step about 30 us of pybullet
instead of ~40 rigid-body substeps. The cup env uses
real dynamics (see :class:`KinovaCupReachEnv`).

Frames: goals are tray positions in the arm base frame (``arm.root_link``); the base sits at
the world origin, so the world frame is ``base_link``.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as pb
from gymnasium import spaces
from pybullet_utils.bullet_client import BulletClient

from sloshless.controller.angles import tilt_of, tilt_of_cos
from sloshless.controller.kinematics import (
    TRAY_FRAME,
    RobotModel,
    default_model,
    shipped_urdf_path,
)
from sloshless.controller.rl.config import ReachTaskConfig
from sloshless.controller.rl.servo import JointServo
from sloshless.controller.rl.spaces import (
    GOAL_DIM,
    compute_reward,
    goal_distance,
    goal_vector,
    observation_dim,
    observation_vector,
)
from sloshless.controller.rl.workspace import Workspace


@contextlib.contextmanager
def quiet_stdio() -> Iterator[None]:
    """Silence C-level stdout/stderr (pybullet's URDF importer warnings)."""
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def _task(config: ReachTaskConfig | dict | None, overrides: dict[str, Any],
          cls: type[ReachTaskConfig] = ReachTaskConfig) -> ReachTaskConfig:
    if isinstance(config, ReachTaskConfig):
        base = config.model_dump()
    else:
        base = dict(config or {})
    base.update(overrides)
    return cls.model_validate(base)


class KinovaReachEnv(gym.Env):
    """Reach a tray goal with the robot's arm, its base still (goal-conditioned, pybullet).

    Args:
        config: task settings (a :class:`ReachTaskConfig` or its dict); keyword arguments override
            single fields, e.g. ``gymnasium.make(ID, reward_type="continuous")``.
        robot: the robot model (default: the shipped robot).
        render_mode: only ``None`` (headless).

    ``reset(options=...)`` accepts ``{"goal": (x, y, z)}`` (tray goal in the arm base frame, m)
    and ``{"q": angles}`` (start posture, one per arm joint, rad) to replay fixed evaluation
    episodes.

    With ``tilt_source="water"`` a slosh model of ``cup``
    (:class:`controller.water_drive.WaterDrive`, a cup standing at the tray origin, no cup body)
    rides along, driven at every servo update by
    the tray's motion (pinocchio kinematics); the goals' tilt slot is then its slosh angle
    relative to the cup axis and ``info`` adds ``spilled``, ``spill_margin`` and ``slosh_deg``.
    """

    metadata = {"render_modes": [], "render_fps": 0}
    #: The settings class of the task.
    task_class: type[ReachTaskConfig] = ReachTaskConfig

    def __init__(
        self,
        config: ReachTaskConfig | dict | None = None,
        robot: RobotModel | None = None,
        render_mode: str | None = None,
        cup: Any = None,
        **overrides: Any,
    ) -> None:
        from sloshless.controller.cup import CupConfig

        if render_mode is not None:
            raise ValueError(f"render_mode: {type(self).__name__} renders nothing (use None)")
        self.task = _task(config, overrides, self.task_class)
        self.cup = cup if isinstance(cup, CupConfig) else CupConfig.model_validate(cup or {})
        self._water = None
        if self.task.tilt_source == "water" and type(self) is KinovaReachEnv:
            from sloshless.controller.slosh import SloshParams
            from sloshless.controller.water_drive import WaterDrive

            self._water = WaterDrive(SloshParams.from_cup(self.cup))
        self.robot = robot or default_model()
        n = self.robot.n_arm
        self.servo = JointServo(self.task, self.robot)
        self.workspace = Workspace(self.task.workspace, self.robot)
        # Tray positions lie within the arm's ~1 m reach; tilt is in [0, pi].
        lim = np.array([2.0, 2.0, 2.0, np.pi], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(observation_dim(n),),
                                          dtype=np.float32),
                "achieved_goal": spaces.Box(-lim, lim, dtype=np.float32),
                "desired_goal": spaces.Box(-lim, lim, dtype=np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        with quiet_stdio():
            self._sim = BulletClient(connection_mode=pb.DIRECT)
        self._load_world()
        self._q = np.asarray(self.robot.home, dtype=float)
        self._dq = np.zeros(n)
        self._goal = np.zeros(GOAL_DIM, dtype=np.float32)
        self._steps = 0

    # ------------------------------------------------------------------ pybullet world
    def _load_world(self) -> None:
        sim = self._sim
        sim.setGravity(0, 0, -9.81)
        flags = pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
        with quiet_stdio():
            self._robot_id = sim.loadURDF(
                str(self._urdf_path()), useFixedBase=True, flags=flags
            )
        self._plane_id = sim.createMultiBody(0, sim.createCollisionShape(pb.GEOM_PLANE))
        by_name: dict[str, int] = {}
        link_of: dict[str, int] = {}
        for j in range(sim.getNumJoints(self._robot_id)):
            info = sim.getJointInfo(self._robot_id, j)
            by_name[info[1].decode()] = j
            link_of[info[12].decode()] = j
        self._arm_idx = [by_name[n] for n in self.robot.joint_names]
        self._tray_idx = link_of[TRAY_FRAME]
        base_idx = link_of[self.robot.arm_base_frame]
        # Links that move with the arm: descendants of the arm base link below an arm joint
        # (not those fixed to the arm base, e.g. the UR's base_link_inertia on its mount).
        info = {j: sim.getJointInfo(self._robot_id, j) for j in link_of.values()}
        arm = set(self._arm_idx)
        moving = set()
        for j in link_of.values():
            k, below_joint = j, False
            while k != -1 and k != base_idx:
                below_joint = below_joint or k in arm
                k = info[k][16]
            if k == base_idx and below_joint:
                moving.add(j)
        self._moving_links = frozenset(moving)
        state = sim.getLinkState(self._robot_id, base_idx, computeForwardKinematics=True)
        R = np.array(sim.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        self._R_world_armbase = R
        self._p_world_armbase = np.array(state[4])

    def _urdf_path(self) -> str:
        if self.robot is default_model():
            return str(shipped_urdf_path())
        path = os.path.join(self._tmpdir(), "robot.urdf")
        with open(path, "w") as fh:
            fh.write(self.robot.urdf)
        return path

    def _tmpdir(self) -> str:
        import tempfile

        self._tmp = tempfile.TemporaryDirectory(prefix="sloshless-rl-")
        return self._tmp.name

    def _set_arm(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        dq = np.zeros(self.robot.n_arm) if dq is None else dq
        for j, qi, dqi in zip(self._arm_idx, q, dq, strict=True):
            self._sim.resetJointState(self._robot_id, j, float(qi), float(dqi))

    def _in_collision(self) -> bool:
        """Whether a link that moves with the arm penetrates the robot or the ground.

        The base's own contacts (the arm base on the chassis, the wheels on the ground) do not
        count; parent-child pairs are excluded by pybullet.
        """
        sim = self._sim
        sim.performCollisionDetection()
        moving = self._moving_links
        for c in sim.getContactPoints(bodyA=self._robot_id):
            if c[8] >= 0.0:  # contact distance: not penetrating
                continue
            other_moving = c[2] == self._robot_id and c[4] in moving
            if c[3] in moving or other_moving:
                return True
        return False

    def _posture_free(self, q: np.ndarray) -> bool:
        self._set_arm(q)
        return not self._in_collision()

    def tray_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tray frame origin (m) and rotation in the arm base frame, from pybullet."""
        st = self._sim.getLinkState(self._robot_id, self._tray_idx, computeForwardKinematics=True)
        R_world_tray = np.array(self._sim.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        R_ab = self._R_world_armbase.T
        p = R_ab @ (np.array(st[4]) - self._p_world_armbase)
        return p, R_ab @ R_world_tray

    # ------------------------------------------------------------------ goal-env API
    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray | float:
        """Vectorised reward (see :func:`controller.rl.spaces.compute_reward`)."""
        return compute_reward(achieved_goal, desired_goal, info, self.task)

    def _tilt(self, R_armbase_tray: np.ndarray) -> float:
        return tilt_of(R_armbase_tray)

    def _achieved(self) -> np.ndarray:
        p, R = self.tray_pose()
        if self._water is not None:
            return goal_vector(p, np.radians(self._water.sim.angle_deg))
        return goal_vector(p, self._tilt(R))

    # ------------------------------------------------------------------ water (reach env)
    def _tray_motion(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, ...]:
        """Tray rotation, origin velocity (m/s) and angular velocity (rad/s), arm base frame."""
        _, R = self.robot.arm_fk(q, TRAY_FRAME)
        J = self.robot.arm_jacobian(q, TRAY_FRAME)
        return R, J[:3] @ dq, J[3:] @ dq

    def _reset_water(self) -> None:
        R, v, w = self._tray_motion(self._q, self._dq)
        self._water.reset(R, v, w)
        self._water_lost = False

    def _step_water(self, q: np.ndarray, dq: np.ndarray, h: float) -> None:
        """Advance the water by ``h`` s given the servo's new ``(q, dq)`` (held over ``h``); the
        cup stands at the tray origin (:class:`controller.water_drive.WaterDrive`)."""
        R, v, w = self._tray_motion(q, dq)
        try:
            self._water.update(self._steps * self.task.dt, h, R, v, w)
        except ValueError:
            # The pendulum left its chart (the water is long spilled, far past 90 deg): what is
            # left of it settles; the spill stays recorded.
            self._water_lost = True
            self._water.reset(R, v, w)

    def _obs(self, achieved: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "observation": observation_vector(self._q, self._dq, self.servo.v_max),
            "achieved_goal": achieved,
            "desired_goal": self._goal.copy(),
        }

    def _info(self, achieved: np.ndarray, collision: bool = False) -> dict[str, Any]:
        d = float(goal_distance(achieved, self._goal))
        return {
            "is_success": d <= self.task.distance_threshold,
            "distance": d,
            "tilt": float(achieved[3]),
            "collision": collision,
            "t": self._steps * self.task.dt,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        if "goal" in options:
            p_goal = np.asarray(options["goal"], dtype=float).reshape(3)
        else:
            q_goal = self.workspace.sample_postures(rng, 1, accept=self._posture_free)[0]
            p_goal = self.workspace.tray_poses(q_goal)[0][0]
        self._goal = goal_vector(p_goal, 0.0)
        if "q" in options:
            q0 = np.asarray(options["q"], dtype=float).reshape(self.robot.n_arm)
            q0 = np.clip(self.servo.unwrap(q0), self.servo.lower, self.servo.upper)
        elif self.task.start == "home":
            q0 = np.asarray(self.robot.home, dtype=float)
        else:
            q0 = self.workspace.sample_postures(rng, 1, accept=self._posture_free)[0]
        self._q, self._dq = q0.copy(), np.zeros(self.robot.n_arm)
        self._q_start = q0.copy()
        self._steps = 0
        self._reset_sim()
        achieved = self._achieved()
        info = self._info(achieved)
        self._extra_info(info)
        return self._obs(achieved), info

    def _reset_sim(self) -> None:
        self._set_arm(self._q, self._dq)
        if self._water is not None:
            self._reset_water()

    def _advance(self, action: np.ndarray) -> bool:
        """Run the servo for one step; returns whether the step collided (and was undone)."""
        q, dq = self._q, self._dq
        h = self.task.dt / self.task.substeps
        path = []
        for _ in range(self.task.substeps):
            q, dq = self.servo.update(action, q, dq, h)
            path.append((q, dq))
        self._set_arm(q, dq)
        collision = self._in_collision()
        if collision:  # undone: the arm stops where it was (the water feels the stop)
            still = np.zeros(self.robot.n_arm)
            path = [(self._q, still)] * self.task.substeps
            self._set_arm(self._q, still)
        if self._water is not None:
            for qk, dqk in path:
                self._step_water(qk, dqk, h)
        self._q, self._dq = path[-1][0].copy(), path[-1][1].copy()
        return collision

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=float).reshape(self.action_space.shape),
                         -1.0, 1.0)
        collision = self._advance(action)
        self._steps += 1
        achieved = self._achieved()
        obs = self._obs(achieved)
        info = self._info(achieved, collision)
        self._extra_info(info)
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        failed = self._failed(info)
        if failed:
            reward -= self._failure_penalty()
        terminated = bool(self.task.terminate_on_success and self._succeeded(info))
        terminated = terminated or failed
        truncated = self._steps >= self.task.max_steps
        return obs, reward, terminated, truncated, info

    def _succeeded(self, info: dict[str, Any]) -> bool:
        """Hook for subclasses: whether the step counts as success (ends the episode with
        ``terminate_on_success``)."""
        return bool(info["is_success"])

    def _failure_penalty(self) -> float:
        """Hook for subclasses: what a failed episode's last step costs, besides its reward."""
        return 0.0

    def _extra_info(self, info: dict[str, Any]) -> None:
        """Add the water's state to ``info`` (water source; subclasses add more)."""
        if self._water is not None:
            sim = self._water.sim
            info.update(spilled=bool(sim.spilled or self._water_lost),
                        spill_margin=float(sim.spill_margin), slosh_deg=float(sim.angle_deg))

    def _failed(self, info: dict[str, Any]) -> bool:
        """Hook for subclasses: whether the episode ended in failure."""
        return False

    @property
    def goal(self) -> np.ndarray:
        """Current tray goal in the arm base frame, m."""
        return self._goal[:3].astype(float)

    @property
    def start_posture(self) -> np.ndarray:
        """The arm's joint angles when the episode began, rad."""
        return self._q_start.copy()

    @property
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm joint angles (rad) and rates (rad/s)."""
        return self._q.copy(), self._dq.copy()

    def close(self) -> None:
        if getattr(self, "_sim", None) is not None:
            with contextlib.suppress(Exception):
                self._sim.disconnect()
            self._sim = None
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            tmp.cleanup()
        super().close()


def _with_default_tilt_weight(config: ReachTaskConfig | dict | None, overrides: dict[str, Any],
                              weight: float) -> dict[str, Any]:
    """``overrides`` plus ``tilt_weight=weight`` unless the caller set the tilt weight."""
    if isinstance(config, ReachTaskConfig):
        given = "tilt_weight" in config.model_fields_set
    else:
        given = "tilt_weight" in (config or {})
    if not given and "tilt_weight" not in overrides:
        overrides = {**overrides, "tilt_weight": weight}
    return overrides


def twin_config(task: ReachTaskConfig, extra: dict[str, Any] | None = None) -> Any:
    """The :class:`sims.config.TwinConfig` of an environment on the twin: one servo update per
    control period (``substeps / dt``), physics at 10 times that, the water at a quarter of the
    physics rate, commands held; ``extra`` fields on top."""
    from sloshless.sims.config import TwinConfig

    control_hz = task.substeps / task.dt
    physics_hz = 10.0 * control_hz
    rates = {"physics_hz": physics_hz, "control_hz": control_hz,
             "water_hz": physics_hz / 4.0, "actuation": "hold"}
    return TwinConfig.model_validate({**rates, **(extra or {})})


def twin_info(tel: Any) -> dict[str, Any]:
    """The ``info`` entries of the twin's telemetry (:class:`sims.telemetry.TwinTelemetry`): the
    water (``spilled`` latched, ``spill_margin``, ``slosh_deg``) and the cup (``cup_slip_m``,
    ``cup_fell``)."""
    return {"spilled": bool(tel.spilled), "spill_margin": float(tel.spill_margin),
            "slosh_deg": float(tel.slosh_deg), "cup_slip_m": float(tel.cup_slip_m),
            "cup_fell": bool(tel.cup_fell)}


class KinovaCupReachEnv(KinovaReachEnv):
    """The reaching task with a free cup of water on the tray: the project's pybullet twin.

    The arm is the twin's (:class:`sims.twin.Twin`): the servo's joint-rate commands drive it
    exactly, while the cup is a free rigid body standing on the tray by friction (it can slide,
    tip and fall) and the water is the twin's slosh pendulum, coupled to the cup body. The twin
    runs physics at ``10 * substeps / dt`` Hz (1024 Hz for the defaults) with one servo update
    per control period. The reach env's own pybullet world still screens postures for collisions;
    a step predicted to collide is not commanded (the arm stops, ``info["collision"]``).

    The achieved goal's tilt is the cup's: the angle of its axis from vertical (rad), or with
    ``tilt_source="water"`` the twin's slosh angle relative to the cup axis (rad). The reward
    adds ``-tilt_weight * tilt`` (default ``tilt_weight`` 1.0 per rad). ``info`` adds
    ``spilled`` (water has spilled this episode, latched), ``spill_margin`` (1 calm, <= 0
    spilling), ``slosh_deg``, ``cup_slip_m`` and ``cup_fell``; a fallen cup ends the episode.

    Args:
        config: task settings, as :class:`KinovaReachEnv`.
        robot: the robot model.
        render_mode: only ``None``.
        cup: the cup and water (default :class:`controller.cup.CupConfig`).
        twin: extra :class:`sims.config.TwinConfig` fields (the rates are set from the task).
        **overrides: task fields.
    """

    DEFAULT_TILT_WEIGHT = 1.0

    def __init__(
        self,
        config: ReachTaskConfig | dict | None = None,
        robot: RobotModel | None = None,
        render_mode: str | None = None,
        cup: Any = None,
        twin: dict[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        from sloshless.sims.twin import Twin

        overrides = _with_default_tilt_weight(config, overrides, self.DEFAULT_TILT_WEIGHT)
        super().__init__(config, robot, render_mode, cup=cup, **overrides)
        self.twin_config = twin_config(self.task, twin)
        self._make_twin = lambda: Twin(self.robot, self.cup, self.twin_config)
        self._twin = self._make_twin()

    def _reset_sim(self) -> None:
        super()._reset_sim()
        # A fresh pybullet world per episode: re-creating the cup body in the old one leaves
        # contact caches that make equal seeds differ in the 13th digit.
        self._twin.close()
        self._twin = self._make_twin()
        self._twin.reset((0.0, 0.0, 0.0), self._q)

    def _advance(self, action: np.ndarray) -> bool:
        from sloshless.controller.interface import Command

        h = self.task.dt / self.task.substeps
        q, dq = self._q, self._dq
        rates = []
        for _ in range(self.task.substeps):
            q, dq = self.servo.update(action, q, dq, h)
            rates.append(dq)
        self._set_arm(q)
        collision = self._in_collision()
        if collision:
            rates = [np.zeros(self.robot.n_arm)] * self.task.substeps
        for rate in rates:
            self._twin.apply(Command(0.0, 0.0, rate))
            self._twin.step()
        state = self._twin.state()
        self._q, self._dq = state.q.copy(), rates[-1].copy()
        self._set_arm(self._q, self._dq)
        return collision

    def _achieved(self) -> np.ndarray:
        tel = self._twin.telemetry()
        self._telemetry = tel
        p_armbase = self._R_world_armbase.T @ (tel.p_world_tray - self._p_world_armbase)
        if self.task.tilt_source == "water":
            return goal_vector(p_armbase, np.radians(tel.slosh_deg))
        w, x, y, z = tel.quat_world_cup_wxyz
        # z component of the cup axis in the world: R[2, 2] of the quaternion.
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)
        return goal_vector(p_armbase, tilt_of_cos(cos_tilt))

    def _extra_info(self, info: dict[str, Any]) -> None:
        info.update(twin_info(self._telemetry))

    def _failed(self, info: dict[str, Any]) -> bool:
        return bool(info["cup_fell"])

    def close(self) -> None:
        twin = getattr(self, "_twin", None)
        if twin is not None:
            twin.close()
            self._twin = None
        super().close()
