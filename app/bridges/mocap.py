"""Obstacles tracked by motion capture: poses in, obstacles with an estimated velocity out.

Each tracked obstacle of ``rosbridge.mocap.obstacles`` (:class:`app.settings.TrackedObstacle`)
is one :class:`Track`, fed the ``geometry_msgs/PoseStamped`` of its rigid body
(vrpn_client_ros: ``/vrpn_client_node/<name>/pose``). Units m, s, m/s; frame: the world frame
(z up) the robot's odometry is in, which must be the poses' ``header.frame_id``
(``rosbridge.mocap.frame_id``, ``world`` by default): a pose in another frame is refused, with
the reason, as there is no transform to apply.

**Velocity.** Timed by the poses' header *stamps* (the mocap's clock), never by when they arrive:
over the poses of the last ``window_s`` of stamps (0.1 s: 10 poses at 100 Hz; at least the last
two), a least-squares line per axis gives the position at the latest stamp and the velocity. A
track whose fitted vertical acceleration (a parabola through at least 5 poses over 40 ms or more)
is within ``ballistic_tolerance_mps2`` of -g while it is above the floor is *flying*: its height
is fitted again with g known (``z + g t^2 / 2`` on a line), so the vertical velocity is the one at
the latest stamp, not the window's mean, and the obstacle is ``ballistic`` (the NMPC predicts its
fall, :meth:`controller.obstacles.Obstacle.position_at`). Below ``static_speed_mps`` a track is
static (no velocity: the base detour plans around it, and the mocap's noise does not drift it
over the horizon); else it moves at constant velocity.

**Bad poses** are refused, counted and named in ``/api/health`` (``message``): not readable or
not finite (:func:`app.bridges.rosbridge_msgs.parse_pose_stamped`), another frame, the same stamp
again (a duplicate, to a microsecond), an older stamp (out of order), more than ``max_jump_m``
from where the track predicts it (a marker swap, a reflection), below the floor by more than 5 cm
(a wrong offset; less is noise and is put on the floor), an estimate the obstacle schema refuses
(beyond 100 m, faster than 30 m/s). Three out-of-order or jumping poses in a row restart the
track at the latest one (the body really is there, or the mocap's clock stepped back); a gap of
more than ``stale_s`` between stamps restarts it too (no velocity is fitted across a gap).

**Clock.** An estimate at stamp ``s`` is placed on this machine's (the bridge's) clock at
``s + offset``, ``offset`` the smallest ``arrival - stamp`` of the window: the mocap's latency
without the network's jitter. The obstacle's ``launch_t`` is that time, so
:meth:`controller.obstacles.Obstacle.position_at` moves it on from there, as it does a scenario's.

**Staleness.** A track whose last pose is older than ``stale_s`` is *stale*. It is not dropped (it
may well still be there): it stays where it was predicted to be at the moment it went stale, no
longer moving, and grows by ``stale_growth_mps`` per second since then (in steps of
``GROWTH_STEP_M``, rounded up), up to ``stale_max_growth_m`` (where a person may have walked
meanwhile). A track never heard from is
*missing*: it has no place to avoid, so it is no obstacle, and ``/api/health`` says so.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
from pydantic import ValidationError

from sloshless.app.bridges import rosbridge_msgs as msgs
from sloshless.app.schemas import TrackHealth
from sloshless.app.settings import MocapSettings, TrackedObstacle
from sloshless.controller.cup import GRAVITY
from sloshless.controller.obstacles import Obstacle, Vec3
from sloshless.controller.validation import format_validation_error

log = logging.getLogger(__name__)

#: Out-of-order or jumping poses in a row after which a track restarts at the latest.
RESTART_AFTER = 3
#: Poses a fit needs, and the span of stamps, to tell a flying track (s).
BALLISTIC_MIN_POSES = 5
BALLISTIC_MIN_SPAN_S = 0.04
#: A flying track is at least this far above the floor, m.
BALLISTIC_MIN_HEIGHT_M = 0.02
#: A pose at most this far below the floor is noise (put on the floor), m.
FLOOR_NOISE_M = 0.05
#: A stamp within this of the last is a duplicate, s: no mocap stamps 1 MHz apart, and the
#: velocity fit divides by the spread of the stamps (poses stamped 1e-300 s apart gave a
#: division by zero).
MIN_STAMP_STEP_S = 1e-6
#: Refused poses are logged at most this often per track, s.
LOG_EVERY_S = 1.0
#: A stale obstacle grows in steps of this, rounded up, m: a new obstacle (and, should it come
#: to block the base path, a re-plan) every step, not every tick.
GROWTH_STEP_M = 0.1


@dataclass(frozen=True)
class _Pose:
    stamp: float  # s, the mocap's clock
    arrival: float  # s, the bridge's clock
    p: Vec3  # m, world: the obstacle's position (the body's plus the offset)


@dataclass(frozen=True)
class _Estimate:
    stamp: float  # s, the mocap's clock: the latest pose's
    t: float  # s, the bridge's clock: stamp + offset
    p: Vec3  # m, world
    v: Vec3  # m/s, world
    ballistic: bool
    rate_hz: float
    obstacle: Obstacle


class Track:
    """One tracked obstacle (module docstring). Not thread-safe: :class:`MocapTracks` locks."""

    def __init__(self, cfg: TrackedObstacle, settings: MocapSettings) -> None:
        self.cfg = cfg
        self.topic = settings.topic_of(cfg)
        self._s = settings
        self._shape = cfg.shape_fields()
        self._offset = tuple(float(c) for c in cfg.offset)
        self._bottom = float(cfg.radius) if cfg.shape == "sphere" else 0.0
        self._window: deque[_Pose] = deque()
        self._est: _Estimate | None = None
        self._suspect = 0
        self.received = 0
        self.rejected = 0
        self.restarts = 0
        self._message = ""
        self._message_t = 0.0
        self._logged_t = -float("inf")
        self._grown: tuple[float, Obstacle] | None = None  # (growth, obstacle) while stale

    # ----------------------------------------------------------------- poses in
    def on_pose(self, stamp: float, frame_id: str, position: tuple[float, float, float],
                arrival: float) -> str:
        """Take one pose (stamp s, mocap clock; position m, in ``frame_id``; arrival s, bridge
        clock). Returns '' when taken, else why it was refused."""
        s = self._s
        if frame_id != s.frame_id:
            return self.refuse(f"frame {frame_id!r} is not the world frame {s.frame_id!r} "
                               "(rosbridge.mocap.frame_id)", arrival)
        x, y, z = (float(c) + o for c, o in zip(position, self._offset, strict=True))
        if z < self._bottom - FLOOR_NOISE_M:
            return self.refuse(f"below the floor: z = {z:.3f} m (check the offset)", arrival)
        pose = _Pose(float(stamp), float(arrival), (x, y, max(z, self._bottom)))
        est = self._est
        if est is None:
            return self._take([pose], arrival)
        if abs(pose.stamp - est.stamp) < MIN_STAMP_STEP_S:  # no fit across it: a duplicate
            return self.refuse("duplicate stamp", arrival)
        if pose.stamp < est.stamp:
            why = f"out of order: stamped {est.stamp - pose.stamp:.3f} s before the last pose"
            return self._suspicious(pose, why, arrival)
        if pose.stamp - est.stamp > s.stale_s:  # re-acquired after a gap: start afresh
            return self._take([pose], arrival, restart=True)
        jump = math.dist(pose.p, self._predict(est, pose.stamp))
        if jump > s.max_jump_m:
            return self._suspicious(pose, f"jump: {jump:.3f} m from where the track predicts it "
                                    f"(max_jump_m {s.max_jump_m:g})", arrival)
        window = [*self._window, pose]
        while len(window) > 2 and window[0].stamp < pose.stamp - s.window_s:
            window.pop(0)
        return self._take(window, arrival)

    def refuse(self, why: str, arrival: float, count: bool = True) -> str:
        """Count a refused pose (unless not ``count``) and keep its reason."""
        self.rejected += count
        if arrival - self._logged_t >= LOG_EVERY_S:
            self._logged_t = arrival
            log.warning("mocap %s: pose refused: %s (%d refused so far)", self.cfg.name, why,
                        self.rejected)
        self._message, self._message_t = why, arrival
        return why

    def _suspicious(self, pose: _Pose, why: str, arrival: float) -> str:
        self._suspect += 1
        if self._suspect >= RESTART_AFTER:
            self.refuse(f"{why}; {RESTART_AFTER} in a row: restarted the track there", arrival,
                        count=False)  # this one is taken
            return self._take([pose], arrival, restart=True)
        return self.refuse(why, arrival)

    def _take(self, window: list[_Pose], arrival: float, restart: bool = False) -> str:
        try:
            est = self._fit(window)
        except ValidationError as exc:
            why = format_validation_error(exc, indices=False, more=False)
            return self.refuse(f"estimate refused: {why}", arrival)
        self._window = deque(window)
        self._est = est
        self._grown = None
        self._suspect = 0
        self.received += 1
        if restart and self.received > 1:
            self.restarts += 1
        return ""

    # ----------------------------------------------------------------- the estimate
    @staticmethod
    def _predict(est: _Estimate, stamp: float) -> Vec3:
        dt = stamp - est.stamp
        fall = 0.5 * GRAVITY * dt * dt if est.ballistic else 0.0
        return (est.p[0] + est.v[0] * dt, est.p[1] + est.v[1] * dt,
                est.p[2] + est.v[2] * dt - fall)

    def _fit(self, window: list[_Pose]) -> _Estimate:
        """The least-squares line through the window's poses per axis (and the ballistic test),
        in plain floats: a window is a few dozen poses, where numpy's per-call cost dominates."""
        s = self._s
        last = window[-1]
        n = len(window)
        offset = min(w.arrival - w.stamp for w in window)
        p0, v, ballistic, rate = list(last.p), [0.0, 0.0, 0.0], False, 0.0
        if n >= 2:
            ts = [w.stamp - last.stamp for w in window]  # <= 0, the latest at 0
            tm = sum(ts) / n
            us = [t - tm for t in ts]  # centred
            suu = sum(u * u for u in us)
            for k in range(3):
                col = [w.p[k] for w in window]
                mean = sum(col) / n
                v[k] = sum(u * c for u, c in zip(us, col, strict=True)) / suu  # the slope ...
                p0[k] = mean - v[k] * tm  # ... and the value at the latest stamp
            rate = (n - 1) / -ts[0]
            tol = s.ballistic_tolerance_mps2
            if tol > 0.0 and n >= BALLISTIC_MIN_POSES and -ts[0] >= BALLISTIC_MIN_SPAN_S:
                zs = [w.p[2] for w in window]
                a_z = _quadratic_curvature(us, zs) * 2.0  # z = c0 + c1 u + (a/2) u^2
                if abs(a_z + GRAVITY) <= tol:
                    ys = [z + 0.5 * GRAVITY * t * t for z, t in zip(zs, ts, strict=True)]
                    vz = sum(u * y for u, y in zip(us, ys, strict=True)) / suu  # g known: a line
                    z0 = sum(ys) / n - vz * tm
                    if z0 - self._bottom > BALLISTIC_MIN_HEIGHT_M:
                        p0[2], v[2], ballistic = z0, vz, True
        p0[2] = max(p0[2], self._bottom)
        if not ballistic and math.hypot(*v) < s.static_speed_mps:
            v = [0.0, 0.0, 0.0]
        moving = any(c != 0.0 for c in v)
        ob = Obstacle.model_validate({
            **self._shape, "position": tuple(float(c) for c in p0),
            "velocity": tuple(float(c) for c in v) if moving else None,
            "ballistic": ballistic})
        t = last.stamp + offset
        # launch_t: bridge time (past the schema's bound after an hour: a REST obstacle's is too)
        ob = ob.model_copy(update={"launch_t": max(t, 0.0)})
        return _Estimate(last.stamp, t, tuple(p0), tuple(v), ballistic, rate, ob)

    # ----------------------------------------------------------------- out
    def age(self, now: float) -> float | None:
        """Age of the last pose by its stamp, on the bridge's clock ``now`` (s); None: none."""
        return None if self._est is None else max(now - self._est.t, 0.0)

    def state(self, now: float) -> str:
        age = self.age(now)
        if age is None:
            return "missing"
        return "ok" if age <= self._s.stale_s else "stale"

    def obstacle(self, now: float) -> Obstacle | None:
        """The obstacle at bridge time ``now`` (s): the estimate, or the stale one grown (module
        docstring); None while missing."""
        est = self._est
        if est is None:
            return None
        if self.state(now) == "ok":
            return est.obstacle
        s = self._s
        t_stale = est.t + s.stale_s
        steps = math.ceil(s.stale_growth_mps * (now - t_stale) / GROWTH_STEP_M - 1e-9)
        grow = min(round(max(steps, 0) * GROWTH_STEP_M, 9), s.stale_max_growth_m)
        if self._grown is not None and self._grown[0] == grow:
            return self._grown[1]
        p = est.obstacle.position_at(t_stale)
        p = np.clip(p, [-100.0, -100.0, self._bottom], [100.0, 100.0, 20.0])  # the schema's
        shape = dict(self._shape)
        if self.cfg.shape == "sphere":
            shape["radius"] = min(self.cfg.radius + grow, 5.0)
            p[2] = max(p[2], shape["radius"])  # grown upwards from the floor
        else:
            z = max(float(p[2]) - grow, 0.0)
            extra = float(p[2]) - z + grow
            if self.cfg.shape == "cylinder":
                shape["radius"] = min(self.cfg.radius + grow, 5.0)
                shape["height"] = min(self.cfg.height + extra, 10.0)
            else:
                sx, sy, sz = self.cfg.size
                shape["size"] = (sx + 2 * grow, sy + 2 * grow, sz + extra)
            p[2] = z
        try:
            ob = Obstacle.model_validate({**shape, "position": tuple(float(c) for c in p)})
        except ValidationError:  # grown past the schema's bounds: kept as it was last seen
            ob = est.obstacle
        self._grown = (grow, ob)
        return ob

    def health(self, now: float) -> TrackHealth:
        state = self.state(now)
        est = self._est
        message = (f"{self._message} ({max(now - self._message_t, 0.0):.1f} s ago)"
                   if self._message else "")
        return TrackHealth(name=self.cfg.name, topic=self.topic, state=state, age_s=self.age(now),
                           rate_hz=est.rate_hz if est is not None and state == "ok" else 0.0,
                           received=self.received, rejected=self.rejected,
                           ballistic=bool(est is not None and est.ballistic and state == "ok"),
                           message=message)


