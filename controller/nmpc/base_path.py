"""The base's path from its pose to a placement (seed section 2.2): nonholonomic throughout.

Where the way is clear, :class:`BasePath`: turn towards the placement, drive straight, turn to
the final heading; each segment has a trapezoidal speed profile whose ramps keep speed and
acceleration continuous (:class:`~controller.nmpc.profiles.SmoothRamp`: jerk-limited,
``GuidanceConfig.jerk``, ``turn_jerk``, or raised-cosine ramps). The segments overlap by
``GuidanceConfig.overlap`` (the drive starts while the first turn ends, the last turn starts
while the drive ends), so the corners become arcs; the position is then integrated along the
path's heading, so the path stays a unicycle's. Around static obstacles, or where it is quicker,
one smooth path driven without stopping (:mod:`controller.nmpc.smooth_path`):
:func:`plan_base_path` chooses. Units: m, rad, s; world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.nmpc.config import GuidanceConfig
from sloshless.controller.nmpc.detour import detour
from sloshless.controller.nmpc.profiles import TRACK_STEP, SmoothRamp, turn_profile
from sloshless.controller.nmpc.smooth_path import MOVING_MPS, SmoothPath

#: A smooth path (lead-in, blended corner, lead-out) replaces turn-drive-turn where it is at
#: least this much quicker, s.
SMOOTH_GAIN_S = 0.05
#: A base path drives in reverse only where that is at least this much quicker, s (forward is
#: the base's usual direction, and the NMPC tracks it more readily: a reverse path 0.02 s
#: quicker in multi-goal's last goal was left for a forward one half-way through the turn).
REVERSE_GAIN_S = 0.3
#: Re-aims of an overlapped path at its placement (each cuts the miss by about 10x).
TRACK_ITERATIONS = 6


@dataclass(frozen=True)
class BasePath:
    """Turn, drive, turn from ``start`` (x, y, yaw) to ``end``; nonholonomic throughout.

    Without overlap the three segments follow each other: turn in place, drive straight along
    ``heading`` (forward, or in reverse where that is quicker: :meth:`plan`), turn in place.
    With ``GuidanceConfig.overlap`` the drive starts before the first turn ends and the last
    turn before the drive ends: the heading still turns while the base drives, so those
    stretches are arcs. The position is then the unicycle's, integrated along
    the path's own heading (``track``), and the straight segment is re-aimed until the path ends
    on the placement (within 1e-6 m).

    Attributes:
        start: initial base pose, m, m, rad.
        end: final base pose (the placement).
        heading: the base's heading along the straight segment, rad (it drives in reverse
            where the drive's distance is negative).
        segments: the three profiles (turn, drive, turn).
        starts: when each segment starts, s.
        track: ``(t, x, y)`` of the integrated position where segments overlap, else ``None``.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    heading: float
    segments: tuple[SmoothRamp, SmoothRamp, SmoothRamp]
    starts: tuple[float, float, float] = (0.0, 0.0, 0.0)
    track: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def plan(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
             speed: float = 0.0) -> BasePath:
        """The path between two base poses: driving forward or, where ``cfg.reverse`` allows
        and it is :data:`REVERSE_GAIN_S` quicker, in reverse (a goal behind the base whose
        placement faces away from the way there: two turns of nearly half a revolution each
        become two small ones).
        A base already driving faster than ``MOVING_MPS`` (``speed``, m/s) keeps its
        direction of travel."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        if not cfg.reverse:
            return cls._converged(start, end, cfg, 1.0)
        if abs(speed) > MOVING_MPS:
            return cls._converged(start, end, cfg, math.copysign(1.0, speed))
        forward = cls._converged(start, end, cfg, 1.0)
        reverse = cls._converged(start, end, cfg, -1.0)
        return reverse if reverse.duration <= forward.duration - REVERSE_GAIN_S else forward

    @classmethod
    def _converged(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
                   direction: float) -> BasePath:
        aim = end[:2].copy()
        path = cls._aimed(start, end, aim, cfg, direction)
        for _ in range(TRACK_ITERATIONS):
            if path.track is None:
                break
            miss = end[:2] - path.sample(path.duration)[:2]
            if np.hypot(*miss) < 1e-6:
                break
            aim = aim + miss
            path = cls._aimed(start, end, aim, cfg, direction)
        return path

    @classmethod
    def estimate(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig) -> float:
        """The duration (s) of :meth:`plan`'s path from ``start`` to ``end`` as planned without
        re-aiming it (the straight segment aimed at ``end`` itself): cheap (no integration),
        within a few hundredths of a second of the real one, for comparing placements."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        forward = cls._timing(start, end, end[:2], cfg, 1.0)[3]
        if not cfg.reverse:
            return forward
        return min(forward, cls._timing(start, end, end[:2], cfg, -1.0)[3] + REVERSE_GAIN_S)

    @staticmethod
    def _timing(start: np.ndarray, end: np.ndarray, aim: np.ndarray, cfg: GuidanceConfig,
                direction: float) -> tuple[float, tuple[SmoothRamp, SmoothRamp, SmoothRamp],
                                           tuple[float, float, float], float]:
        """``(heading, (turn, drive, turn), starts, duration)`` of the path whose straight
        segment heads for ``aim`` (as :meth:`_aimed`)."""
        dx, dy = aim[0] - start[0], aim[1] - start[1]
        dist = math.hypot(dx, dy)
        if dist > 1e-6:
            heading = math.atan2(dy, dx) if direction > 0 else math.atan2(-dy, -dx)
        else:
            heading = float(start[2])
        turn1 = turn_profile(wrap_angle(heading - start[2]), cfg)
        drive = SmoothRamp.plan(direction * dist, cfg.speed, cfg.acceleration, cfg.jerk)
        turn2 = turn_profile(wrap_angle(end[2] - heading), cfg)
        f = cfg.overlap_fraction
        o1 = min(cfg.overlap, f * min(turn1.duration, drive.duration))
        o2 = min(cfg.overlap, f * min(turn2.duration, drive.duration))
        t_drive = turn1.duration - o1
        starts = (0.0, t_drive, max(t_drive, t_drive + drive.duration - o2))
        return heading, (turn1, drive, turn2), starts, starts[2] + turn2.duration

    @classmethod
    def _aimed(cls, start: np.ndarray, end: np.ndarray, aim: np.ndarray, cfg: GuidanceConfig,
               direction: float = 1.0) -> BasePath:
        """The path whose straight segment heads for ``aim`` (x, y), driving forward
        (``direction`` 1) or in reverse (-1: the base faces away from ``aim``), and ends at
        ``end``'s yaw."""
        heading, (turn1, drive, turn2), starts, _ = cls._timing(start, end, aim, cfg, direction)
        o1 = starts[0] + turn1.duration - starts[1]
        o2 = starts[1] + drive.duration - starts[2]
        path = cls(tuple(start), tuple(end), heading, (turn1, drive, turn2), starts)
        if o1 <= 0.0 and o2 <= 0.0:
            return path
        # integrate the unicycle: each step moves ds along the heading at the step's midpoint
        t = np.arange(0.0, path.duration + TRACK_STEP, TRACK_STEP)
        ds = np.diff(drive.sample_many(t - starts[1]))
        yaw_mid = path._yaw(0.5 * (t[:-1] + t[1:]))
        x = start[0] + np.concatenate([[0.0], np.cumsum(ds * np.cos(yaw_mid))])
        y = start[1] + np.concatenate([[0.0], np.cumsum(ds * np.sin(yaw_mid))])
        return cls(tuple(start), tuple(end), heading, (turn1, drive, turn2), starts, (t, x, y))

    @property
    def duration(self) -> float:
        """Total time, s."""
        return self.starts[2] + self.segments[2].duration

    def _yaw(self, t: np.ndarray) -> np.ndarray:
        turn1, _, turn2 = self.segments
        return (self.start[2] + turn1.sample_many(np.asarray(t) - self.starts[0])
                + turn2.sample_many(np.asarray(t) - self.starts[2]))

    def sample(self, t: float) -> np.ndarray:
        """Base pose ``(x, y, yaw)`` at time ``t`` (s, clamped to the path)."""
        return self.sample_many(np.array([t]))[0]

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """Base poses ``(len(t), 3)`` at the times ``t`` (s, clamped to the path)."""
        t = np.asarray(t, dtype=float)
        yaw = self._yaw(t)
        if self.track is not None:
            tt, xx, yy = self.track
            return np.column_stack([np.interp(t, tt, xx), np.interp(t, tt, yy), yaw])
        s = self.segments[1].sample_many(t - self.starts[1])
        x0, y0, _ = self.start
        return np.column_stack(
            [x0 + s * math.cos(self.heading), y0 + s * math.sin(self.heading), yaw]
        )


