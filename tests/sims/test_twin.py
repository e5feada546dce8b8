"""The pybullet twin: robot motion, the free cup on the tray, and the water."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command
from sloshless.controller.kinematics import TRAY_FRAME, default_model, integrate_unicycle
from sloshless.sims.config import TwinConfig
from sloshless.sims.pacing import RealtimePacer
from sloshless.sims.twin import Twin

HOME = np.array(kin.HOME_Q)


@pytest.fixture(scope="module")
def robot():
    return default_model()


def run(twin: Twin, cmd: Command | None, steps: int) -> None:
    for _ in range(steps):
        if cmd is not None:
            twin.apply(cmd)
        twin.step()


def accelerate(twin: Twin, acc: float, steps: int, v_max: float = 2.0) -> None:
    """Base forward acceleration ``acc`` (m/s^2) as a ramp of commands, one per control step."""
    dt = twin.config.control_dt
    for k in range(steps):
        twin.apply(Command(min(acc * dt * (k + 1), v_max), 0.0, np.zeros(6)))
        twin.step()


# ---------------------------------------------------------------------------- the cup
def test_cup_stays_put_at_rest(robot) -> None:
    with Twin(robot, CupConfig()) as twin:
        start = twin.telemetry()
        assert start.p_tray_cup == pytest.approx([0, 0, 0], abs=1e-4)  # on the tray centre
        run(twin, Command.zero(), 200)  # 2 s
        tel = twin.telemetry()
        m = twin.metrics()
    assert tel.t == pytest.approx(2.0)
    assert m.max_cup_slip_m < 1e-4  # no drift over 2 s
    assert m.max_cup_tilt_deg < 0.05
    assert not tel.cup_fell and not tel.spilled
    assert np.linalg.norm(tel.p_world_cup - start.p_world_cup) < 1e-4


def test_cup_does_not_creep_while_the_base_turns(robot) -> None:
    """Steady rotation (centripetal 0.57 m/s^2, far below mu g): no slip. Bullet's contact
    friction creeps here by ~0.3 mm/s unless friction anchors are on."""
    with Twin(robot, CupConfig()) as twin:
        for k in range(100):  # spin up gently over 1 s
            twin.apply(Command(0.0, (k + 1) / 100, np.zeros(6)))
            twin.step()
        run(twin, None, 200)
        assert twin.state().base_twist[1] == pytest.approx(1.0)
        assert twin.metrics().max_cup_slip_m < 1e-4


def test_effective_friction_is_the_product_of_cup_and_tray(robot) -> None:
    """mu = cup.friction * tray_friction: a cup with mu = 0.3 holds at 2 m/s^2 (< mu g = 2.9)
    and slides at 4 m/s^2 (rigid water, so that only friction decides)."""
    slips = {}
    for acc in (2.0, 4.0):
        cfg = TwinConfig(water=False, tray_friction=1.0)
        with Twin(robot, CupConfig(friction=0.3), cfg) as twin:
            accelerate(twin, acc, 40)
            slips[acc] = twin.metrics().max_cup_slip_m
    assert slips[2.0] < 1e-4
    assert slips[4.0] > 0.02
    # the same contact through the tray's coefficient instead of the cup's
    cfg = TwinConfig(water=False, tray_friction=0.6)
    with Twin(robot, CupConfig(friction=0.5), cfg) as twin:
        accelerate(twin, 4.0, 40)
        assert twin.metrics().max_cup_slip_m > 0.02


def test_cup_slides_on_a_slippery_tray_under_hard_acceleration(robot) -> None:
    with Twin(robot, CupConfig(friction=0.1)) as twin:
        accelerate(twin, 5.0, 30)  # 5 m/s^2 for 0.3 s, then 1.5 m/s cruise
        run(twin, None, 20)
        tel = twin.telemetry()
    assert tel.cup_slip_m > 0.05
    assert tel.p_tray_cup[0] < -0.05  # left behind: towards the back of the tray
    assert tel.cup_tilt_deg < 5.0  # slid, did not tip


def test_cup_tips_when_the_tray_tilts_past_its_tipping_angle(robot) -> None:
    """A tall, grippy cup (tipping angle atan(r / h_com) = 27.7 deg, sliding angle atan(1.5) =
    56 deg): it stays on a tray rolled to 18 deg and topples off one rolled to 40 deg."""
    tall = CupConfig(radius=0.03, height=0.15, fill_height=0.03, mass=0.2, friction=1.5)
    assert math.degrees(math.atan(tall.radius / tall.com_height)) == pytest.approx(27.7, abs=0.1)
    roll = np.array([0, 0, 0, 0, 0, 0.8])  # joint 6 rolls the tray about the hand's axis
    outcome = {}
    for target in (18.0, 40.0):
        with Twin(robot, tall) as twin:
            for _ in range(200):
                tilted = twin.telemetry().tray_tilt_deg >= target
                twin.apply(Command(0.0, 0.0, np.zeros(6) if tilted else roll))
                twin.step()
            outcome[target] = (twin.telemetry(), twin.metrics())
    tel, m = outcome[18.0]
    assert tel.tray_tilt_deg == pytest.approx(18.0, abs=1.0)
    assert not m.cup_fell and m.max_cup_tilt_deg < 3.0  # it rocks ~1 deg as the roll stops
    assert tel.cup_tilt_deg < 0.1
    tel, m = outcome[40.0]
    assert tel.tray_tilt_deg == pytest.approx(40.0, abs=1.0)
    assert m.cup_fell and m.max_cup_tilt_deg > 30.0
    assert m.spilled  # a fallen cup loses its water


def test_cup_is_respawned_by_set_cup(robot) -> None:
    with Twin(robot, CupConfig()) as twin:
        with pytest.raises(ValueError, match=r"\(cup\): position: off the tray"):
            twin.set_cup(CupConfig(radius=0.15))  # wider than the 0.22 m tray
        assert twin.cup.radius == 0.035
        accelerate(twin, 1.0, 20)
        twin.set_cup(CupConfig(radius=0.04, height=0.12, fill_height=0.05, friction=0.8))
        assert twin.cup.radius == 0.04
        tel = twin.telemetry()
        assert tel.cup_slip_m == 0.0 and tel.p_tray_cup == pytest.approx([0, 0, 0], abs=1e-3)
        run(twin, None, 30)  # cruising at constant speed: it rides along
        assert twin.telemetry().cup_slip_m < 1e-3


# ---------------------------------------------------------------------------- the robot
def test_base_is_nonholonomic_and_follows_the_unicycle(robot) -> None:
    yaw0 = 0.7
    with Twin(robot, CupConfig(), TwinConfig(actuation="hold")) as twin:
        twin.reset((1.0, -2.0, yaw0), HOME)
        run(twin, Command(0.5, 0.0, np.zeros(6)), 100)
        s = twin.state()
        d = s.base_pose[:2] - np.array([1.0, -2.0])
        heading = np.array([math.cos(yaw0), math.sin(yaw0)])
        # 1 s at 0.5 m/s, less what reaching 0.5 m/s at 20 m/s^2 costs
        assert float(np.dot(d, heading)) == pytest.approx(0.5 - 0.5**2 / (2 * 20.0), abs=1e-9)
        assert abs(float(heading[0] * d[1] - heading[1] * d[0])) < 1e-9  # no sideways motion
        assert s.base_pose[2] == pytest.approx(yaw0)
        # an arc: with v and omega held, base_link stays on the circle of radius v / omega
        run(twin, Command(0.4, 1.0, np.zeros(6)), 5)  # past the acceleration transient
        x, y, yaw = twin.state().base_pose
        r = 0.4 / 1.0
        centre = np.array([x - r * math.sin(yaw), y + r * math.cos(yaw)])
        run(twin, None, 95)
        x2, y2, yaw2 = twin.state().base_pose
        assert math.hypot(x2 - centre[0], y2 - centre[1]) == pytest.approx(r, abs=1e-9)
        assert yaw2 - yaw == pytest.approx(1.0 * 0.95, abs=1e-9)
        assert integrate_unicycle((x, y, yaw), 0.4, 1.0, 0.95) == pytest.approx([x2, y2, yaw2])
        # turning on the spot does not move base_link
        run(twin, Command(0.0, -1.5, np.zeros(6)), 12)  # past the 25 rad/s^2 transient
        start = twin.state().base_pose.copy()
        run(twin, None, 45)
        assert twin.state().base_pose[:2] == pytest.approx(start[:2], abs=1e-9)
        assert twin.state().base_pose[2] - start[2] == pytest.approx(-1.5 * 0.45, abs=1e-9)


def test_base_commands_are_clamped_and_acceleration_limited(robot) -> None:
    cfg = TwinConfig(actuation="hold", max_v=2.0, max_omega=4.0, max_base_acc=20.0)
    with Twin(robot, CupConfig(), cfg) as twin:
        twin.apply(Command(5.0, -9.0, np.zeros(6)))
        twin.step()
        v, omega = twin.state().base_twist
        assert v == pytest.approx(0.2)  # 20 m/s^2 for 10 ms
        assert omega == pytest.approx(-0.25)  # 25 rad/s^2 for 10 ms
        run(twin, None, 30)
        assert twin.state().base_twist == pytest.approx([2.0, -4.0])


def test_arm_follows_joint_rates_and_clamps_them(robot) -> None:
    dq = np.array([0.1, -0.2, 0.3, 0.1, 0.2, -0.1])
    with Twin(robot, CupConfig()) as twin:
        run(twin, Command(0.0, 0.0, dq), 100)  # 1 s; the ramp costs half a control period
        s = twin.state()
        assert s.dq == pytest.approx(dq)
        assert s.q - HOME == pytest.approx(dq * (1.0 - 0.005), abs=1e-9)
        fast = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        run(twin, Command(0.0, 0.0, fast), 2)
        limit = kin.VELOCITY_LIMITS[0]
        assert twin.state().dq == pytest.approx(fast * limit / 5.0)  # scaled jointly
    assert limit == pytest.approx(math.radians(36))


def test_joint_position_limits_hold(robot) -> None:
    with Twin(robot, CupConfig()) as twin:
        lim = twin.limits
        q = HOME.copy()
        q[1] = lim.q_upper[1] - 0.01
        twin.reset((0, 0, 0), q)
        run(twin, Command(0.0, 0.0, np.array([0, 0.6, 0, 0, 0, 0])), 20)
        assert twin.state().q[1] == pytest.approx(lim.q_upper[1])
        with pytest.raises(ValueError, match=r"q\[2\]"):
            bad = HOME.copy()
            bad[2] = 0.0
            twin.reset((0, 0, 0), bad)
        with pytest.raises(ValueError, match="base_pose"):
            twin.reset((0, 0), HOME)
        with pytest.raises(ValueError, match="finite"):
            twin.apply(Command(float("nan"), 0.0, np.zeros(6)))
        assert twin.state().q[1] == pytest.approx(lim.q_upper[1])  # nothing changed


def test_tray_motion_in_pybullet_matches_the_kinematics(robot) -> None:
    """The tray pybullet moves (and whose velocity the cup's contact sees) is the pinocchio tray
    of the commanded whole-body velocity."""
    u = np.array([0.3, 0.5, 0.1, -0.2, 0.15, 0.2, -0.3, 0.25])
    with Twin(robot, CupConfig(), TwinConfig(actuation="hold", max_base_acc=1e3,
                                             max_base_alpha=1e3)) as twin:
        twin.reset((0.2, 0.1, 0.3), HOME)
        run(twin, Command(u[0], u[1], u[2:]), 30)
        s = twin.state()
        tel = twin.telemetry()
        p, R = robot.frame_pose(s.base_pose, s.q, TRAY_FRAME)
        assert tel.p_world_tray == pytest.approx(p, abs=1e-5)
        J = robot.whole_body_jacobian(s.base_pose, s.q, TRAY_FRAME)
        assert tel.tray_speed_mps == pytest.approx(float(np.linalg.norm(J[:3] @ u)), rel=2e-3)


# ---------------------------------------------------------------------------- the water
def test_water_is_calm_at_rest_and_sloshes_under_acceleration(robot) -> None:
    with Twin(robot, CupConfig()) as twin:
        run(twin, Command.zero(), 100)
        calm = twin.telemetry()
        assert calm.slosh_deg < 0.05
        assert calm.spill_margin > 0.999
        assert calm.water_normal_cup == pytest.approx([0, 0, 1], abs=1e-3)
        accelerate(twin, 2.0, 25)  # 2 m/s^2: quasi-static tilt atan(2 / 9.81) = 11.5 deg
        tel = twin.telemetry()
        m = twin.metrics()
    assert m.max_slosh_deg > 8.0
    assert 0.0 < m.min_spill_margin < 0.95
    assert not m.spilled
    # accelerating forwards (+x), the water piles up at the back wall (-x in the cup frame)
    assert abs(tel.water_rise_azimuth_deg) > 150.0


def test_physics_and_water_rates_are_converged(robot) -> None:
    """The defaults (1 kHz physics, 500 Hz water) agree with 2 kHz / 2 kHz on a hard start."""
    peaks = []
    for cfg in (TwinConfig(), TwinConfig(physics_hz=2000, water_hz=2000)):
        with Twin(robot, CupConfig(), cfg) as twin:
            accelerate(twin, 3.0, 30)
            run(twin, None, 30)
            peaks.append(twin.metrics().max_slosh_deg)
    assert peaks[0] > 10.0
    assert peaks[0] == pytest.approx(peaks[1], rel=0.02)


def test_spill_is_reported_with_its_first_time(robot) -> None:
    with Twin(robot, CupConfig(fill_height=0.09, friction=1.5)) as twin:  # 1 cm freeboard
        accelerate(twin, 6.0, 25)
        run(twin, Command.zero(), 30)  # and stop hard
        m = twin.metrics()
    assert m.spilled and m.spill_count >= 1
    assert 0.0 < m.first_spill_t <= twin.t
    assert m.min_spill_margin <= 0.0


# ---------------------------------------------------------------------------- pacing
def test_pacer_sleeps_to_the_wall_clock_without_accumulating_lag() -> None:
    now = [0.0]
    slept: list[float] = []

    def sleep(dt: float) -> None:
        slept.append(dt)
        now[0] += dt

    pacer = RealtimePacer(0.01, clock=lambda: now[0], sleep=sleep)
    pacer.wait()
    now[0] += 0.004  # a 4 ms step
    pacer.wait()
    assert slept == pytest.approx([0.01, 0.006])
    now[0] += 0.5  # a long stall: no burst of catch-up ticks afterwards
    assert pacer.wait() == 0.0
    now[0] += 0.002
    assert pacer.wait() == pytest.approx(0.008)
    assert pacer.overruns == 1
