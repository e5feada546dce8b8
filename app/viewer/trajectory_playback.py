"""A trajectory played in the 3D view, as the check sees it: a ghost of the robot follows the
check's replay (:func:`controller.trajectory_check.check_with_track`), its objects on the tray
and each liquid's free surface tilted as the check's pendulum has it, coloured by its spill
margin, as RViz's "planned path" display animates a MoveIt plan beside the robot.

The check's samples (500 Hz by default) are thinned to the view's rate. A frame's colour is the
least spill margin since the frame before, so a brush of the rim between two frames still shows
red. Time runs at ``speed`` times real time; at the end the ghost holds the last frame (the
water settling included) until it is played again, stopped, or loops.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from sloshless.app.viewer.scene import RobotNodes
from sloshless.controller.kinematics import rotation_to_quat_wxyz
from sloshless.controller.trajectory_check import CheckTrack


@dataclass(frozen=True)
class PlaybackFrames:
    """A :class:`CheckTrack` at the view's rate.

    Attributes:
        t: (F,) time of each frame from the trajectory's start, s.
        base: (F, 3) base ``(x, y, yaw)``, world, m and rad.
        q: (F, n_arm) arm joint angles, rad.
        tray_position: (F, 3) tray origin, world, m.
        tray_wxyz: (F, 4) tray orientation, world.
        liquids: object index of each liquid.
        normals: (L, F, 3) each liquid's free-surface normal, world.
        margins: (L, F) each liquid's least spill margin since the frame before.
        label: what is played (shown by the caller).
    """

    t: np.ndarray
    base: np.ndarray
    q: np.ndarray
    tray_position: np.ndarray
    tray_wxyz: np.ndarray
    liquids: tuple[int, ...]
    normals: np.ndarray
    margins: np.ndarray
    label: str = ""

    @classmethod
    def from_track(cls, track: CheckTrack, rate_hz: float, label: str = "") -> PlaybackFrames:
        """The track's samples nearest to ``rate_hz`` frames a second (its first and last
        always among them)."""
        t = track.t - track.t[0]
        n = max(2, int(np.floor(t[-1] * rate_hz)) + 1)
        idx = np.unique(np.append(np.searchsorted(t, np.arange(n) / rate_hz), t.size - 1))
        idx = np.minimum(idx, t.size - 1)
        R = track.tray_rotation[idx]
        margins = np.array([np.minimum.reduceat(m, np.append(0, idx[:-1] + 1))
                            for m in track.spill_margins]).reshape(len(track.liquids), idx.size)
        return cls(t=t[idx], base=track.base[idx], q=track.q[idx],
                   tray_position=track.tray_position[idx],
                   tray_wxyz=np.array([rotation_to_quat_wxyz(r) for r in R]),
                   liquids=track.liquids,
                   normals=np.einsum("fij,lfj->lfi", R, track.surface_normals[:, idx]),
                   margins=margins, label=label)

    @property
    def duration_s(self) -> float:
        """From the first frame to the last (the settling included), s."""
        return float(self.t[-1])

    def index_at(self, t: float) -> int:
        """The last frame at or before ``t`` (s from the start; clipped to the frames)."""
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 1))


@dataclass(frozen=True)
class Playing:
    """What a :class:`TrajectoryPlayer` plays.

    Attributes:
        frames: the frames.
        speed: times real time.
        loop: it starts again at the end.
        started: the clock's time at its start, s.
        verdict: the check's verdict on it (for whoever asks), if given.
    """

    frames: PlaybackFrames
    speed: float
    loop: bool
    started: float
    verdict: object = None


class TrajectoryPlayer:
    """Plays :class:`PlaybackFrames` on a ghost (:class:`RobotNodes`); :meth:`step` from the
    view's update thread, :meth:`play` and :meth:`stop` from any thread.

    Args:
        ghost: the ghost's nodes (hidden while nothing plays).
        clock: seconds, monotonic (tests pass their own).
    """

    def __init__(self, ghost: RobotNodes, clock=time.perf_counter) -> None:
        self.ghost = ghost
        self._clock = clock
        self._lock = threading.Lock()
        self._playing: Playing | None = None
        self._shown = -1

    def play(self, frames: PlaybackFrames, speed: float = 1.0, loop: bool = False,
             verdict: object = None) -> Playing:
        """Play ``frames`` from the start at ``speed`` times real time (looping if ``loop``),
        replacing what plays."""
        playing = Playing(frames, float(speed), bool(loop), self._clock(), verdict)
        with self._lock:
            self._playing, self._shown = playing, -1
        return playing

    def stop(self) -> None:
        """Hide the ghost (the next :meth:`step`)."""
        with self._lock:
            self._playing = None

    def status(self) -> tuple[Playing | None, float]:
        """What plays (None: nothing) and its time now, s from its start."""
        with self._lock:
            return self._playing, self._time(self._playing)

    def _time(self, p: Playing | None) -> float:
        if p is None:
            return 0.0
        t = (self._clock() - p.started) * p.speed
        d = p.frames.duration_s
        if p.loop and d > 0:
            return t % d
        return min(t, d)

    def step(self) -> None:
        """Show the frame of now (batch the call in ``server.atomic()``)."""
        p, t = self.status()
        if p is None:
            if self.ghost.visible:
                self.ghost.visible = False
            self._shown = -1
            return
        f = p.frames
        k = f.index_at(t)
        if k == self._shown:
            return
        g = self.ghost
        g.place_robot(tuple(f.base[k]), f.q[k], f.tray_position[k], f.tray_wxyz[k])
        water = {obj: (f.normals[i, k], float(f.margins[i, k]))
                 for i, obj in enumerate(f.liquids)}
        for j in range(len(g.objects)):
            normal, margin = water.get(j, (None, None))
            g.place_on_tray(j, f.tray_position[k], f.tray_wxyz[k], normal, margin)
        if not g.visible:
            g.visible = True
        self._shown = k
