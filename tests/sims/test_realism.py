"""The twin's real-robot effects (sims.realism): lag, latency, noise, drift, jitter; each off by
default, each seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command
from sloshless.controller.kinematics import default_model
from sloshless.sims.config import TwinConfig
from sloshless.sims.realism import RealismConfig
from sloshless.sims.scenario import ScenarioError, parse_scenario
from sloshless.sims.twin import Twin

DQ = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def robot():
    return default_model()


def twin_with(robot, **realism) -> Twin:
    return Twin(robot, CupConfig(), TwinConfig(realism=RealismConfig(**realism), water=False))


def drive(twin: Twin, cmd: Command, ticks: int) -> list:
    states = []
    for _ in range(ticks):
        twin.apply(cmd)
        twin.step()
        states.append(twin.state())
    return states


def test_everything_is_off_by_default() -> None:
    cfg = TwinConfig()
    assert not cfg.realism.active and not cfg.realism.noisy
    assert RealismConfig(seed=7).active is False
    assert RealismConfig(command_latency_s=0.01).active


def test_command_latency_holds_the_command_back(robot) -> None:
    cmd = Command(0.5, 0.0, DQ)
    with twin_with(robot) as exact, twin_with(robot, command_latency_s=0.03) as late:
        first = drive(exact, cmd, 1)[0]
        assert first.base_twist[0] > 0 and first.dq[0] > 0
        held = drive(late, cmd, 3)  # 30 ms: nothing has arrived yet
        assert all(s.base_twist[0] == 0.0 and s.dq[0] == 0.0 for s in held)
        after = drive(late, cmd, 1)[0]
        assert after.base_twist[0] == pytest.approx(first.base_twist[0])
        assert after.dq[0] == pytest.approx(first.dq[0])


def test_a_broken_command_is_refused_at_once_with_latency(robot) -> None:
    with twin_with(robot, command_latency_s=0.02) as twin:
        with pytest.raises(ValueError, match="finite"):
            twin.apply(Command(math.nan, 0.0, np.zeros(6)))


def test_state_latency_reports_the_past_stamped_with_its_time(robot) -> None:
    with twin_with(robot) as exact, twin_with(robot, state_latency_s=0.02) as late:
        cmd = Command(0.4, 0.2, DQ)
        truth = [exact.state()] + drive(exact, cmd, 6)
        seen = [late.state()] + drive(late, cmd, 6)
        for k in range(2, 7):
            assert seen[k].t == pytest.approx(truth[k - 2].t)
            np.testing.assert_allclose(seen[k].q, truth[k - 2].q)
            np.testing.assert_allclose(seen[k].base_pose, truth[k - 2].base_pose)
        assert late.t == pytest.approx(0.06)  # the twin itself is not late


def test_first_order_lag_on_arm_and_base(robot) -> None:
    tau = 0.05
    cmd = Command(0.5, 0.0, DQ)
    with twin_with(robot) as exact, twin_with(robot, arm_lag_s=tau, base_lag_s=tau) as lag:
        fast = drive(exact, cmd, 5)[-1]
        slow = drive(lag, cmd, 5)  # 50 ms = one time constant
        assert fast.dq[0] == pytest.approx(0.3) and fast.base_twist[0] == pytest.approx(0.5)
        # a ramped step through the lag: between a pure step's 63 % and the ramp's delayed 53 %
        assert 0.5 * 0.3 < slow[-1].dq[0] < 0.64 * 0.3
        assert 0.5 * 0.5 < slow[-1].base_twist[0] < 0.64 * 0.5
        rates = [s.dq[0] for s in slow]
        assert all(b > a for a, b in zip(rates, rates[1:], strict=False))  # no overshoot
        later = drive(lag, cmd, 45)[-1]  # 10 time constants
        assert later.dq[0] == pytest.approx(0.3, rel=1e-3)


@pytest.mark.slow
def test_sensor_noise_has_its_spread_and_is_seeded(robot) -> None:
    sig = dict(joint_noise_rad=0.002, odom_pos_noise_m=0.01, odom_yaw_noise_rad=0.005,
               odom_v_noise_mps=0.02, joint_rate_noise_radps=0.01)
    still = Command.zero()
    with twin_with(robot, seed=3, **sig) as a, twin_with(robot, seed=3, **sig) as b, \
            twin_with(robot, seed=4, **sig) as c, twin_with(robot) as exact:
        sa, sb, sc = drive(a, still, 200), drive(b, still, 200), drive(c, still, 200)
        q0, pose0 = exact.state().q, exact.state().base_pose
        err_q = np.array([s.q - q0 for s in sa])
        err_pose = np.array([s.base_pose - pose0 for s in sa])
        assert np.std(err_q) == pytest.approx(0.002, rel=0.15)
        assert np.std(err_pose[:, :2]) == pytest.approx(0.01, rel=0.15)
        assert np.std(err_pose[:, 2]) == pytest.approx(0.005, rel=0.15)
        assert np.std([s.base_twist[0] for s in sa]) == pytest.approx(0.02, rel=0.15)
        assert all(np.array_equal(x.q, y.q) for x, y in zip(sa, sb, strict=True))
        assert not np.array_equal(sa[-1].q, sc[-1].q)
        a.reset((0.0, 0.0, 0.0), a.state().q * 0 + exact.state().q)
        again = drive(a, still, 200)  # a reset replays the same sequence
        assert all(np.array_equal(x.q, y.q) for x, y in zip(sa, again, strict=True))
        assert np.array_equal(a.telemetry().q, exact.telemetry().q)  # the truth is exact


@pytest.mark.parametrize("name", ["jackal-gen3", "ridgeback-ur5e"])
def test_sensor_noise_is_sized_by_the_robot(name: str) -> None:
    """The Gen3's seven joints, the omni base's three velocity inputs (vx, vy: the speed noise;
    omega: the yaw-rate noise)."""
    from tests.robots import shipped_robot

    other = shipped_robot(name)
    sig = dict(joint_noise_rad=0.002, odom_v_noise_mps=0.02, odom_omega_noise_radps=0.001)
    with Twin(other, CupConfig(), TwinConfig(realism=RealismConfig(seed=1, **sig),
                                             water=False)) as twin:
        states = drive(twin, Command.zero(other.n_arm), 200)
        q = np.array([s.q for s in states])
        twist = np.array([s.base_twist for s in states])
    assert q.shape[1] == other.n_arm and np.std(q - q.mean(axis=0)) == pytest.approx(0.002,
                                                                                   rel=0.15)
    assert twist.shape[1] == other.n_base_inputs
    assert np.std(twist[:, :-1]) == pytest.approx(0.02, rel=0.15)
    assert np.std(twist[:, -1]) == pytest.approx(0.001, rel=0.2)


def test_odometry_drifts_with_distance_only(robot) -> None:
    with twin_with(robot, odom_drift_m_per_sqrt_m=0.02, odom_yaw_drift_rad_per_sqrt_m=0.01,
                   seed=1) as twin:
        drive(twin, Command.zero(), 50)
        np.testing.assert_array_equal(twin._sensors.odom_drift, np.zeros(3))
        drive(twin, Command(1.0, 0.0, np.zeros(6)), 150)
        drift = twin._sensors.odom_drift
        tel = twin.telemetry()
        err = twin.state().base_pose - np.array([tel.base_x, tel.base_y, tel.base_yaw])
        np.testing.assert_allclose(err, drift, atol=1e-12)
        assert np.all(drift != 0.0) and np.all(np.abs(drift[:2]) < 0.02 * 1.5 * 5)


@pytest.mark.slow
def test_odometry_drift_spread_over_seeds(robot) -> None:
    ends = []
    for seed in range(12):
        with twin_with(robot, odom_drift_m_per_sqrt_m=0.05, seed=seed) as twin:
            drive(twin, Command(1.0, 0.0, np.zeros(6)), 120)  # about 1 m
            ends.append(twin._sensors.odom_drift[:2])
            travelled = twin.telemetry().base_x
    rms = float(np.sqrt(np.mean(np.square(ends))))
    assert rms == pytest.approx(0.05 * math.sqrt(travelled), rel=0.4)


def test_control_rate_jitter(robot) -> None:
    with twin_with(robot, control_jitter_s=0.002, seed=5) as twin, \
            twin_with(robot, control_jitter_s=0.002, seed=5) as same:
        times, times2 = [twin.t], [same.t]
        for _ in range(300):
            twin.step()
            same.step()
            times.append(twin.t)
            times2.append(same.t)
        periods = np.diff(times)
        assert times == times2
        assert np.all(np.abs(periods - 0.01) <= 0.006 + 1e-9)
        assert np.allclose(np.round(periods / 0.001), periods / 0.001)  # whole physics steps
        assert np.std(periods) == pytest.approx(0.002, rel=0.25)
        assert np.mean(periods) == pytest.approx(0.01, abs=5e-4)


def test_a_scenario_turns_them_on_and_bad_values_name_the_field() -> None:
    base = {"name": "t", "goals": [{"position": [1.0, 0.0, 0.7]}], "duration": 5.0}
    sc = parse_scenario({**base, "twin": {"realism": {"command_latency_s": 0.02, "seed": 2}}})
    assert sc.twin.realism.command_latency_s == 0.02
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({**base, "twin": {"realism": {"command_latency_s": -1}}})
    assert "twin.realism.command_latency_s" in str(exc.value)
    assert "\n" not in str(exc.value)
    with pytest.raises(ScenarioError, match="twin.realism.lag: unknown field"):
        parse_scenario({**base, "twin": {"realism": {"lag": 0.1}}})


def test_the_runner_loop_sees_the_late_noisy_state(robot) -> None:
    from sloshless.sims.runner import run_scenario

    sc = parse_scenario({
        "name": "late", "controller": "baseline", "duration": 0.3,
        "goals": [{"position": [1.0, 0.0, 0.7]}],
        "twin": {"realism": {"state_latency_s": 0.03, "joint_noise_rad": 0.001, "seed": 9}}})
    seen = []

    def hook(obs, controller, twin) -> None:
        seen.append((obs.t, twin.t, twin.state().q - twin.telemetry().q))

    run_scenario(sc, robot=robot, hooks=[hook])
    assert len(seen) == 30
    assert all(t_twin - t_obs == pytest.approx(0.03) for t_obs, t_twin, _ in seen[3:])
    assert np.std([e for *_, e in seen[3:]]) > 0.0005