@dataclass(frozen=True)
class OmniPath:
    """An omnidirectional base's path from ``start`` (x, y, yaw) to ``end``: a straight drive
    towards it and the turn to its heading at once, each its own profile
    (:class:`~controller.nmpc.profiles.SmoothRamp`: ``GuidanceConfig.speed``, ``acceleration``,
    ``jerk`` along the line; the turn's rate, acceleration and jerk), both from the start. The
    base drives sideways where the line is not its heading.

    Attributes:
        start: initial base pose, m, m, rad.
        end: final base pose (the placement).
        drive: the distance along the line, m.
        turn: the heading's change, rad.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    drive: SmoothRamp
    turn: SmoothRamp

    @classmethod
    def plan(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig) -> OmniPath:
        """The path between two base poses (m, m, rad)."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        dist = float(math.hypot(end[0] - start[0], end[1] - start[1]))
        drive = SmoothRamp.plan(dist, cfg.speed, cfg.acceleration, cfg.jerk)
        return cls(tuple(start), tuple(end), drive,
                   turn_profile(wrap_angle(end[2] - start[2]), cfg))

    @property
    def duration(self) -> float:
        """Total time, s."""
        return max(self.drive.duration, self.turn.duration)

    def sample(self, t: float) -> np.ndarray:
        """Base pose ``(x, y, yaw)`` at time ``t`` (s, clamped to the path)."""
        return self.sample_many(np.array([t]))[0]

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """Base poses ``(len(t), 3)`` at the times ``t`` (s, clamped to the path)."""
        t = np.asarray(t, dtype=float)
        x0, y0, yaw0 = self.start
        dx, dy = self.end[0] - x0, self.end[1] - y0
        dist = math.hypot(dx, dy)
        s = self.drive.sample_many(t) / dist if dist > 0.0 else np.zeros_like(t)
        return np.column_stack([x0 + s * dx, y0 + s * dy, yaw0 + self.turn.sample_many(t)])


