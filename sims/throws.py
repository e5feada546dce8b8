"""Balls thrown at the tray: aimed throws and seeded random ones (``sloshless bench obstacles``).

A throw is a ballistic :class:`controller.obstacles.Obstacle` that would pass through a chosen
point (the tray where it will be) at a chosen time: :func:`aim_throw` works its launch point back
from the hit point along the ballistic path. :func:`random_throws` aims at the tray of a nominal
run (the scenario carried without obstacles): hit times while the tray moves, from either side,
launch velocities around upright's v0 = [0, 2.67, 3.68] m/s (Heins & Schoellig 2023), aim points
scattered by a few centimetres, and either 2 m of horizontal travel (about 0.75 s of warning)
or a warning time drawn from a range (the shorter, the nearer the launch). World frame, SI
units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sloshless.controller.cup import GRAVITY
from sloshless.controller.obstacles import Obstacle

#: upright's launch velocity, m/s (world; thrown along +y).
UPRIGHT_V0 = (0.0, 2.67, 3.68)
#: A volleyball's radius, m.
BALL_RADIUS = 0.11
#: Height above the tray origin a throw is aimed at, m (the middle of a cup).
AIM_ABOVE_TRAY_M = 0.05
#: A throw with a given warning time leaves a hand at a height drawn in this range, m.
LAUNCH_HEIGHT_M = (0.8, 1.6)


def upright_velocity(heading: float) -> tuple[float, float, float]:
    """upright's launch velocity turned so that its horizontal part (2.67 m/s) points along
    ``heading`` (rad from world +x): ``heading = pi/2`` is :data:`UPRIGHT_V0` itself."""
    h = float(np.hypot(UPRIGHT_V0[0], UPRIGHT_V0[1]))
    return (h * float(np.cos(heading)), h * float(np.sin(heading)), UPRIGHT_V0[2])


def aim_throw(p_hit: Sequence[float], t_hit: float, velocity: Sequence[float],
              name: str = "ball", radius: float = BALL_RADIUS,
              flight_s: float | None = None) -> Obstacle:
    """A ball launched with ``velocity`` (m/s) whose centre passes ``p_hit`` (m) at ``t_hit`` (s).

    Args:
        p_hit: where the ball's centre should be at ``t_hit``, m (world).
        t_hit: when, s.
        velocity: launch velocity, m/s (world).
        name: the obstacle's name.
        radius: the ball's radius, m.
        flight_s: time from launch to the hit, s; default: 2 m of horizontal travel.

    Raises:
        ValueError: the launch would be before t = 0 or below the floor.
    """
    v = np.asarray(velocity, dtype=float)
    if flight_s is None:
        flight_s = 2.0 / max(float(np.hypot(v[0], v[1])), 1e-6)
    p0 = np.asarray(p_hit, float) - v * flight_s + np.array([0, 0, 0.5 * GRAVITY * flight_s**2])
    launch = t_hit - flight_s
    if launch < 0:
        raise ValueError(f"the throw would start at t = {launch:.3f} s, before the run")
    return Obstacle(name=name, shape="sphere", radius=radius, position=tuple(p0),
                    velocity=tuple(v), ballistic=True, launch_t=launch)


@dataclass(frozen=True)
class Throw:
    """One random throw.

    Attributes:
        ball: the ball (a ballistic obstacle).
        t_hit: when it reaches the point it was aimed at (above the nominal run's tray), s.
        warning_s: from its launch to then, s: the time the robot has to react.
    """

    ball: Obstacle
    t_hit: float
    warning_s: float


def random_throws(n: int, seed: int, t: np.ndarray, p_tray: np.ndarray,
                  hit_window: tuple[float, float],
                  warning: tuple[float, float] | None = None) -> list[Throw]:
    """``n`` seeded throws at the tray of a nominal run.

    Args:
        n: how many.
        seed: the random seed.
        t: the nominal run's times, s.
        p_tray: its tray origin at those times, ``(len(t), 3)``, m.
        hit_window: the hit times are drawn uniformly in this interval, s (from the flight
            time on, where ``warning`` is given: the launch is never before the run).
        warning: the time from launch to the hit is drawn uniformly in this interval, s (the
            ball thrown from nearer the shorter it is, from a hand :data:`LAUNCH_HEIGHT_M`
            high); default: 2 m of horizontal travel (about 0.75 s) at upright's velocity.
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        flight = None if warning is None else float(rng.uniform(*warning))
        lo = hit_window[0] if flight is None else max(hit_window[0], flight)
        t_hit = float(rng.uniform(lo, max(lo, hit_window[1])))
        side = 1.0 if rng.random() < 0.5 else -1.0
        v = np.array([rng.uniform(-0.3, 0.3), side * UPRIGHT_V0[1] * rng.uniform(0.85, 1.15),
                      UPRIGHT_V0[2] * rng.uniform(0.9, 1.1)])
        p = np.array([np.interp(t_hit, t, p_tray[:, k]) for k in range(3)])
        p[:2] += rng.uniform(-0.05, 0.05, 2)
        p[2] += AIM_ABOVE_TRAY_M
        if flight is not None:  # from a hand LAUNCH_HEIGHT_M high: the vertical speed that
            # takes it there in the warning time (upright's 3.68 m/s up would launch a short
            # throw from below the floor)
            h0 = float(rng.uniform(*LAUNCH_HEIGHT_M))
            v[2] = (p[2] - h0 + 0.5 * GRAVITY * flight * flight) / flight
        ball = aim_throw(p, t_hit, v, flight_s=flight)
        out.append(Throw(ball, t_hit, t_hit - float(ball.launch_t)))
    return out

