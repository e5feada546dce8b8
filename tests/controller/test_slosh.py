"""The slosh pendulum: parameters, linear behaviour, large-angle mechanics, CasADi == numpy."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.slosh import (
    XI11,
    SloshDivergedError,
    SloshParams,
    SloshSimulator,
    _rhs_scalar,
    bob_position,
    reaction_force,
    rod_direction,
    slosh_angle,
    slosh_rhs,
    spill_margin,
    spill_margin_sq,
    viscous_damping_ratio,
    wall_rise,
)

G = np.array([0.0, 0.0, GRAVITY])
Z3 = np.zeros(3)


def _params(zeta: float | None = None, **cup) -> SloshParams:
    return SloshParams.from_cup(CupConfig(**cup), damping_ratio=zeta)


def _run(sim: SloshSimulator, seconds: float, f, dt: float = 1e-3) -> np.ndarray:
    angles = []
    for _ in range(round(seconds / dt)):
        sim.step(dt, f)
        angles.append(sim.angle_deg)
    return np.array(angles)


@pytest.mark.parametrize(("radius", "fill"), [(0.035, 0.07), (0.05, 0.02), (0.03, 0.09)])
def test_parameters_follow_the_formulas(radius: float, fill: float) -> None:
    cup = CupConfig(radius=radius, fill_height=fill, height=0.1)
    p = SloshParams.from_cup(cup)
    omega2 = GRAVITY * XI11 / radius * math.tanh(XI11 * fill / radius)
    assert p.omega_n == pytest.approx(math.sqrt(omega2), rel=1e-12)
    assert p.frequency_hz == pytest.approx(math.sqrt(omega2) / (2 * math.pi), rel=1e-12)
    assert p.length == pytest.approx(GRAVITY / omega2, rel=1e-12)
    lam = XI11 * fill / radius
    m1 = cup.water_mass * 2 * radius / (XI11 * fill * (XI11**2 - 1)) * math.tanh(lam)
    assert p.slosh_mass == pytest.approx(m1, rel=1e-12)
    assert p.slosh_mass + p.rigid_mass == pytest.approx(cup.water_mass)
    # Rigid water and calm bob together have the water's centre at half the fill height.
    com = (p.rigid_mass * p.rigid_com_height + p.slosh_mass * p.bob_rest_height) / cup.water_mass
    assert com == pytest.approx(fill / 2)
    assert 0.0 < p.bob_rest_height < fill
    assert p.freeboard == pytest.approx(0.1 - fill)
    assert 0.003 < p.damping_ratio < 0.012  # the viscous estimate for cups of a few cm


def test_default_cup_numbers() -> None:
    p = _params()
    assert p.frequency_hz == pytest.approx(3.613, abs=1e-3)
    assert p.damping_ratio == pytest.approx(viscous_damping_ratio(0.035, 0.07))
    assert _params(zeta=0.03).damping_ratio == 0.03
    assert SloshParams.from_cup(CupConfig(damping_ratio=0.02)).damping_ratio == 0.02


def test_empty_cup_is_refused() -> None:
    with pytest.raises(ValueError, match="fill_height"):
        SloshParams.from_cup(CupConfig(fill_height=0.0))


def test_deep_narrow_cup_takes_the_deep_water_limits() -> None:
    """xi11 h / R of ~180 (the narrowest, deepest cup CupConfig allows): tanh = 1, and the
    overflow-free forms of the parameters equal the textbook ones."""
    cup = CupConfig(radius=0.005, height=0.5, fill_height=0.49)
    p = SloshParams.from_cup(cup)
    lam = XI11 * 0.49 / 0.005
    assert p.omega_n == pytest.approx(math.sqrt(GRAVITY * XI11 / 0.005), rel=1e-12)  # tanh = 1
    assert p.bob_rest_height == pytest.approx(0.49 * (1 - 1 / lam), rel=1e-12)
    assert p.damping_ratio == pytest.approx(0.79 * math.sqrt(1e-6) * 0.005**-0.75 * GRAVITY**-0.25)
    # the stable forms agree with the textbook ones where those do not overflow
    lam = XI11 * 0.02 / 0.05
    h1 = 0.02 * (1 - (math.cosh(lam) - 1) / (lam * math.sinh(lam)))
    assert _params(radius=0.05, fill_height=0.02).bob_rest_height == pytest.approx(h1, rel=1e-12)
    zeta = 0.79 * math.sqrt(1e-6) * 0.05**-0.75 * GRAVITY**-0.25 * (
        1 + 0.318 / math.sinh(lam) * (1 + (1 - 0.02 / 0.05) / math.cosh(lam)))
    assert viscous_damping_ratio(0.05, 0.02) == pytest.approx(zeta, rel=1e-12)


def test_too_shallow_water_and_too_small_cups_are_refused_clearly() -> None:
    with pytest.raises(ValueError, match="fill_height: .*too shallow.*damping_ratio"):
        SloshParams.from_cup(CupConfig(radius=0.2, fill_height=1e-5))
    assert SloshParams.from_cup(CupConfig(radius=0.2, fill_height=1e-5),
                                damping_ratio=0.05).damping_ratio == 0.05
    with pytest.raises(ValueError, match="radius"):
        CupConfig(radius=0.001)


def test_free_response_oscillates_at_the_natural_frequency() -> None:
    p = _params(zeta=0.0)
    sim = SloshSimulator(p, x0=np.array([math.radians(1.0), 0.0, 0.0, 0.0]))
    dt = 1e-3
    a = []
    for _ in range(3000):
        sim.step(dt, G)
        a.append(sim.x[0])
    a = np.array(a)
    t = dt * np.arange(1, a.size + 1)
    i = np.nonzero(np.sign(a[:-1]) != np.sign(a[1:]))[0]
    t0 = t[i] - a[i] * (t[i + 1] - t[i]) / (a[i + 1] - a[i])  # interpolated zero crossings
    period = 2 * np.mean(np.diff(t0))
    assert 1 / period == pytest.approx(p.frequency_hz, rel=2e-3)
    assert np.max(np.abs(a)) == pytest.approx(math.radians(1.0), rel=1e-3)  # undamped: no decay


def test_damped_free_response_decays_at_the_damping_ratio() -> None:
    zeta = 0.05
    sim = SloshSimulator(_params(zeta=zeta), x0=np.array([math.radians(2.0), 0.0, 0.0, 0.0]))
    a = []
    for _ in range(1500):
        sim.step(1e-3, G)
        a.append(sim.x[0])
    a = np.array(a)
    peaks = a[1:-1][(a[1:-1] > a[:-2]) & (a[1:-1] > a[2:])]
    log_dec = np.mean(np.log(peaks[:-1] / peaks[1:]))
    assert log_dec == pytest.approx(2 * math.pi * zeta / math.sqrt(1 - zeta**2), rel=2e-2)


@pytest.mark.parametrize("accel", [1.0, 3.0])
def test_slow_ramp_settles_at_the_effective_gravity_angle(accel: float) -> None:
    sim = SloshSimulator(_params(zeta=0.02))
    dt = 2e-3
    for k in range(2500):  # 5 s ramp, 18 natural periods
        sim.step(dt, [accel * (k + 1) / 2500, 0.0, GRAVITY])
    _run(sim, 1.0, [accel, 0.0, GRAVITY], dt)
    static = math.degrees(math.atan(accel / GRAVITY))
    assert sim.angle_deg == pytest.approx(static, abs=0.1)
    assert sim.x[0] < 0  # the bob swings against the acceleration (water piles up at the back)
    assert sim.wall_rise_m == pytest.approx(0.035 * accel / GRAVITY, rel=2e-2)


def test_undamped_step_overshoots_to_twice_the_static_angle() -> None:
    sim = SloshSimulator(_params(zeta=0.0))
    accel = 0.5
    angles = _run(sim, 1.0, [0.0, accel, GRAVITY])
    static = math.degrees(math.atan(accel / GRAVITY))
    assert angles.max() == pytest.approx(2 * static, rel=1e-2)
    assert sim.max_angle_deg == pytest.approx(angles.max())


def test_cup_at_rest_stays_calm() -> None:
    sim = SloshSimulator(_params())
    angles = _run(sim, 2.0, G)
    assert np.max(np.abs(angles)) < 1e-9
    assert sim.spill_margin == pytest.approx(1.0)
    assert not sim.spilled and sim.spill_count == 0


@pytest.mark.parametrize(("tilt_deg", "axis"), [(15.0, (0, 1, 0)), (25.0, (1, 1, 0)),
                                                (10.0, (1, 0, 0))])
def test_tilted_cup_settles_along_gravity(tilt_deg: float, axis) -> None:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    phi = math.radians(tilt_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R_world_cup = np.eye(3) + math.sin(phi) * K + (1 - math.cos(phi)) * K @ K
    f_cup = R_world_cup.T @ G  # cup at rest, tilted
    sim = SloshSimulator(_params(zeta=0.3))
    _run(sim, 1.5, f_cup)
    assert sim.angle_deg == pytest.approx(tilt_deg, abs=1e-3)
    down_cup = R_world_cup.T @ np.array([0.0, 0.0, -1.0])
    assert rod_direction(sim.x) == pytest.approx(down_cup, abs=1e-5)


def _world_pendulum_reference(p: SloshParams, T: float, dt: float):
    """The same pendulum integrated in the world (Cartesian unit vector), under a moving cup."""

    def pose(t):
        yaw, pitch = 0.8 * math.sin(2.0 * t), 0.4 * math.sin(3.0 * t + 0.3)
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        origin = np.array([0.3 * math.sin(4.0 * t), 0.2 * math.cos(3.0 * t), 0.1 * t * t])
        return Rz @ Ry, origin

    def kin(t, h=1e-4):
        R0, o0 = pose(t)
        Rp, op = pose(t + h)
        Rm, om = pose(t - h)
        dR = (Rp - Rm) / (2 * h)
        ddR = (Rp - 2 * R0 + Rm) / h**2
        acc = (op - 2 * o0 + om) / h**2
        return R0, dR, ddR, acc

    pivot = np.array(p.p_cup_pivot)

    def world_rhs(t, s):
        u, du = s[:3], s[3:]
        R, _dR, ddR, acc = kin(t)
        a_pivot = acc + ddR @ pivot
        eff = -G - a_pivot  # gravity minus the pivot's acceleration, per unit mass
        ddu = (eff - np.dot(eff, u) * u) / p.length - np.dot(du, du) * u
        return np.concatenate([du, ddu])

    def cup_drive(t, h=1e-4):
        R, dR, ddR, acc = kin(t)

        def omega_body(tt):
            Rt, dRt, _, _ = kin(tt)
            W = Rt.T @ dRt
            return np.array([W[2, 1], W[0, 2], W[1, 0]])

        w = omega_body(t)
        al = (omega_body(t + h) - omega_body(t - h)) / (2 * h)
        return R.T @ (acc + G), w, al

    R0, dR0, _, _ = kin(0.0)
    u0 = R0 @ np.array([0.0, 0.0, -1.0])
    du0 = dR0 @ np.array([0.0, 0.0, -1.0])  # bob at rest relative to the cup
    s = np.concatenate([u0, du0])
    sim = SloshSimulator(p)
    t = 0.0
    errs = []
    for _ in range(round(T / dt)):
        f, w, al = cup_drive(t + dt / 2)  # midpoint drive for the held-input cup simulator
        k1 = world_rhs(t, s)
        k2 = world_rhs(t + dt / 2, s + dt / 2 * k1)
        k3 = world_rhs(t + dt / 2, s + dt / 2 * k2)
        k4 = world_rhs(t + dt, s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s[:3] /= np.linalg.norm(s[:3])
        sim.step(dt, f, w, al)
        t += dt
        R, _, _, _ = kin(t)
        errs.append(np.linalg.norm(R.T @ s[:3] - rod_direction(sim.x)))
    return max(errs), sim


def test_moving_rotating_cup_matches_a_world_frame_pendulum() -> None:
    """Large, rotating, accelerating motion: the cup-frame equations (with the Euler,
    centrifugal and Coriolis terms) reproduce an inertial-frame integration of the same bob."""
    p = _params(zeta=0.0)
    err, sim = _world_pendulum_reference(p, T=1.0, dt=5e-4)
    assert sim.max_angle_deg > 20.0  # the test does exercise large angles
    assert err < 1e-4


def test_undamped_free_spherical_pendulum_conserves_energy_and_axial_momentum() -> None:
    p = _params(zeta=0.0)
    x0 = np.array([math.radians(50.0), math.radians(-20.0), 3.0, 8.0])
    sim = SloshSimulator(p, x0=x0)
    L = p.length

    def invariants(x):
        n = rod_direction(x)
        h = 1e-7
        v = (bob_position(x + h * np.r_[x[2], x[3], 0, 0], p) - bob_position(x, p)) / h
        energy = 0.5 * v @ v + GRAVITY * L * n[2]
        r = L * n
        return energy, np.cross(r, v)[2]

    e0, lz0 = invariants(sim.x)
    for _ in range(2000):
        sim.step(5e-4, G)
    e1, lz1 = invariants(sim.x)
    assert e1 == pytest.approx(e0, rel=1e-4)
    assert lz1 == pytest.approx(lz0, rel=1e-4, abs=1e-9)


def _random_inputs(rng: np.random.Generator):
    x = np.r_[rng.uniform(-0.9, 0.9, 2), rng.uniform(-5, 5, 2)]
    f = np.array([0.0, 0.0, GRAVITY]) + rng.normal(0, 3, 3)
    return x, f, rng.normal(0, 2, 3), rng.normal(0, 10, 3)


def test_casadi_expressions_equal_numpy() -> None:
    p = _params()
    xs, fs, ws, als = (ca.SX.sym(n, k) for n, k in (("x", 4), ("f", 3), ("w", 3), ("al", 3)))
    fun = ca.Function(
        "slosh",
        [xs, fs, ws, als],
        [slosh_rhs(xs, fs, ws, als, p, lib=ca), reaction_force(xs, fs, ws, als, p, lib=ca),
         slosh_angle(xs, lib=ca), wall_rise(xs, p, lib=ca), spill_margin(xs, p, lib=ca),
         spill_margin_sq(xs, p, lib=ca)],
    )
    rng = np.random.default_rng(7)
    for _ in range(50):
        x, f, w, al = _random_inputs(rng)
        out = [np.asarray(o).ravel() for o in fun(x, f, w, al)]
        expected = [slosh_rhs(x, f, w, al, p), reaction_force(x, f, w, al, p),
                    slosh_angle(x), wall_rise(x, p), spill_margin(x, p), spill_margin_sq(x, p)]
        for got, exp in zip(out, expected, strict=True):
            np.testing.assert_allclose(got, np.ravel(exp), rtol=1e-10, atol=1e-10)
    mx = ca.MX.sym("x", 4)
    ca.Function("mx", [mx], [slosh_rhs(mx, G, Z3, Z3, p, lib=ca)])  # MX builds too


def test_scalar_hot_path_equals_slosh_rhs() -> None:
    p = _params(zeta=0.02)
    rng = np.random.default_rng(13)
    for _ in range(50):
        x, f, w, al = _random_inputs(rng)
        np.testing.assert_allclose(_rhs_scalar(tuple(x), tuple(f), tuple(w), tuple(al), p),
                                   slosh_rhs(x, f, w, al, p), rtol=1e-12, atol=1e-12)


def test_simulator_reaction_force_hot_path_equals_reaction_force() -> None:
    p = _params(zeta=0.03)
    rng = np.random.default_rng(17)
    for _ in range(30):
        x, f, w, al = _random_inputs(rng)
        sim = SloshSimulator(p, x0=x)
        np.testing.assert_allclose(sim.reaction_force(f, w, al), reaction_force(x, f, w, al, p),
                                   rtol=1e-12, atol=1e-12)


def test_numpy_functions_vectorise_over_samples() -> None:
    p = _params()
    rng = np.random.default_rng(3)
    samples = [_random_inputs(rng) for _ in range(5)]
    X, F, W, AL = (np.stack(c, axis=1) for c in zip(*samples, strict=True))
    batch = slosh_rhs(X, F, W, AL, p)
    for k, (x, f, w, al) in enumerate(samples):
        np.testing.assert_allclose(batch[:, k], slosh_rhs(x, f, w, al, p))


def test_reaction_force_is_weight_at_rest_and_rod_plus_damping_in_motion() -> None:
    p = _params(zeta=0.05)
    np.testing.assert_allclose(reaction_force(np.zeros(4), G, Z3, Z3, p),
                               [0, 0, -p.slosh_mass * GRAVITY], atol=1e-12)
    rng = np.random.default_rng(11)
    for _ in range(20):
        x, f, w, al = _random_inputs(rng)
        F = reaction_force(x, f, w, al, p)
        h = 1e-7
        v = (bob_position(x + h * np.r_[x[2], x[3], 0, 0], p) - bob_position(x, p)) / h
        rod = F - p.slosh_mass * 2 * p.damping_ratio * p.omega_n * v  # minus the damper's part
        n = rod_direction(x)
        assert np.linalg.norm(np.cross(rod, n)) < 1e-5 * max(1.0, np.linalg.norm(rod))


def test_spill_outputs_and_latch() -> None:
    p = _params()  # freeboard 0.03 m, radius 0.035 m: spills beyond atan(0.03/0.035) = 40.6 deg
    x = np.array([math.radians(30.0), 0.0, 0.0, 0.0])
    assert math.degrees(slosh_angle(x)) == pytest.approx(30.0)
    assert wall_rise(x, p) == pytest.approx(0.035 * math.tan(math.radians(30.0)))
    assert spill_margin(x, p) == pytest.approx(1 - 0.035 * math.tan(math.radians(30)) / 0.03)
    assert spill_margin(np.array([math.pi * 0.6, 0, 0, 0]), p) == -np.inf  # past 90 deg
    sim = SloshSimulator(p)
    _run(sim, 0.5, [12.0, 0.0, GRAVITY])  # a hard shove spills
    assert sim.spilled and sim.spill_count >= 1 and sim.min_spill_margin <= 0.0
    _run(sim, 3.0, G)
    assert sim.spilled  # latched
    count = sim.spill_count
    sim.reset()
    assert not sim.spilled and sim.spill_count == 0 and count >= 1


def test_bad_simulator_inputs_are_refused_without_changing_the_state() -> None:
    sim = SloshSimulator(_params(), x0=np.array([0.1, 0.0, 0.0, 0.0]))
    before = sim.x.copy()
    with pytest.raises(ValueError, match="dt"):
        sim.step(0.0, G)
    with pytest.raises(ValueError, match="finite"):
        sim.step(1e-3, [np.nan, 0.0, GRAVITY])
    np.testing.assert_array_equal(sim.x, before)
    with pytest.raises(ValueError, match="x0"):
        SloshSimulator(_params(), x0=np.array([0.0, 1.0]))
    with pytest.raises(SloshDivergedError, match="diverged") as err:  # finite, but overflows
        sim.step(1e-3, [1e308, 0.0, GRAVITY], [0.0, 0.0, 2.0])
    np.testing.assert_array_equal(sim.x, before)
    # It names the state it started from and the drive of that step, and carries them.
    assert "slosh angle of 5.73 deg" in str(err.value) and "|omega| = 2 rad/s" in str(err.value)
    assert err.value.x == tuple(before) and err.value.f_cup == (1e308, 0.0, GRAVITY)
    assert isinstance(err.value, ValueError)