def plan_base_path(start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
                   discs: list[tuple[float, float, float]] | None = None, lever_m: float = 0.0,
                   slack_m: float = 0.0, speed: float = 0.0, holonomic: bool = False
                   ) -> BasePath | SmoothPath | OmniPath:
    """The base path from ``start`` to ``end`` (poses, m, m, rad): where the line between them
    is clear of the ``discs``, turn, drive, turn, or the smooth path (leaving along the start's
    heading, one blended corner, arriving along the end's) where that is at least
    :data:`SMOOTH_GAIN_S` quicker; else one smooth path round them without stopping
    (:mod:`controller.nmpc.smooth_path`; ``lever_m``, the tray's distance from the
    base's centre, m, counts in its lateral acceleration; its corners may cut ``slack_m`` m into
    the discs; it starts at the base's forward ``speed``, m/s). Where no detour exists the
    plain path is planned and the NMPC is left to keep clear on its own. A ``holonomic`` base's
    plain path is the :class:`OmniPath` (a detour round discs is the smooth path, which it
    drives as a diff-drive base would)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    if discs and detour(start[:2], end[:2], discs):
        path = SmoothPath.plan(start, end, discs, cfg, lever_m, slack_m, speed)
        if path is not None:
            return path
    if holonomic:
        return OmniPath.plan(start, end, cfg)
    plain = BasePath.plan(start, end, cfg, speed)
    smooth = SmoothPath.plan(start, end, discs or [], cfg, lever_m, slack_m, speed)
    if smooth is not None and smooth.duration < plain.duration - SMOOTH_GAIN_S:
        return smooth
    return plain
