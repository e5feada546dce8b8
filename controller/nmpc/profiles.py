"""One-dimensional motion profiles of the guidance's base paths: the speed-, acceleration- and
jerk-limited ramp (:class:`SmoothRamp`) each segment of a path follows, the turn in place built
from it (:func:`turn_profile`), and the time step the paths integrate a unicycle at
(:data:`TRACK_STEP`). Used by :mod:`controller.nmpc.base_path` and
:mod:`controller.nmpc.smooth_path`. Units: m or rad, s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from sloshless.controller.nmpc.config import GuidanceConfig

#: Time step (s) of the unicycle integration where a path's turn overlaps its drive.
TRACK_STEP = 0.002


@dataclass(frozen=True)
class SmoothRamp:
    """Distance ``d`` covered with a trapezoidal speed profile whose ramps keep speed and
    acceleration continuous: raised-cosine ramps, or (``jerk_time`` > 0) jerk-limited ramps
    (jerk ``+j`` for ``jerk_time``, constant acceleration, jerk ``-j`` for ``jerk_time``: the
    time-optimal ramp of a triple integrator under speed, acceleration and jerk bounds).

    Attributes:
        distance: signed distance (m or rad).
        cruise: cruise speed (>0), units/s.
        ramp: duration of each ramp, s.
        duration: total duration, s.
        jerk_time: duration of each jerk phase of a jerk-limited ramp, s (0: raised cosine).
    """

    distance: float
    cruise: float
    ramp: float
    duration: float
    jerk_time: float = 0.0

    @classmethod
    def plan(cls, distance: float, speed: float, accel: float,
             jerk: float | None = None) -> SmoothRamp:
        """The fastest such profile with peak speed ``speed`` and peak acceleration ``accel``;
        with ``jerk`` (units/s^3) the jerk-limited one, else raised-cosine ramps."""
        d = abs(distance)
        if d < 1e-9:
            return cls(distance, speed, 0.0, 0.0)
        if jerk is None:
            # ramp of duration T_a reaching v_c: peak accel = pi v_c / (2 T_a), covers v_c T_a/2
            v_c = min(speed, math.sqrt(2.0 * accel * d / math.pi))
            T_a = math.pi * v_c / (2.0 * accel)
            T_j = 0.0
        else:
            # a ramp to v_c covers v_c T_a / 2 (its speed is point-symmetric about its middle);
            # the largest v_c <= speed whose two ramps fit in d
            v_c = min(speed, (0.5 * d * math.sqrt(jerk)) ** (2.0 / 3.0))  # accel never peaks
            if v_c > accel**2 / jerk:  # the ramp reaches accel: T_a = v_c / accel + accel / jerk
                k = accel / jerk
                v_c = min(speed, 0.5 * accel * (-k + math.sqrt(k * k + 4.0 * d / accel)))
            T_j = min(accel / jerk, math.sqrt(v_c / jerk))
            T_a = v_c / (jerk * T_j) + T_j
        cruise_time = (d - v_c * T_a) / v_c
        return cls(distance, v_c, T_a, 2 * T_a + max(cruise_time, 0.0), T_j)

    def _ramp(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance and speed ``tau`` (s, 0..ramp) into the ramp up, unsigned."""
        v_c, T_a, T_j = self.cruise, self.ramp, self.jerk_time
        if T_j <= 0.0:  # raised cosine: v_c (1 - cos(pi tau / T_a)) / 2 and its integral
            return (v_c / 2 * (tau - T_a / math.pi * np.sin(math.pi * tau / T_a)),
                    v_c / 2 * (1 - np.cos(math.pi * tau / T_a)))
        j = v_c / (T_j * (T_a - T_j))  # the jerk; accel j T_j between the jerk phases

        def up(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # tau <= T_a / 2
            u1 = np.minimum(u, T_j)
            u2 = np.maximum(u - T_j, 0.0)
            v1 = j * u1**2 / 2
            s1 = j * u1**3 / 6
            a = j * T_j
            return s1 + v1 * u2 + a * u2**2 / 2, v1 + a * u2

        first = tau <= T_a / 2
        s_up, v_up = up(np.where(first, tau, 0.0))
        s_mirror, v_mirror = up(np.where(first, 0.0, T_a - tau))  # v(T_a - u) = v_c - v(u)
        s = np.where(first, s_up, v_c * T_a / 2 - v_c * (T_a - tau) + s_mirror)
        return s, np.where(first, v_up, v_c - v_mirror)

    def sample(self, t: float) -> tuple[float, float]:
        """``(s, ds/dt)`` at time ``t`` (clamped to the profile), signed like ``distance``."""
        sign = 1.0 if self.distance >= 0 else -1.0
        if self.duration <= 0.0:
            return self.distance, 0.0
        t = min(max(t, 0.0), self.duration)
        d, v_c, T_a, T = abs(self.distance), self.cruise, self.ramp, self.duration
        if t < T_a:
            s, v = self._ramp(np.array(t))
        elif t <= T - T_a:
            s, v = v_c * T_a / 2 + v_c * (t - T_a), v_c
        else:
            s, v = self._ramp(np.array(T - t))
            s = d - s
        return sign * float(s), sign * float(v)

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """``s`` at each time of ``t`` (the first output of :meth:`sample`, vectorised)."""
        t = np.asarray(t, dtype=float)
        if self.duration <= 0.0:
            return np.full(t.shape, self.distance)
        after = t >= self.duration
        if t.ndim and np.all(after | (t < 0.0)):  # all before or after it (a path's turns)
            s0, s1 = self._end_values
            return np.where(after, s1, s0)
        return self._sample_many(t)

    @functools.cached_property
    def _end_values(self) -> tuple[float, float]:
        """:meth:`_sample_many` at the profile's start and end (where every time before or
        after it is clamped to): the same numbers, computed once."""
        s0, s1 = self._sample_many(np.array([0.0, self.duration]))
        return s0, s1

    def _sample_many(self, t: np.ndarray) -> np.ndarray:
        """:meth:`sample_many` of a profile of positive duration."""
        sign = 1.0 if self.distance >= 0 else -1.0
        d, v_c, T_a, T = abs(self.distance), self.cruise, self.ramp, self.duration
        t = np.clip(t, 0.0, T)
        tr = T - t
        ramp, _ = self._ramp(np.clip(np.where(t < T_a, t, tr), 0.0, T_a))
        s = np.where(
            t < T_a, ramp, np.where(t <= T - T_a, v_c * T_a / 2 + v_c * (t - T_a), d - ramp)
        )
        return sign * s


def turn_profile(angle: float, cfg: GuidanceConfig) -> SmoothRamp:
    """The base's turn in place by ``angle`` (rad) within the guidance's turn rate, turn
    acceleration and (where set) turn jerk.

    A smooth path asks for its turns at every sample (and for its duration), so the profiles
    are kept (:func:`_turn_profile`; a profile is immutable, the same numbers whether planned
    or kept)."""
    angle = float(angle)
    return _turn_profile(angle, math.copysign(1.0, angle), cfg.turn_rate,
                         cfg.turn_acceleration, cfg.turn_jerk)


@functools.lru_cache(maxsize=1024)
def _turn_profile(angle: float, sign: float, rate: float, accel: float,
                  jerk: float | None) -> SmoothRamp:
    """``SmoothRamp.plan(angle, rate, accel, jerk)``, kept by its arguments (``sign``: the
    sign of ``angle``, which tells a turn of -0.0 from one of 0.0: equal as keys)."""
    return SmoothRamp.plan(angle, rate, accel, jerk)
