"""One continuously moving base path through a detour's corners (controller.nmpc.detour).

The visibility graph gives a polyline; driven leg by leg it would stop at every corner. Here the
polyline becomes one smooth path driven without stopping:

- **Lead-in and lead-out.** The path may leave the start along the base's heading and arrive
  at the placement along its final heading: the detour is then searched from a point ahead of
  the start to a point behind the placement (``LEAD_M``, where clear), and the corners there
  bend the heading into the detour instead of turning in place. Every combination (no lead, each
  lead that fits and turns by at most ``LEAD_MAX_TURN``) is planned and the quickest kept. Where
  the path does not leave along the base's heading, the base turns (a
  :class:`~controller.nmpc.profiles.SmoothRamp`) as it starts to drive: the turn overlaps the
  drive's first moments by up to ``GuidanceConfig.overlap`` (at most half of each), and the
  unicycle's drift from the curve while it does is integrated, so the reference stays a
  unicycle's and ends a few cm off the placement (the arm takes that up). Where it does not
  arrive along the final heading, the base turns in place after the drive (overlapping that
  too made the base arrive still turning, and the tray settled slowly at the goal).
- **Merged corners.** Consecutive corners (the polygon corners the path wraps round a disc by)
  are replaced by the intersection of the lines into and out of them, where those lines keep
  clear: one wide corner instead of many narrow ones.
- **Blended corners.** Each corner is replaced by a curve whose curvature rises along a raised
  cosine over ``BLEND_RAMP`` of its length, stays constant, and falls again (a smooth
  clothoid-arc-clothoid): heading and curvature stay continuous. Its tangent length is the
  largest that fits the legs beside it (half of a leg between two corners, all of the first and
  the last) and keeps the curve out of every disc (less ``slack_m``).
- **One speed profile** over the whole curve, on an arc-length grid of ``GRID_M``: at each point
  the speed is at most ``speed``, and low enough that the base's yaw rate (``turn_rate``), its
  yaw acceleration from the changing curvature (``v^2 dkappa/ds <= turn_acceleration``) and the
  tray's lateral acceleration (``lateral_acceleration``: the base's ``v^2 kappa`` plus the
  centripetal acceleration of a tray ``lever_m`` from the base's centre, ``(v kappa)^2
  lever_m``) stay in their limits; forward and backward passes keep the tangential
  acceleration within ``acceleration`` (with jerk-limited ramps, ``GuidanceConfig.jerk``) or
  ``2 acceleration / pi`` (the mean acceleration of raised-cosine ramps). The path starts and
  ends at rest and never stops between.

Apart from the overlapped start, the heading is the curve's tangent: the path is a unicycle's
(nonholonomic) throughout.
Units: m, rad, s; world frame.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.nmpc.config import GuidanceConfig
from sloshless.controller.nmpc.detour import detour, points_clear, prepared_discs, segment_clear
from sloshless.controller.nmpc.profiles import TRACK_STEP, turn_profile

#: Lead-in/lead-out lengths tried, longest first, m.
LEAD_M = (0.6, 0.3)
#: Largest heading change a lead's corner takes while driving; beyond it the base turns in
#: place, rad.
LEAD_MAX_TURN = math.radians(120.0)
#: Largest heading change of one merged corner, rad.
MERGE_MAX_TURN = math.radians(150.0)
#: Fraction of a blend's length over which its curvature ramps up (and again down).
BLEND_RAMP = 0.25
#: Samples of one blend's geometry.
BLEND_SAMPLES = 65
#: Each clearance failure shrinks the tangent length by this factor.
BLEND_SHRINK = 0.8
#: Shortest tangent length tried, m (a sharper corner is driven as slowly as its limits ask).
BLEND_MIN_M = 1e-3
#: Forward speed above which a re-planned path must leave along the heading (no turn in
#: place), m/s.
MOVING_MPS = 0.05
#: Arc-length step of the speed profile, m.
GRID_M = 0.01


@dataclass(frozen=True)
class _Blend:
    """A unit-length blend of heading change ``turn`` (rad): ``u`` (arc length, 0..1),
    ``psi`` (heading, rad), ``xy`` (position, from the origin heading along +x), ``tangent``
    (distance from the corner to each end), ``kappa_peak`` (1/unit length)."""

    u: np.ndarray
    psi: np.ndarray
    xy: np.ndarray
    tangent: float
    kappa_peak: float

    @classmethod
    def unit(cls, turn: float) -> _Blend:
        f = BLEND_RAMP
        u = np.linspace(0.0, 1.0, BLEND_SAMPLES)
        k = turn / (1.0 - f)  # the plateau curvature: the integral of the curvature is `turn`

        def ramp_area(x: np.ndarray) -> np.ndarray:  # integral of (1 - cos(pi x / f)) / 2
            return 0.5 * (x - f / math.pi * np.sin(math.pi * x / f))

        up = np.minimum(u, f)
        mid = np.clip(u - f, 0.0, 1.0 - 2 * f)
        down = np.clip(u - (1.0 - f), 0.0, f)  # the ramp down is the ramp up reversed
        psi = k * (ramp_area(up) + mid + f / 2 - ramp_area(f - down))
        du = np.diff(u)
        c, s = np.cos(psi), np.sin(psi)
        xy = np.zeros((u.size, 2))
        xy[1:, 0] = np.cumsum(0.5 * (c[1:] + c[:-1]) * du)
        xy[1:, 1] = np.cumsum(0.5 * (s[1:] + s[:-1]) * du)
        bx, by = xy[-1]
        tangent = bx - by / math.tan(turn)  # where the lines in and out meet, along +x
        return cls(u, psi, xy, float(tangent), abs(k))


@dataclass(frozen=True)
class SmoothPath:
    """Turn in place (if it must), drive the smooth curve without stopping, turn in place (if
    it must): see the module docstring.

    Attributes:
        start: initial base pose, m, m, rad.
        end: final base pose (the placement).
        corners: the polyline's corners after merging (``(n, 2)``, m), for inspection.
        s: arc length of the geometry samples, m.
        xy: the curve's points ``(len(s), 2)``, m.
        psi: its heading (unwrapped, continuous from the start's yaw), rad.
        t_drive: time at each point of ``s`` (the speed profile), s.
        turns: heading change of the turn in place at the start and at the end, rad.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    corners: np.ndarray
    s: np.ndarray
    xy: np.ndarray
    psi: np.ndarray
    t_drive: np.ndarray
    turns: tuple[float, float]
    cfg: GuidanceConfig
    drive_start: float = 0.0
    turn_end_start: float = 0.0
    shift: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def plan(cls, start: np.ndarray, end: np.ndarray, discs: Sequence[tuple[float, float, float]],
             cfg: GuidanceConfig, lever_m: float = 0.0, slack_m: float = 0.0,
             speed: float = 0.0) -> SmoothPath | None:
        """The quickest path from ``start`` to ``end`` (poses) round ``discs`` (x, y, radius;
        m) of those with and without a lead-in and a lead-out, or ``None`` when no detour
        exists. ``lever_m``: distance from the base's centre to the tray, m (its centripetal
        acceleration counts towards ``lateral_acceleration``); ``slack_m``: how far the blended
        corners may cut into the discs, m; ``speed``: the base's forward speed now, m/s (a path
        re-planned while driving starts at it, along the heading: with a lead-in)."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        D = prepared_discs(discs, (start[:2], end[:2]))
        # the curve may cut `slack_m` into the discs (never the legs between corners)
        D_curve = D.copy()
        D_curve[:, 2] = np.maximum(D_curve[:, 2] - slack_m, 0.0)
        best: SmoothPath | None = None
        p0, p1 = start[:2], end[:2]
        leads = _leads(p0, float(start[2]), D)
        ins = leads if speed > MOVING_MPS and leads else [None, *leads]
        outs = [None, *_leads(p1, float(end[2]) + math.pi, D)]
        for a, b in itertools.product(ins, outs):
            lead_in, lead_out = a is not None, b is not None
            polyline = _polyline(p0, p1, D, a, b)
            if polyline is None or not _lead_turns_ok(polyline, start, end, lead_in, lead_out):
                continue
            keep = (1 if lead_in else 0, len(polyline) - (2 if lead_out else 1))
            pts = _merge(polyline, D, keep)
            path = cls._through(pts, start, end, D_curve, cfg, lever_m,
                                speed if lead_in else 0.0)
            if best is None or path.duration < best.duration:
                best = path
        return best

    @classmethod
    def _through(cls, pts: np.ndarray, start: np.ndarray, end: np.ndarray, D: np.ndarray,
                 cfg: GuidanceConfig, lever_m: float, speed: float = 0.0) -> SmoothPath:
        """The path along the polyline ``pts`` (start, corners, end) with its corners blended
        clear of ``D``, starting at ``speed`` (m/s)."""
        turn0 = wrap_angle(_heading(pts[0], pts[1]) - start[2])
        s, xy, psi = _geometry(pts, D, start[2] + turn0)
        turn1 = wrap_angle(end[2] - psi[-1])
        t_drive = _speed_profile(s, psi, cfg, lever_m, speed)
        d0 = turn_profile(turn0, cfg).duration
        T = float(t_drive[-1])
        # the turn at the start overlaps the drive's first moments (slow there); the one at
        # the end follows the drive (overlapped, the base arrived still turning and the tray
        # settled slowly at the goal)
        o0 = min(cfg.overlap, 0.5 * d0, 0.5 * T)
        o1 = 0.0
        path = cls(tuple(start), (float(end[0]), float(end[1]), float(psi[-1] + turn1)),
                   pts[1:-1].copy(), s, xy, psi, t_drive, (turn0, turn1), cfg,
                   d0 - o0, d0 - o0 + T - o1)
        if o0 <= 0.0 and o1 <= 0.0:
            return path
        # while a turn overlaps, the base moves along its yaw, not the curve's tangent: the
        # unicycle's drift from the curve, integrated (the rest of the path moves with it)
        tg = np.arange(0.0, path.duration + TRACK_STEP, TRACK_STEP)
        sg = np.interp(tg - path.drive_start, t_drive, s)
        tm = 0.5 * (tg[1:] + tg[:-1])
        sm = np.interp(tm - path.drive_start, t_drive, s)
        tangent = np.interp(sm, s, psi)
        yaw = path._yaw(tm, tangent)
        dsg = np.diff(sg)
        drift = np.zeros((tg.size, 2))
        drift[1:, 0] = np.cumsum(dsg * (np.cos(yaw) - np.cos(tangent)))
        drift[1:, 1] = np.cumsum(dsg * (np.sin(yaw) - np.sin(tangent)))
        e = drift[-1]
        return replace(path, shift=(tg, drift),
                       end=(float(end[0] + e[0]), float(end[1] + e[1]), path.end[2]))

    # --------------------------------------------------------------- timing
    @property
    def drive_duration(self) -> float:
        """Time driving the curve, s."""
        return float(self.t_drive[-1])

    @property
    def duration(self) -> float:
        """Total time, s."""
        return self.turn_end_start + turn_profile(self.turns[1], self.cfg).duration

    def _yaw(self, t: np.ndarray, tangent: np.ndarray) -> np.ndarray:
        """The yaw at times ``t`` given the curve's tangent there: plus what the turns in
        place still have to turn (start) or have turned (end)."""
        turn0, turn1 = self.turns
        return (tangent + turn_profile(turn0, self.cfg).sample_many(t) - turn0
                + turn_profile(turn1, self.cfg).sample_many(t - self.turn_end_start))

    def sample(self, t: float) -> np.ndarray:
        """Base pose ``(x, y, yaw)`` at time ``t`` (s, clamped to the path)."""
        return self.sample_many(np.array([t]))[0]

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """Base poses ``(len(t), 3)`` at the times ``t`` (s, clamped to the path)."""
        t = np.asarray(t, dtype=float)
        s = np.interp(t - self.drive_start, self.t_drive, self.s)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        if self.shift is not None:
            tg, drift = self.shift
            x = x + np.interp(t, tg, drift[:, 0])
            y = y + np.interp(t, tg, drift[:, 1])
        return np.column_stack([x, y, self._yaw(t, np.interp(s, self.s, self.psi))])


def _heading(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))


def _leads(p: np.ndarray, direction: float, D: np.ndarray) -> list[np.ndarray]:
    """The lead points ``p + e (cos, sin)(direction)`` (e in LEAD_M) clear of ``D``."""
    u = np.array([math.cos(direction), math.sin(direction)])
    return [p + e * u for e in LEAD_M
            if points_clear((p + e * u)[None, :], D) and segment_clear(p, p + e * u, D)]


def _polyline(p0: np.ndarray, p1: np.ndarray, D: np.ndarray, a: np.ndarray | None,
              b: np.ndarray | None) -> list[np.ndarray] | None:
    """``p0``, [lead-in ``a``], corners, [lead-out ``b``], ``p1``; ``None`` if no detour exists
    between them."""
    a_, b_ = (p0 if a is None else a), (p1 if b is None else b)
    if segment_clear(a_, b_, D):
        corners: list[np.ndarray] = []
    else:
        corners = detour(a_, b_, D)
        if not corners:
            return None
    pts = [p0, *([] if a is None else [a]), *corners, *([] if b is None else [b]), p1]
    out = [pts[0]]
    for p in pts[1:]:
        if np.hypot(*(p - out[-1])) > 1e-6:
            out.append(p)
    return out if len(out) >= 2 else None


def _lead_turns_ok(pts: list[np.ndarray], start: np.ndarray, end: np.ndarray, lead_in: bool,
                   lead_out: bool) -> bool:
    """The lead corners turn by at most LEAD_MAX_TURN."""
    if lead_in and len(pts) >= 3:
        if abs(wrap_angle(_heading(pts[1], pts[2]) - float(start[2]))) > LEAD_MAX_TURN:
            return False
    if lead_out and len(pts) >= 3:
        if abs(wrap_angle(float(end[2]) - _heading(pts[-3], pts[-2]))) > LEAD_MAX_TURN:
            return False
    return True


def _intersection(a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray
                  ) -> np.ndarray | None:
    """Where ``a + s da`` meets ``b + t db`` with s, t > 0 (``None`` if parallel or behind)."""
    M = np.column_stack([da, -db])
    if abs(np.linalg.det(M)) < 1e-12:
        return None
    s, t = np.linalg.solve(M, b - a)
    return a + s * da if s > 0 and t > 0 else None


def _merge(pts: list[np.ndarray], D: np.ndarray, keep: tuple[int, int]) -> np.ndarray:
    """Replace runs of corners by the meeting point of the lines into and out of the run,
    where the new legs keep clear of ``D`` and it turns by at most MERGE_MAX_TURN; the points
    up to ``keep[0]`` and from ``keep[1]`` on (the leads) stay."""
    out = list(pts[:keep[0] + 1])
    i = keep[0] + 1
    while i < keep[1]:
        best, last = pts[i], i
        a, da = out[-1], pts[i] - out[-1]
        for j in range(i + 1, keep[1]):
            b, db = pts[j + 1], pts[j] - pts[j + 1]
            x = _intersection(a, da, b, db)
            if x is None:
                break
            turn = abs(wrap_angle(_heading(x, b) - _heading(a, x)))
            if turn > MERGE_MAX_TURN or not (segment_clear(a, x, D) and segment_clear(x, b, D)):
                break
            best, last = x, j
        out.append(best)
        i = last + 1
    out.extend(pts[keep[1]:])
    return np.array(out)


def _geometry(pts: np.ndarray, D: np.ndarray, psi0: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The blended curve through ``pts``, on a grid of ``GRID_M``: arc length, points and
    heading (from ``psi0``)."""
    n = len(pts)
    legs = [float(np.hypot(*(pts[k + 1] - pts[k]))) for k in range(n - 1)]
    # a corner may take half of a leg it shares with another corner, all of one it does not
    share = [leg if k in (0, n - 2) else leg / 2 for k, leg in enumerate(legs)]
    # pieces of (arc length, points, heading), joined once at the end
    S, XY, PSI = [np.zeros(1)], [pts[0][None, :].copy()], [np.array([psi0])]
    s_end = 0.0
    psi, cursor = psi0, pts[0].copy()
    for k in range(1, n - 1):
        h_in, h_out = _heading(pts[k - 1], pts[k]), _heading(pts[k], pts[k + 1])
        turn = wrap_angle(h_out - h_in)
        if abs(turn) < 1e-6:
            continue
        shape = _Blend.unit(turn)
        T = min(share[k - 1], share[k])
        c, s = math.cos(h_in), math.sin(h_in)
        R = np.array([[c, -s], [s, c]])
        u_in = np.array([c, s])
        while True:
            L = T / shape.tangent
            pts_b = pts[k] - T * u_in + (R @ (shape.xy * L).T).T
            if points_clear(pts_b, D) or T <= BLEND_MIN_M:
                break
            T = max(T * BLEND_SHRINK, BLEND_MIN_M)
        gap = float(np.hypot(*(pts_b[0] - cursor)))
        if gap > 1e-9:
            s_end += gap
            S.append(np.array([s_end]))
            XY.append(pts_b[:1])
            PSI.append(np.array([psi]))
        blend_s = s_end + np.cumsum(np.diff(shape.u) * L)
        S.append(blend_s)
        XY.append(pts_b[1:])
        PSI.append(psi + shape.psi[1:])
        s_end = float(blend_s[-1])
        psi += turn
        cursor = pts_b[-1]
    S.append(np.array([s_end + float(np.hypot(*(pts[-1] - cursor)))]))
    XY.append(pts[-1][None, :].copy())
    PSI.append(np.array([psi]))
    S_, XY_, PSI_ = np.concatenate(S), np.concatenate(XY), np.concatenate(PSI)
    # at least two intervals: the speed profile starts and ends at rest, so a single interval
    # would have no point to move at (a drive under GRID_M took 'forever', 8.5e6 s for 4 mm)
    grid = np.linspace(0.0, S_[-1], max(int(math.ceil(S_[-1] / GRID_M)), 2) + 1)
    return (grid, np.column_stack([np.interp(grid, S_, XY_[:, 0]), np.interp(grid, S_, XY_[:, 1])]),
            np.interp(grid, S_, PSI_))


def _speed_profile(s: np.ndarray, psi: np.ndarray, cfg: GuidanceConfig, lever_m: float,
                   v0: float = 0.0) -> np.ndarray:
    """The time at each arc length ``s`` of the curve with heading ``psi`` (module
    docstring), starting at ``v0`` (m/s, at most what the curve and braking allow), s."""
    if s.size < 2 or s[-1] <= 0.0:
        return np.zeros(s.shape)
    kappa = np.abs(np.gradient(psi, s))
    dkappa = np.abs(np.gradient(np.gradient(psi, s), s))
    tiny = 1e-9
    v_lim = np.minimum.reduce([
        np.full(s.shape, cfg.speed),
        cfg.turn_rate / (kappa + tiny),
        np.sqrt(cfg.lateral_acceleration / (kappa * (1.0 + kappa * lever_m) + tiny)),
        np.sqrt(cfg.turn_acceleration / (dkappa + tiny)),
    ])
    # the mean acceleration of the plain path's ramps (raised cosine: 2/pi of the peak)
    a = cfg.acceleration if cfg.jerk is not None else 2.0 * cfg.acceleration / math.pi
    ds = np.diff(s)
    v2 = v_lim ** 2
    v2[0], v2[-1] = min(max(v0, 0.0), v_lim[0]) ** 2, 0.0
    # forward (what accelerating allows) and backward (braking) passes in closed form:
    # v_i^2 = min over j <= i of v_j^2 + 2 a (s_i - s_j), and over j >= i likewise
    v2 = np.minimum(v2, 2 * a * s + np.minimum.accumulate(v2 - 2 * a * s))
    v2 = np.minimum(v2, -2 * a * s + np.minimum.accumulate((v2 + 2 * a * s)[::-1])[::-1])
    v = np.sqrt(np.maximum(v2, 0.0))
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], tiny)  # exact for constant acceleration
    return np.concatenate([[0.0], np.cumsum(dt)])
