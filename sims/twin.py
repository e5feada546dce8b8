"""The pybullet twin: the robot moved exactly by its velocity commands, a free cup on its tray,
and the water in the cup.

How it simulates (all in one headless pybullet world, gravity applied by hand):

- The robot is driven *kinematically*. Each physics step the base pose and the arm angles are
  set from the exact integration of the commanded velocities (unicycle arc for the Jackal, which
  cannot move sideways; linear for the joints) together with the step's velocities, so every
  link - the tray above all - has the right pose *and* the right velocity in pybullet's contact
  solver, and the cup riding on the tray by friction sees the true tray motion. Arm joints also
  hold their rate with velocity motors, and the robot's masses are scaled up
  (``TwinConfig.robot_mass_scale``) so the cup cannot push it within a step.
- World gravity is zero; the cup gets its weight by hand each step (so the kinematically moved
  robot does not sag between steps). The cup is a free cylinder (mass: cup + water) with
  friction ``cup.friction * TwinConfig.tray_friction`` on the tray (pybullet multiplies the
  two bodies' coefficients); it can slide, tip and fall off, onto a floor at z = 0.
- The water is :class:`controller.slosh.SloshSimulator` driven by the cup body's actual motion;
  its force acts back on the cup (:mod:`sims.water`).

Public API: :class:`Twin` (``reset``, ``apply``, ``step``, ``state``, ``telemetry``,
``metrics``, ``set_cup``, ``close``). Frames and units as in :mod:`sims.telemetry`.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

from controller import kinova_j2n6s300 as kin
from controller.cup import GRAVITY, CupConfig
from controller.interface import Command, RobotState
from controller.kinematics import EE_FRAME, TRAY_FRAME, RobotModel
from controller.slosh import SloshParams
from controller.validation import finite_vector
from sims import bullet
from sims.actuators import ActuatorLimits, Actuators, integrate_unicycle
from sims.bullet import cross3
from sims.config import TwinConfig
from sims.cup_body import CupBody, mass_properties
from sims.pacing import RealtimePacer
from sims.telemetry import TwinMetrics, TwinTelemetry
from sims.water import CupWater

_MOTOR_FORCE = 1e6  # N m: arm velocity motors far stronger than any contact load


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(np.dot(u, v), -1.0, 1.0))))


class Twin:
    """A simulated robot with a cup of water on its tray.

    Args:
        robot: the robot's kinematics (its URDF is what pybullet loads).
        cup: the cup and its water.
        config: simulation settings; default :class:`TwinConfig`.

    After construction the robot stands at the origin in its home posture with the cup on the
    tray; call :meth:`reset` to start elsewhere.
    """

    def __init__(self, robot: RobotModel, cup: CupConfig, config: TwinConfig | None = None
                 ) -> None:
        self.robot = robot
        self.config = config or TwinConfig()
        self._cupcfg = cup
        self._dt = self.config.physics_dt
        self._client = bullet.connect()
        c = self._client
        c.setGravity(0.0, 0.0, 0.0)
        c.setPhysicsEngineParameter(
            fixedTimeStep=self._dt, numSubSteps=1,
            numSolverIterations=self.config.solver_iterations,
        )
        urdf_path = self._write_urdf(robot.urdf)
        try:  # pybullet reads the file once, here
            self._robot = c.loadURDF(
                urdf_path, [0, 0, 0], [0, 0, 0, 1], useFixedBase=False,
                flags=c.URDF_USE_INERTIA_FROM_FILE,
            )
        finally:
            os.unlink(urdf_path)
        joints = bullet.joint_indices(c, self._robot)
        links = bullet.link_indices(c, self._robot)
        self._arm = [joints[n] for n in kin.ARM_JOINTS]
        self._tray = links[TRAY_FRAME]
        self._ee = links[EE_FRAME]
        self._tray_size = robot.config.tray.size
        self._setup_robot_dynamics()
        self._act = Actuators(self._limits(), self.config.substeps
                              if self.config.actuation == "ramp" else 1)
        floor_shape = c.createCollisionShape(c.GEOM_PLANE)
        self._floor = c.createMultiBody(0.0, floor_shape, -1, [0, 0, 0], [0, 0, 0, 1])
        for link in range(-1, c.getNumJoints(self._robot)):
            c.setCollisionFilterPair(self._floor, self._robot, -1, link, 0)
        self._pacer = RealtimePacer(self.config.control_dt) if self.config.paced else None
        self._cup: CupBody | None = None
        self._water: CupWater | None = None
        try:
            self._check_cup_fits(cup)
            self.reset((0.0, 0.0, 0.0), kin.HOME_Q)
        except Exception:
            self.close()
            raise

    # ------------------------------------------------------------------ set-up
    def _write_urdf(self, urdf: str) -> str:
        fd, path = tempfile.mkstemp(prefix="sloshless_twin_", suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(bullet.urdf_for_bullet(urdf))
        return path

    def _setup_robot_dynamics(self) -> None:
        c, body, scale = self._client, self._robot, self.config.robot_mass_scale
        for link in range(-1, c.getNumJoints(body)):
            info = c.getDynamicsInfo(body, link)
            c.changeDynamics(
                body, link, mass=info[0] * scale,
                localInertiaDiagonal=[i * scale for i in info[2]],
                linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
            )
            if link >= 0:  # no default motors anywhere; the arm gets its own below
                c.setJointMotorControl2(body, link, c.VELOCITY_CONTROL, force=0.0)
        c.changeDynamics(body, self._tray, lateralFriction=self.config.tray_friction,
                         spinningFriction=0.0, rollingFriction=0.0, restitution=0.0)

    def _limits(self) -> ActuatorLimits:
        c, cfg = self._client, self.config
        max_dq, lower, upper = [], [], []
        for j in self._arm:
            info = c.getJointInfo(self._robot, j)
            lo, hi, vmax = info[8], info[9], info[11]
            limited = info[2] == c.JOINT_REVOLUTE and hi > lo
            lower.append(lo if limited else -np.inf)
            upper.append(hi if limited else np.inf)
            max_dq.append(vmax if vmax > 0 else np.inf)
        return ActuatorLimits(
            max_v=cfg.max_v, max_omega=cfg.max_omega, max_base_acc=cfg.max_base_acc,
            max_base_alpha=cfg.max_base_alpha, max_dq=np.minimum(max_dq, kin.VELOCITY_LIMITS),
            max_ddq=cfg.max_joint_acc, q_lower=np.array(lower), q_upper=np.array(upper),
        )

    @property
    def limits(self) -> ActuatorLimits:
        """The velocity, acceleration and joint limits the twin enforces."""
        return self._act.limits

    @property
    def cup(self) -> CupConfig:
        """The cup now on the tray."""
        return self._cupcfg

    # ------------------------------------------------------------------ robot pose in pybullet
    def _set_robot(self, pose: np.ndarray, q: np.ndarray, u: np.ndarray) -> None:
        """Put the robot at ``pose``/``q`` moving with ``u = (v, omega, dq)`` over the step."""
        c, body = self._client, self._robot
        x, y, yaw = pose
        yaw_mid = yaw + 0.5 * u[1] * self._dt
        c.resetBasePositionAndOrientation(body, [x, y, 0.0], bullet.yaw_quat_xyzw(yaw))
        c.resetBaseVelocity(body, [u[0] * math.cos(yaw_mid), u[0] * math.sin(yaw_mid), 0.0],
                            [0.0, 0.0, u[1]])
        for j, qj, dqj in zip(self._arm, q, u[2:], strict=True):
            c.resetJointState(body, j, float(qj), float(dqj))
        c.setJointMotorControlArray(body, self._arm, c.VELOCITY_CONTROL,
                                    targetVelocities=[float(v) for v in u[2:]],
                                    forces=[_MOTOR_FORCE] * 6)

    def _link_motion(self, link: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(p, quat_xyzw, v, omega)`` of a robot link frame, world, m and m/s."""
        s = self._client.getLinkState(self._robot, link, computeLinkVelocity=1,
                                      computeForwardKinematics=1)
        p_com, p_frame = np.asarray(s[0]), np.asarray(s[4])
        omega = np.asarray(s[7])
        v_frame = np.asarray(s[6]) + cross3(omega, p_frame - p_com)  # s[6] is at the COM
        return p_frame, np.asarray(s[5]), v_frame, omega

    # ------------------------------------------------------------------ public API
    def reset(self, base_pose, q, cup: CupConfig | None = None) -> None:
        """Stand the robot still at ``base_pose`` in posture ``q`` with a calm cup on the tray.

        Args:
            base_pose: ``(x, y, yaw)`` of ``base_link`` in the world, m, m, rad.
            q: six arm joint angles, rad (within the URDF limits).
            cup: a new cup, or ``None`` to keep the current one.

        Raises:
            ValueError: a wrong-sized, non-finite or out-of-limit value (nothing changes).
        """
        pose = finite_vector(base_pose, 3, "base_pose")
        q = finite_vector(q, 6, "q")
        lim = self._act.limits
        for i in range(6):
            if not lim.q_lower[i] - 1e-9 <= q[i] <= lim.q_upper[i] + 1e-9:
                raise ValueError(
                    f"q[{i}] = {q[i]:.4f} rad is outside the joint limits "
                    f"[{lim.q_lower[i]:.4f}, {lim.q_upper[i]:.4f}]"
                )
        if cup is not None:
            self._check_cup_fits(cup)
            self._cupcfg = cup
        self._pose, self._q = pose, q.copy()
        self._act.reset()
        self._t = 0.0
        self._k = 0
        self._metrics = TwinMetrics()
        self._set_robot(self._pose, self._q, np.zeros(8))
        self._spawn_cup()
        for _ in range(round(self.config.settle_s / self._dt)):
            self._set_robot(self._pose, self._q, np.zeros(8))
            self._apply_cup_forces()
            self._client.stepSimulation()
        self._zero_references()
        if self._pacer is not None:
            self._pacer.reset()

    def set_cup(self, cup: CupConfig) -> None:
        """Replace the cup (geometry, fill, friction): a new calm cup stands on the tray at the
        configured spot, moving with it; slip and spill records start afresh.

        Raises:
            ValueError: the cup does not fit on the tray at ``config.cup_spot`` (nothing changes).
        """
        self._check_cup_fits(cup)
        self._cupcfg = cup
        self._spawn_cup()
        self._zero_references()

    def apply(self, cmd: Command) -> None:
        """Hold ``cmd`` from now on (clamped to the limits; see :class:`TwinConfig`).

        Raises:
            ValueError: a non-finite command or one without six joint rates (ignored).
        """
        self._act.command(cmd)

    def step(self) -> None:
        """Advance one control period (``config.substeps`` physics steps); paced to the wall
        clock when ``config.paced``."""
        for _ in range(self.config.substeps):
            self._physics_step()
        if self._pacer is not None:
            self._pacer.wait()

    def state(self) -> RobotState:
        """What the robot's sensors would report now."""
        return RobotState(
            t=self._t, base_pose=self._pose.copy(), base_twist=self._act.twist.copy(),
            q=self._q.copy(), dq=self._act.dq.copy(),
        )

    def metrics(self) -> TwinMetrics:
        """Extremes since the last :meth:`reset` (a copy)."""
        return TwinMetrics(**self._metrics.__dict__)

    def telemetry(self) -> TwinTelemetry:
        """A snapshot of robot, tray, cup and water now."""
        w = self._water
        margin = w.sim.spill_margin if w else 1.0
        return TwinTelemetry(
            t=self._t, base_x=float(self._pose[0]), base_y=float(self._pose[1]),
            base_yaw=float(self._pose[2]), base_v=float(self._act.twist[0]),
            base_omega=float(self._act.twist[1]), q=self._q.copy(), dq=self._act.dq.copy(),
            p_world_tray=self._p_tray.copy(),
            quat_world_tray_wxyz=bullet.quat_xyzw_to_wxyz(self._quat_tray_xyzw),
            tray_tilt_deg=self._tray_tilt_deg, tray_speed_mps=self._tray_speed,
            tray_acc_mps2=self._tray_acc, ee_speed_mps=self._ee_speed, ee_acc_mps2=self._ee_acc,
            p_world_cup=self._p_cup.copy(),
            quat_world_cup_wxyz=bullet.quat_xyzw_to_wxyz(
                bullet.quat_xyzw_from_rotation(self._R_cup)),
            p_tray_cup=self._p_tray_cup.copy(), cup_slip_m=self._slip, cup_tilt_deg=self._tilt,
            cup_fell=self._metrics.cup_fell,
            slosh_deg=w.sim.angle_deg if w else 0.0,
            wall_rise_m=w.sim.wall_rise_m if w else 0.0,
            spill_margin=margin, spilled=self._metrics.spilled,
            spill_count=self._metrics.spill_count, first_spill_t=self._metrics.first_spill_t,
            water_normal_cup=w.surface_normal_cup if w else np.array([0.0, 0.0, 1.0]),
            water_rise_azimuth_deg=w.rise_azimuth_deg if w else 0.0,
        )

    @property
    def t(self) -> float:
        """Simulated time since the last reset, s."""
        return self._t

    def close(self) -> None:
        """Disconnect pybullet (idempotent)."""
        if self._client is not None:
            try:
                self._client.disconnect()
            finally:
                self._client = None

    def __enter__(self) -> Twin:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _check_cup_fits(self, cup: CupConfig) -> None:
        sx, sy = self.config.cup_spot
        half_l, half_w = self._tray_size[0] / 2, self._tray_size[1] / 2
        if abs(sx) + cup.radius > half_l or abs(sy) + cup.radius > half_w:
            raise ValueError(
                f"cup_spot ({sx}, {sy}) m with cup radius {cup.radius} m does not fit on the "
                f"{2 * half_l:.3f} x {2 * half_w:.3f} m tray"
            )

    def _spawn_cup(self) -> None:
        if self._cup is not None:
            self._cup.remove()
        cup = self._cupcfg
        use_water = self.config.water and cup.fill_height > 0
        params = SloshParams.from_cup(cup) if use_water else None
        p_tray, quat_tray_xyzw, v_tray, omega_tray = self._link_motion(self._tray)
        R_tray = bullet.rotation_from_quat_xyzw(quat_tray_xyzw)
        sx, sy = self.config.cup_spot
        p_cup = p_tray + R_tray @ np.array([sx, sy, 0.0])
        self._cup = CupBody(self._client, cup, mass_properties(cup, params), p_cup, R_tray)
        v_cup = v_tray + cross3(omega_tray, p_cup - p_tray)
        self._client.resetBaseVelocity(self._cup.body, v_cup.tolist(), omega_tray.tolist())
        self._water = CupWater(params) if params is not None else None
        self._water_active = self._water is not None
        if self._water is not None:
            self._water.reset(R_tray)

    def _apply_cup_forces(self) -> None:
        cup = self._cup
        p_cup, R_cup, p_com = cup.pose()
        cup.apply_force(np.array([0.0, 0.0, -cup.props.mass * GRAVITY]), p_com)
        if self._water_active:
            pivot, r0 = self._water.points_world(p_cup, R_cup)
            cup.apply_force(self._water.F_world_pivot, pivot)
            cup.apply_force(self._water.F_world_r0, r0)

    def _zero_references(self) -> None:
        """Take the cup's current place on the tray as the slip reference; reset the water."""
        self._v_tray_prev = None
        self._v_ee_prev = None
        self._update_links(np.concatenate([self._act.twist, self._act.dq]))
        p_cup, R_cup, _ = self._cup.pose()
        R_tray = bullet.rotation_from_quat_xyzw(self._quat_tray_xyzw)
        self._cup_ref = (R_tray.T @ (p_cup - self._p_tray))[:2]
        if self._water is not None:
            self._water.reset(R_cup)
            self._water_active = True
        m = self._metrics
        m.spilled, m.spill_count, m.first_spill_t = False, 0, None
        m.cup_fell, m.fell_t = False, None
        self._update_cup(p_cup, R_cup)

    def _update_links(self, u: np.ndarray) -> None:
        """Tray and end-effector motion at the start of a physics step (robot already set)."""
        p, quat_xyzw, v_tray, _ = self._link_motion(self._tray)
        _, _, v_ee, _ = self._link_motion(self._ee)
        self._p_tray, self._quat_tray_xyzw = p, quat_xyzw
        R_tray = bullet.rotation_from_quat_xyzw(quat_xyzw)
        self._tray_tilt_deg = _angle_deg(R_tray[:, 2], np.array([0.0, 0.0, 1.0]))
        dt = self._dt
        self._tray_acc = (0.0 if self._v_tray_prev is None
                          else float(np.linalg.norm(v_tray - self._v_tray_prev)) / dt)
        self._ee_acc = (0.0 if self._v_ee_prev is None
                        else float(np.linalg.norm(v_ee - self._v_ee_prev)) / dt)
        self._v_tray_prev, self._v_ee_prev = v_tray, v_ee
        self._tray_speed = float(np.linalg.norm(v_tray))
        self._ee_speed = float(np.linalg.norm(v_ee))
        m = self._metrics
        m.max_tray_speed_mps = max(m.max_tray_speed_mps, self._tray_speed)
        m.max_tray_acc_mps2 = max(m.max_tray_acc_mps2, self._tray_acc)
        m.max_ee_speed_mps = max(m.max_ee_speed_mps, self._ee_speed)
        m.max_ee_acc_mps2 = max(m.max_ee_acc_mps2, self._ee_acc)
        m.max_tray_tilt_deg = max(m.max_tray_tilt_deg, self._tray_tilt_deg)

    def _update_cup(self, p_cup: np.ndarray, R_cup: np.ndarray) -> None:
        """Cup-on-tray metrics from the cup's pose and the tray's (both at the same instant)."""
        R_tray = bullet.rotation_from_quat_xyzw(self._quat_tray_xyzw)
        self._p_cup, self._R_cup = p_cup, R_cup
        self._p_tray_cup = R_tray.T @ (p_cup - self._p_tray)
        self._slip = float(np.linalg.norm(self._p_tray_cup[:2] - self._cup_ref))
        self._tilt = _angle_deg(R_cup[:, 2], R_tray[:, 2])
        cfg, m = self.config, self._metrics
        x, y, z = self._p_tray_cup
        off = (abs(z) > cfg.fell_gap_m or abs(x) > self._tray_size[0] / 2
               or abs(y) > self._tray_size[1] / 2)
        if not m.cup_fell and (off or self._tilt > cfg.fell_tilt_deg):
            m.cup_fell, m.fell_t = True, self._t
            self._pour_out()
        m.max_cup_slip_m = max(m.max_cup_slip_m, self._slip)
        m.max_cup_tilt_deg = max(m.max_cup_tilt_deg, self._tilt)
        w = self._water
        if w is not None and self._water_active:
            sim = w.sim
            m.max_slosh_deg = max(m.max_slosh_deg, sim.angle_deg)
            m.min_spill_margin = min(m.min_spill_margin, sim.spill_margin)
            m.max_wall_rise_m = max(m.max_wall_rise_m, sim.wall_rise_m)
            m.spilled = m.spilled or sim.spilled
            m.spill_count = sim.spill_count
            m.first_spill_t = w.first_spill_t

    def _pour_out(self) -> None:
        """The cup fell (or its water model broke down): the water counts as spilled from now
        on; the slosh model stops, its last state stays in the telemetry."""
        m = self._metrics
        if self._cupcfg.fill_height > 0 and not m.spilled:
            m.spilled, m.spill_count, m.first_spill_t = True, m.spill_count + 1, self._t
        self._water_active = False

    def _physics_step(self) -> None:
        dt = self._dt
        u = self._act.advance(dt, self._q)
        self._set_robot(self._pose, self._q, u)
        self._update_links(u)
        self._apply_cup_forces()
        self._client.stepSimulation()
        self._pose = integrate_unicycle(self._pose, u[0], u[1], dt)
        self._q = self._q + u[2:] * dt
        self._k += 1
        self._t = self._k * dt
        # tray pose at the end of the step (pybullet moved the robot along with the cup; it is
        # within ~1e-6 m of the exact pose set at the next step), for the cup-on-tray metrics
        p_tray, quat_xyzw, _, _ = self._link_motion(self._tray)
        self._p_tray, self._quat_tray_xyzw = p_tray, quat_xyzw
        p_cup, R_cup, _ = self._cup.pose()
        w = self._water
        if self._water_active and self._k % self.config.water_every == 0:
            v_cup, omega_cup = self._cup.velocity(R_cup)
            try:
                w.update(self._t, dt * self.config.water_every, R_cup, v_cup, omega_cup)
            except ValueError:  # the pendulum left its chart (a violent impact): water is lost
                self._pour_out()
        self._update_cup(p_cup, R_cup)