class MocapTracks:
    """Every tracked obstacle, by pose topic; safe to feed from one thread (the bridge's event
    loop) and read from others (the control loop, routes)."""

    def __init__(self, settings: MocapSettings) -> None:
        self._lock = threading.Lock()
        self._tracks = {settings.topic_of(o): Track(o, settings) for o in settings.obstacles}

    @property
    def topics(self) -> list[str]:
        """The pose topics to subscribe to."""
        return list(self._tracks)

    def __bool__(self) -> bool:
        return bool(self._tracks)

    def __contains__(self, topic: object) -> bool:
        return topic in self._tracks

    def on_message(self, topic: str, msg: object, arrival: float) -> str:
        """Take a message published on ``topic`` (a ``geometry_msgs/PoseStamped`` as a dict),
        arrived at bridge time ``arrival`` (s). Returns '' when taken, else why not. Never
        raises."""
        track = self._tracks.get(topic)
        if track is None:
            return f"{topic} is not a tracked obstacle's topic"
        with self._lock:
            try:
                stamp, frame, p = msgs.parse_pose_stamped(msg)
            except ValueError as exc:
                return track.refuse(f"bad pose: {exc}", arrival)
            return track.on_pose(stamp, frame, p, arrival)

    def obstacles(self, now: float) -> tuple[Obstacle, ...]:
        """The tracked obstacles at bridge time ``now`` (s), missing ones left out."""
        with self._lock:
            obs = [t.obstacle(now) for t in self._tracks.values()]
        return tuple(o for o in obs if o is not None)

    def health(self, now: float) -> list[TrackHealth]:
        """Each track's health at bridge time ``now`` (s), in the settings' order."""
        with self._lock:
            return [t.health(now) for t in self._tracks.values()]

    def names(self) -> frozenset[str]:
        """The tracked obstacles' names."""
        return frozenset(t.cfg.name for t in self._tracks.values())


def _quadratic_curvature(us: list[float], zs: list[float]) -> float:
    """``c2`` of the least-squares ``z = c0 + c1 u + c2 u^2`` through ``(us, zs)``, ``us``
    centred (sum 0): the normal equations, solved by Cramer's rule."""
    n = len(us)
    s2 = sum(u * u for u in us)
    s3 = sum(u ** 3 for u in us)
    s4 = sum(u ** 4 for u in us)
    z0 = sum(zs)
    z1 = sum(u * z for u, z in zip(us, zs, strict=True))
    z2 = sum(u * u * z for u, z in zip(us, zs, strict=True))
    # | n  0  s2 | |c0|   |z0|
    # | 0  s2 s3 | |c1| = |z1|
    # | s2 s3 s4 | |c2|   |z2|
    det = n * (s2 * s4 - s3 * s3) + s2 * (-s2 * s2)
    if det == 0.0:
        return 0.0
    return (n * (s2 * z2 - s3 * z1) + s2 * (-s2 * z0)) / det
