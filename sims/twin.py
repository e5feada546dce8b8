"""The pybullet twin: the robot moved exactly by its velocity commands, the payload standing
free on its tray, and the water in each container.

How it simulates (all in one headless pybullet world, gravity applied by hand):

- The robot is driven *kinematically*. Each physics step the base pose and the arm angles are
  set from the exact integration of the commanded velocities (unicycle arc for the Jackal, which
  cannot move sideways; linear for the joints) together with the step's velocities, so every
  link - the tray above all - has the right pose *and* the right velocity in pybullet's contact
  solver, and the objects riding on the tray by friction see the true tray motion. Arm joints
  also hold their rate with velocity motors, and the robot's masses are scaled up
  (``TwinConfig.robot_mass_scale``) so the payload cannot push it within a step.
- Every payload object (:class:`controller.payload.Payload`) is its own free pybullet body, a
  cylinder or a box (:mod:`sims.cup_body`), spawned at its place: on the tray, or on top of the
  object it stands ``on`` (a stack is real contacts). World gravity is zero; every body gets its
  weight by hand each step (so the kinematically moved robot does not sag between steps). The
  payload settles for ``settle_s`` at reset. Bodies can slide, tip and fall off, onto a floor at
  z = 0.
- Friction: pybullet multiplies the two bodies' ``lateralFriction`` at a contact. The tray link
  gets ``TwinConfig.tray_friction``; the body coefficients are solved down the support tree so
  that each object's contact with its support has exactly ``obj.friction * tray_friction`` on the
  tray and ``obj.friction`` on another object: ``mu_body = obj.friction`` for an object on the
  tray, ``mu_body = obj.friction / mu_body(support)`` for one on a support (:func:`body_friction`).
  Contacts the payload does not describe (two objects side by side, the floor) get the product
  of whatever the two bodies have.
- The water of each container is a :class:`controller.water_drive.WaterDrive` driven by that
  container body's own motion; its force acts back on that body (:mod:`sims.water`). A container
  that falls pours out (its water counts as spilled).
- Per object: slip (its base's travel in its support's frame since the reset), tilt (against its
  support's normal), fell (tilt beyond ``fell_tilt_deg``, its base off its support's plane by
  ``fell_gap_m`` or off its support's top / the tray, or its support fell), spill; reported by
  name (:class:`sims.telemetry.ObjectTelemetry`, :class:`sims.telemetry.ObjectMetrics`).

Public API: :class:`Twin` (``reset``, ``apply``, ``step``, ``state``, ``telemetry``,
``metrics``, ``set_payload``, ``set_cup``, ``set_obstacles``, ``close``).

Obstacles (:mod:`sims.obstacle_bodies`): kinematic bodies moved by
:meth:`controller.obstacles.Obstacle.position_at` each physics step; contacts with any robot link
and payload body are collision events, clearances are measured every control tick. Frames and
units as in :mod:`sims.telemetry`.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, replace

import numpy as np

from sloshless.controller.angles import tilt_of_cos
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.obstacles import Obstacle, parse_obstacles
from sloshless.controller.payload import Payload, PayloadObject, as_payload
from sloshless.controller.slosh import SloshParams
from sloshless.controller.validation import finite_vector
from sloshless.sims import bullet
from sloshless.sims.actuators import ActuatorLimits, Actuators
from sloshless.sims.bullet import cross3
from sloshless.sims.config import TwinConfig
from sloshless.sims.cup_body import ObjectBody, object_mass_properties
from sloshless.sims.obstacle_bodies import ObstacleBodies
from sloshless.sims.pacing import RealtimePacer
from sloshless.sims.realism import CommandDelay, Jitter, Sensors, steps_of
from sloshless.sims.telemetry import ObjectMetrics, ObjectTelemetry, TwinMetrics, TwinTelemetry
from sloshless.sims.water import CupWater

_MOTOR_FORCE = 1e6  # N m: arm velocity motors far stronger than any contact load


_Z = np.array([0.0, 0.0, 1.0])


def body_friction(payload: Payload) -> list[float]:
    """Each object's pybullet ``lateralFriction`` so that, with pybullet's product rule, its
    contact with its support has ``obj.friction`` (times the tray link's own coefficient for an
    object on the tray): ``obj.friction`` on the tray, ``obj.friction / mu(support)`` on a
    support."""
    out: list[float | None] = [None] * len(payload.objects)
    by_name = {o.name: i for i, o in enumerate(payload.objects)}

    def mu(i: int) -> float:
        if out[i] is None:
            o = payload.objects[i]
            out[i] = o.friction if o.on is None else o.friction / mu(by_name[o.on])
        return out[i]

    return [mu(i) for i in range(len(payload.objects))]


@dataclass
class _Item:
    """One payload object in the twin (its body, water, support and running state)."""

    index: int
    obj: PayloadObject
    body: ObjectBody
    support: int | None  # index of the supporting object, None: the tray
    water: CupWater | None
    metrics: ObjectMetrics
    water_active: bool = False
    ref_x: float = 0.0  # its place on its support at the reset, m (support frame)
    ref_y: float = 0.0
    # pose now in plain floats (the hot path): base centre (m), orientation (nine row-major
    # floats), centre of mass (m), world
    pf: tuple[float, float, float] = (0.0, 0.0, 0.0)
    Rf: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    pcf: tuple[float, float, float] = (0.0, 0.0, 0.0)
    slip: float = 0.0
    tilt: float = 0.0
    spill_count: int = 0
    first_spill_t: float | None = None

    def refresh_pose(self) -> None:
        self.pf, self.Rf, self.pcf = self.body.pose()

    @property
    def p(self) -> np.ndarray:
        """Base centre, world, m."""
        return np.array(self.pf)

    @property
    def rotation(self) -> np.ndarray:
        """Orientation in the world (3x3)."""
        return bullet.rotation_of_rows(self.Rf)


class Twin:
    """A simulated robot with its payload (cups of water, a bottle, a stack) on its tray.

    Args:
        robot: the robot's kinematics (its URDF is what pybullet loads).
        payload: the objects on the tray (a :class:`CupConfig` is the one-cup payload,
            ``Payload.from_cup``); checked against this robot's tray (``Payload.check``).
        config: simulation settings; default :class:`TwinConfig`.

    After construction the robot stands at the origin in its home posture with the payload on
    the tray; call :meth:`reset` to start elsewhere.

    Raises:
        ValueError: the payload is invalid or does not fit on the robot's tray.
    """

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: TwinConfig | None = None,
                 obstacles: tuple[Obstacle, ...] | list[Obstacle] = ()) -> None:
        self.robot = robot
        self.config = config or TwinConfig()
        self._tray_size = robot.config.tray.size
        self._payload = self._checked(payload)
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
        self._arm = [joints[n] for n in robot.joint_names]
        #: how the base moves (its velocity inputs: controller.base_motion)
        self._base = robot.base_motion
        self._nb = self._base.n
        #: (base inputs..., dq...) of a robot standing still
        self._at_rest = [0.0] * (self._nb + robot.n_arm)
        self._motor_forces = [_MOTOR_FORCE] * len(self._arm)
        self._tray = links[TRAY_FRAME]
        self._link_names = {i: name for name, i in links.items()}
        self._ee = links[robot.ee_frame]
        self._tray_ee = [self._tray, self._ee]  # read together (getLinkStates)
        self._setup_robot_dynamics()
        real = self.config.realism
        self._act = Actuators(self._limits(), self.config.substeps
                              if self.config.actuation == "ramp" else 1,
                              base_lag_s=real.base_lag_s, arm_lag_s=real.arm_lag_s, dt=self._dt,
                              base=self._base)
        latency = steps_of(real.command_latency_s, self._dt)
        self._cmd_delay = CommandDelay(latency) if latency > 0 else None
        self._sensors = (Sensors(real, self._dt, self._base.axes)
                         if real.noisy or steps_of(real.state_latency_s, self._dt) > 0 else None)
        # with a state latency the sensors keep every physics step's truth; without, only the
        # last one (each control tick's) is ever measured
        self._record_steps = self._sensors is not None and self._sensors.latency_steps > 0
        self._jitter = Jitter(real, self.config.substeps, self._dt)
        self._measured: RobotState | None = None
        floor_shape = c.createCollisionShape(c.GEOM_PLANE)
        self._floor = c.createMultiBody(0.0, floor_shape, -1, [0, 0, 0], [0, 0, 0, 1])
        for link in range(-1, c.getNumJoints(self._robot)):
            c.setCollisionFilterPair(self._floor, self._robot, -1, link, 0)
        self._pacer = RealtimePacer(self.config.control_dt) if self.config.paced else None
        self._items: list[_Item] = []
        self._targets: frozenset[int] = frozenset()  # robot + payload bodies (collisions)
        self._obstacles = ObstacleBodies(c, self._floor)
        try:
            self._obstacles.set(parse_obstacles(list(obstacles)), 0.0)
            self.reset((0.0, 0.0, 0.0), robot.home)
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
            max_base_alpha=cfg.max_base_alpha,
            max_dq=np.minimum(max_dq, self.robot.velocity_limits),
            max_ddq=cfg.max_joint_acc, q_lower=np.array(lower), q_upper=np.array(upper),
        )

    @property
    def limits(self) -> ActuatorLimits:
        """The velocity, acceleration and joint limits the twin enforces."""
        return self._act.limits

    @property
    def payload(self) -> Payload:
        """The payload now on the tray."""
        return self._payload

    @property
    def cup(self) -> CupConfig:
        """The payload's first object as a cup (``Payload.first_cup``)."""
        return self._payload.first_cup()

    # ------------------------------------------------------------------ robot pose in pybullet
    def _set_robot(self, pose: np.ndarray, q: list[float], u: list[float]) -> None:
        """Put the robot at ``pose``/``q`` moving with ``u = (base inputs..., dq)`` over the
        step (m, rad; m/s, rad/s)."""
        c, body = self._client, self._robot
        x, y, yaw = pose.tolist()
        v, vy, omega = self._base.to_command(u)
        dq = u[self._nb:]
        yaw_mid = yaw + 0.5 * omega * self._dt
        cm, sm = math.cos(yaw_mid), math.sin(yaw_mid)
        c.resetBasePositionAndOrientation(body, [x, y, 0.0], bullet.yaw_quat_xyzw(yaw))
        c.resetBaseVelocity(body, [v * cm - vy * sm, v * sm + vy * cm, 0.0], [0.0, 0.0, omega])
        # one call per joint, in this order: resetJointStatesMultiDof sets the same state ~6x
        # faster, but updates the links' bounding boxes in another order, which reorders the
        # broadphase's pairs and so the contact solver's rows (round-off, chaotic in a stack)
        for j, qj, dqj in zip(self._arm, q, dq, strict=True):
            c.resetJointState(body, j, qj, dqj)
        c.setJointMotorControlArray(body, self._arm, c.VELOCITY_CONTROL, targetVelocities=dq,
                                    forces=self._motor_forces)

    def _link_motion(self, link: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(p, quat_xyzw, v, omega)`` of a robot link frame, world, m and m/s."""
        s = self._client.getLinkState(self._robot, link, computeLinkVelocity=1,
                                      computeForwardKinematics=1)
        p_com, p_frame = np.asarray(s[0]), np.asarray(s[4])
        omega = np.asarray(s[7])
        v_frame = np.asarray(s[6]) + cross3(omega, p_frame - p_com)  # s[6] is at the COM
        return p_frame, np.asarray(s[5]), v_frame, omega

    # ------------------------------------------------------------------ public API
    def reset(self, base_pose, q, payload: Payload | CupConfig | None = None) -> None:
        """Stand the robot still at ``base_pose`` in posture ``q`` with the payload calm on the
        tray (settled for ``config.settle_s``).

        Args:
            base_pose: ``(x, y, yaw)`` of ``base_link`` in the world, m, m, rad.
            q: the arm joint angles, rad, root to tip (within the URDF limits).
            payload: a new payload (or cup), or ``None`` to keep the current one.

        Raises:
            ValueError: a wrong-sized, non-finite or out-of-limit value, or a payload that does
                not fit on the tray (nothing changes).
        """
        pose = finite_vector(base_pose, 3, "base_pose")
        q = finite_vector(q, self.robot.n_arm, "q")
        lim = self._act.limits
        for i in range(self.robot.n_arm):
            if not lim.q_lower[i] - 1e-9 <= q[i] <= lim.q_upper[i] + 1e-9:
                raise ValueError(
                    f"q[{i}] = {q[i]:.4f} rad is outside the joint limits "
                    f"[{lim.q_lower[i]:.4f}, {lim.q_upper[i]:.4f}]"
                )
        old_payload = self._payload
        if payload is not None:
            self._payload = self._checked(payload)
        self._pose, self._q = pose, q.tolist()  # arm angles as floats (the hot path)
        self._act.reset()
        self._t = 0.0
        self._k = 0
        self._metrics = TwinMetrics()
        self._set_robot(self._pose, self._q, self._at_rest)
        self._spawn_payload(restore=old_payload)
        for _ in range(round(self.config.settle_s / self._dt)):
            self._set_robot(self._pose, self._q, self._at_rest)
            self._apply_payload_forces()
            self._client.stepSimulation()
            for it in self._items:
                it.refresh_pose()
        self._zero_references()
        if self._cmd_delay is not None:
            self._cmd_delay.reset()
        self._jitter.reset()
        if self._sensors is not None:
            self._sensors.reset()
            self._record_truth()
            self._measured = self._sensors.measure()
        self._obstacles.move(self._t)
        self._obstacles.reset_records()
        self._obstacles.measure_clearance(self._collision_targets())
        if self._pacer is not None:
            self._pacer.reset()

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles in the world."""
        return self._obstacles.obstacles

    def set_obstacles(self, obstacles: tuple[Obstacle, ...] | list[Obstacle]) -> None:
        """Replace the obstacles (placed where they are at the current time; the records of
        obstacles that keep their name continue).

        Raises:
            ValueError: a bad obstacle (one line naming it and the field; nothing changes).
        """
        self._obstacles.replace(parse_obstacles(list(obstacles)), self._t)
        self._obstacles.measure_clearance(self._collision_targets())

    def obstacle_clearances(self) -> list[float]:
        """Each obstacle's distance to the robot and payload at the last control tick, m."""
        return self._obstacles.clearances

    def arm_payload_contacts(self) -> list[tuple[str, str]]:
        """``(object, link)`` of every payload object touching one of the robot's links other
        than the tray, now (pybullet's contact points of the last step)."""
        c = self._client
        return [(it.obj.name, self._link_names.get(pt[3], str(pt[3])))
                for it in self._items for pt in c.getContactPoints(self._robot, it.body.body)
                if pt[3] != self._tray]

    def _collision_targets(self) -> list[int]:
        """The robot and the payload bodies (what an obstacle collides with)."""
        return [self._robot] + [it.body.body for it in self._items]

    def set_payload(self, payload: Payload | CupConfig) -> None:
        """Replace the payload: new calm objects stand on the tray at their places, moving with
        it; slip, fall and spill records start afresh.

        Raises:
            ValueError: the payload is invalid or does not fit on the tray (nothing changes).
        """
        old = self._payload
        self._payload = self._checked(payload)
        self._spawn_payload(restore=old)
        self._zero_references()

    def set_cup(self, cup: CupConfig) -> None:
        """Replace the payload by the one cup ``cup`` at the tray origin (:meth:`set_payload`).

        Raises:
            ValueError: the cup does not fit on the tray (nothing changes).
        """
        self.set_payload(cup)

    def apply(self, cmd: Command) -> None:
        """Hold ``cmd`` from now on (clamped to the limits; see :class:`TwinConfig`).

        With ``config.realism.command_latency_s`` the actuators get it that much later.

        Raises:
            ValueError: a non-finite command or one without six joint rates (ignored).
        """
        if self._cmd_delay is None:
            self._act.command(cmd)
            return
        self._act.clamp(cmd)  # refuse a broken command now, as without latency
        self._cmd_delay.send(self._k, cmd)

    def step(self) -> None:
        """Advance one control period (``config.substeps`` physics steps, give or take
        ``config.realism.control_jitter_s``); paced to the wall clock when ``config.paced``."""
        for _ in range(self._jitter.next_steps()):
            self._physics_step()
        if self._sensors is not None:
            if not self._record_steps:
                self._record_truth()
            self._measured = self._sensors.measure()
        self._obstacles.measure_clearance(self._collision_targets())
        if self._pacer is not None:
            self._pacer.wait()

    def state(self) -> RobotState:
        """What the robot's sensors would report now: the exact state, or with
        ``config.realism``'s state latency, noise and odometry drift (measured once per
        control period, :class:`sims.realism.Sensors`)."""
        if self._sensors is not None:
            m = self._measured
            return RobotState(t=m.t, base_pose=m.base_pose.copy(),
                              base_twist=m.base_twist.copy(), q=m.q.copy(), dq=m.dq.copy())
        return RobotState(
            t=self._t, base_pose=self._pose.copy(), base_twist=self._act.twist.copy(),
            q=np.array(self._q), dq=self._act.dq,
        )

    def metrics(self) -> TwinMetrics:
        """Extremes since the last :meth:`reset` over the whole payload, and per object and per
        obstacle (a copy)."""
        obst = self._obstacles.metrics
        self._aggregate_spills()
        return replace(self._metrics, objects=[replace(it.metrics) for it in self._items],
                       obstacles=obst, collisions=sum(o.collisions for o in obst),
                       min_clearance_m=min((o.min_clearance_m for o in obst), default=None))

    def telemetry(self) -> TwinTelemetry:
        """A snapshot of robot, tray, payload and water now (the ``cup_*`` and water fields
        are the first object's; ``objects`` has every one)."""
        objects = [self._object_telemetry(it) for it in self._items]
        first = objects[0]
        self._aggregate_spills()
        m = self._metrics
        v, _, omega = self._base.to_command(self._act.twist)
        return TwinTelemetry(
            t=self._t, base_x=float(self._pose[0]), base_y=float(self._pose[1]),
            base_yaw=float(self._pose[2]), base_v=v,
            base_omega=omega, q=np.array(self._q), dq=self._act.dq,
            p_world_tray=np.array(self._p_tray),
            quat_world_tray_wxyz=bullet.quat_xyzw_to_wxyz(self._quat_tray_xyzw),
            tray_tilt_deg=self._tray_tilt_deg, tray_speed_mps=self._tray_speed,
            tray_acc_mps2=self._tray_acc, ee_speed_mps=self._ee_speed, ee_acc_mps2=self._ee_acc,
            p_world_cup=first.p_world.copy(), quat_world_cup_wxyz=first.quat_world_wxyz.copy(),
            p_tray_cup=first.p_tray.copy(), cup_slip_m=first.slip_m, cup_tilt_deg=first.tilt_deg,
            cup_fell=first.fell, slosh_deg=first.slosh_deg, wall_rise_m=first.wall_rise_m,
            spill_margin=first.spill_margin, spilled=m.spilled, spill_count=m.spill_count,
            first_spill_t=m.first_spill_t, water_normal_cup=first.water_normal.copy(),
            water_rise_azimuth_deg=first.rise_azimuth_deg, objects=objects,
        )

    def _object_telemetry(self, it: _Item) -> ObjectTelemetry:
        w = it.water
        (x, y, z), p_tray = it.pf, self._p_tray
        return ObjectTelemetry(
            name=it.obj.name, p_world=it.p,
            quat_world_wxyz=bullet.quat_xyzw_to_wxyz(bullet.quat_xyzw_from_rotation(it.rotation)),
            p_tray=np.array(bullet.rotate_t(self._R_tray, x - p_tray[0], y - p_tray[1],
                                            z - p_tray[2])),
            slip_m=it.slip, tilt_deg=it.tilt, fell=it.metrics.fell,
            liquid=it.obj.liquid,
            slosh_deg=w.sim.angle_deg if w else 0.0,
            wall_rise_m=w.sim.wall_rise_m if w else 0.0,
            spill_margin=w.sim.spill_margin if w else 1.0, spilled=it.metrics.spilled,
            water_normal=w.surface_normal_cup if w else _Z.copy(),
            rise_azimuth_deg=w.rise_azimuth_deg if w else 0.0,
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
    def _checked(self, payload: Payload | CupConfig) -> Payload:
        payload = as_payload(payload)
        payload.check((self._tray_size[0], self._tray_size[1]))
        return payload

    def _spawn_payload(self, restore: Payload | None = None) -> None:
        """Remove the old bodies; spawn every object at its place on the tray (stacks on top
        of their supports), moving with the tray, its water calm.

        Raises:
            ValueError: an object would stand in the robot (:meth:`_overlap`); ``restore`` (the
                payload before, where given) is spawned again first.
        """
        self._spawn_bodies()
        overlap = self._overlap()
        if overlap is not None:
            if restore is not None:
                self._payload = restore
                self._spawn_bodies()
            raise ValueError(f"payload: {overlap}")

    def _overlap(self) -> str | None:
        """The first object that stands in one of the robot's links (other than the tray) by
        more than :data:`OVERLAP_M` where it is placed, in words; None when none does (it would
        be knocked off the tray as the twin settles)."""
        c = self._client
        for it in self._items:
            for pt in c.getClosestPoints(self._robot, it.body.body, 0.0):
                if pt[3] != self._tray and pt[8] < -OVERLAP_M:
                    return (f"{it.obj.name!r} stands {-pt[8] * 1e3:.0f} mm deep in the robot's "
                            f"link {self._link_names.get(pt[3], pt[3])} where it is placed on "
                            "the tray (move it on the tray, or the tray away from the arm)")
        return None

    def _spawn_bodies(self) -> None:
        for it in self._items:
            it.body.remove()
        self._items = []
        pl = self._payload
        p_tray, quat_tray_xyzw, v_tray, omega_tray = self._link_motion(self._tray)
        R_tray = bullet.rotation_from_quat_xyzw(quat_tray_xyzw)
        friction = body_friction(pl)
        by_name = {o.name: i for i, o in enumerate(pl.objects)}
        for i, (o, base) in enumerate(zip(pl.objects, pl.placements(), strict=True)):
            params = SloshParams.from_cup(o.as_cup()) if self.config.water and o.liquid else None
            r = R_tray @ base
            body = ObjectBody(self._client, o, object_mass_properties(o, params), friction[i],
                              p_tray + r, R_tray)
            body.set_velocity(v_tray + cross3(omega_tray, r), omega_tray, R_tray)
            water = CupWater(params) if params is not None else None
            if water is not None:
                water.reset(R_tray)
            it = _Item(index=i, obj=o, body=body, support=by_name.get(o.on) if o.on else None,
                       water=water, metrics=ObjectMetrics(name=o.name),
                       water_active=water is not None)
            it.refresh_pose()
            self._items.append(it)
        self._targets = frozenset(self._collision_targets())

    def _apply_payload_forces(self) -> None:
        """Weights and water forces of every body this step (poses from the last step)."""
        for it in self._items:
            body = it.body
            body.apply_weight(it.pcf, GRAVITY)
            if it.water_active:
                w = it.water
                pivot, r0 = w.points_world(it.pf, it.Rf)
                F_pivot, F_r0 = w.forces
                body.apply_force(F_pivot, pivot)
                body.apply_force(F_r0, r0)

    def _zero_references(self) -> None:
        """Take each object's current place on its support as its slip reference; calm water."""
        self._v_tray_prev = None
        self._v_ee_prev = None
        self._update_links()
        self._tray_pose_now()
        m = self._metrics
        m.spilled, m.spill_count, m.first_spill_t = False, 0, None
        m.cup_fell, m.fell_t = False, None
        m.max_slosh_deg, m.min_spill_margin, m.max_wall_rise_m = 0.0, 1.0, 0.0
        m.max_cup_slip_m, m.max_cup_tilt_deg = 0.0, 0.0
        for it in self._items:
            it.refresh_pose()
            p_s, R_s = self._support_frame(it)
            x, y, z = it.pf
            it.ref_x, it.ref_y, _ = bullet.rotate_t(R_s, x - p_s[0], y - p_s[1], z - p_s[2])
            if it.water is not None:
                it.water.reset(it.rotation)
                it.water_active = True
            it.metrics = ObjectMetrics(name=it.obj.name)
            it.spill_count, it.first_spill_t = 0, None
        self._update_payload()

    def _support_frame(self, it: _Item) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        """Origin (m) and orientation (nine row-major floats) of the frame ``it`` stands in: the
        tray frame, or the centre of its support's top face."""
        if it.support is None:
            return self._p_tray, self._R_tray
        sup = self._items[it.support]
        (x, y, z), R, h = sup.pf, sup.Rf, sup.body.height
        return (x + R[2] * h, y + R[5] * h, z + R[8] * h), R

    def _tray_pose_now(self) -> None:
        """The tray frame's pose now (``_p_tray`` m, ``_quat_tray_xyzw``, ``_R_tray`` nine
        row-major floats), from pybullet's forward kinematics."""
        s = self._client.getLinkState(self._robot, self._tray, computeForwardKinematics=1)
        self._p_tray, self._quat_tray_xyzw = s[4], s[5]
        self._R_tray = bullet.rows_from_quat_xyzw(s[5])

    def _update_links(self) -> None:
        """Tray and end-effector motion at the start of a physics step (robot already set):
        speeds (m/s), accelerations (m/s^2, differences over the step), the tray's tilt (deg)
        and their extremes."""
        s_tray, s_ee = self._client.getLinkStates(
            self._robot, self._tray_ee, computeLinkVelocity=1, computeForwardKinematics=1)
        v_tray, v_ee = bullet.frame_velocity(s_tray), bullet.frame_velocity(s_ee)
        self._tray_tilt_deg = math.degrees(
            tilt_of_cos(bullet.rows_from_quat_xyzw(s_tray[5])[8]))
        dt = self._dt
        a, b = self._v_tray_prev, self._v_ee_prev
        self._tray_acc = (0.0 if a is None else bullet.norm3(
            v_tray[0] - a[0], v_tray[1] - a[1], v_tray[2] - a[2]) / dt)
        self._ee_acc = (0.0 if b is None else bullet.norm3(
            v_ee[0] - b[0], v_ee[1] - b[1], v_ee[2] - b[2]) / dt)
        self._v_tray_prev, self._v_ee_prev = v_tray, v_ee
        self._tray_speed = bullet.norm3(*v_tray)
        self._ee_speed = bullet.norm3(*v_ee)
        m = self._metrics
        m.max_tray_speed_mps = max(m.max_tray_speed_mps, self._tray_speed)
        m.max_tray_acc_mps2 = max(m.max_tray_acc_mps2, self._tray_acc)
        m.max_ee_speed_mps = max(m.max_ee_speed_mps, self._ee_speed)
        m.max_ee_acc_mps2 = max(m.max_ee_acc_mps2, self._ee_acc)
        m.max_tray_tilt_deg = max(m.max_tray_tilt_deg, self._tray_tilt_deg)

    def _update_payload(self) -> None:
        """Per-object slip, tilt, fall and water records from the poses of this instant (the
        tray's and every body's), and their extremes. (The payload's spill aggregates are
        gathered when read, :meth:`_aggregate_spills`; each object's place in the tray frame
        when its telemetry is.)"""
        cfg, m = self.config, self._metrics
        half_l, half_w = self._tray_size[0] / 2, self._tray_size[1] / 2
        fell_gap, fell_tilt = cfg.fell_gap_m, cfg.fell_tilt_deg
        for it in self._items:
            p_s, R_s = self._support_frame(it)
            x, y, z = it.pf
            rx, ry, rz = bullet.rotate_t(R_s, x - p_s[0], y - p_s[1], z - p_s[2])
            dx, dy = rx - it.ref_x, ry - it.ref_y
            it.slip = slip = math.sqrt(dx * dx + dy * dy)
            R = it.Rf
            cos_tilt = R[2] * R_s[2] + R[5] * R_s[5] + R[8] * R_s[8]
            it.tilt = tilt = math.degrees(math.acos(min(1.0, max(-1.0, cos_tilt))))
            om = it.metrics
            if not om.fell:
                if it.support is None:
                    off_top = abs(rx) > half_l or abs(ry) > half_w
                    support_fell = False
                else:
                    sup = self._items[it.support]
                    off_top = not _on_top(sup.obj, rx, ry)
                    support_fell = sup.metrics.fell
                if abs(rz) > fell_gap or off_top or support_fell or tilt > fell_tilt:
                    om.fell = True
                    if not m.cup_fell:
                        m.cup_fell, m.fell_t = True, self._t
                    self._pour_out(it)
            if slip > om.max_slip_m:
                om.max_slip_m = slip
            if tilt > om.max_tilt_deg:
                om.max_tilt_deg = tilt
            if slip > m.max_cup_slip_m:
                m.max_cup_slip_m = slip
            if tilt > m.max_cup_tilt_deg:
                m.max_cup_tilt_deg = tilt
            w = it.water
            if w is not None and it.water_active:
                sim = w.sim
                angle, margin = sim.angle_deg, sim.spill_margin
                om.max_slosh_deg = max(om.max_slosh_deg, angle)
                om.min_spill_margin = min(om.min_spill_margin, margin)
                m.max_slosh_deg = max(m.max_slosh_deg, angle)
                m.min_spill_margin = min(m.min_spill_margin, margin)
                m.max_wall_rise_m = max(m.max_wall_rise_m, sim.wall_rise_m)
                if sim.spilled:
                    om.spilled = True
                    it.spill_count = sim.spill_count
                    it.first_spill_t = w.first_spill_t

    def _aggregate_spills(self) -> None:
        """The payload's spill record (``spilled``, ``spill_count``, ``first_spill_t``) from its
        objects' (a function of their records alone, so gathered when read)."""
        m = self._metrics
        m.spilled = any(it.metrics.spilled for it in self._items)
        m.spill_count = sum(it.spill_count for it in self._items)
        times = [it.first_spill_t for it in self._items if it.first_spill_t is not None]
        m.first_spill_t = min(times) if times else None

    def _pour_out(self, it: _Item) -> None:
        """Object ``it`` fell (or its water model broke down): a container of water counts as
        spilled from now on; its slosh model stops, its last state stays in the telemetry."""
        if it.obj.liquid and not it.metrics.spilled:
            it.metrics.spilled = True
            it.spill_count += 1
            it.first_spill_t = self._t
        if it.obj.liquid:  # poured out: no margin left
            it.metrics.min_spill_margin = min(it.metrics.min_spill_margin, 0.0)
            self._metrics.min_spill_margin = min(self._metrics.min_spill_margin, 0.0)
        it.water_active = False

    def _record_truth(self) -> None:
        self._sensors.record(self._t, self._pose, self._act.twist, np.array(self._q),
                             self._act.dq)

    def _physics_step(self) -> None:
        dt = self._dt
        if self._cmd_delay is not None:
            for cmd in self._cmd_delay.due(self._k):
                self._act.command(cmd)
        u = self._act.advance(dt, self._q)
        self._set_robot(self._pose, self._q, u)
        self._update_links()
        self._apply_payload_forces()
        self._obstacles.move(self._t)
        self._client.stepSimulation()
        self._obstacles.detect_contacts(self._targets, self._t + dt)
        self._pose = self._base.integrate(self._pose, u, dt)
        self._q = [qj + dqj * dt for qj, dqj in zip(self._q, u[self._nb:], strict=True)]
        self._k += 1
        self._t = self._k * dt
        # tray pose at the end of the step (pybullet moved the robot along with the payload; it
        # is within ~1e-6 m of the exact pose set at the next step), for the payload metrics
        self._tray_pose_now()
        water_step = self._k % self.config.water_every == 0
        for it in self._items:
            it.refresh_pose()
            if it.water_active and water_step:
                v, omega = it.body.velocity(it.Rf)
                try:
                    it.water.update(self._t, dt * self.config.water_every, it.rotation, v, omega)
                except ValueError:  # the pendulum left its chart (a violent impact)
                    self._pour_out(it)
        self._update_payload()
        if self._record_steps:
            self._record_truth()


#: How deep an object may stand in a robot link at its place on the tray, m (less is a touch).
OVERLAP_M = 1e-3


def _on_top(support: PayloadObject, x: float, y: float) -> bool:
    """Whether the point ``(x, y)`` (m, the support's top-face frame) lies on its top face."""
    if support.shape == "cylinder":
        return x * x + y * y <= support.radius * support.radius
    hx, hy = support.half_extents
    return abs(x) <= hx and abs(y) <= hy
