"""``/api/health``: the loop, the bridge, motion capture, the 3D view and the controllers."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from sloshless.app.schemas.base import (
    Response,
)


class LateBin(Response):
    """One bin of the loop's lateness histogram (:mod:`app.loop_stats`: 40 logarithmic bins per
    decade from 1 µs to 1000 s)."""

    le_ms: float = Field(description="upper edge: ticks late by at most this (and more than the "
                         "bin below's edge), ms")
    count: int = Field(description="ticks in the bin")


class LoopTotals(Response):
    """The loop's lateness over every tick since start. Two readings subtract bin by bin into
    the histogram of the time between them (``app.loop_stats.histogram_difference``)."""

    ticks: int = Field(0, description="ticks since start")
    overruns: int = Field(0, description="ticks since start late by a period or more")
    late_ms_p50: float = Field(0.0, description="median lateness since start (the upper edge of "
                               "its histogram bin: at most 6 % above), ms")
    late_ms_p99: float = Field(0.0, description="99th percentile lateness since start (the "
                               "upper edge of its histogram bin), ms")
    late_ms_max: float = Field(0.0, description="worst lateness since start, ms")
    late_ms_mean: float = Field(0.0, description="mean lateness since start, ms")
    histogram: list[LateBin] = Field(default_factory=list, description="the bins not empty, "
                                     "lowest first")


class LoopHealth(Response):
    """The fixed-rate control loop."""

    running: bool
    on_time: bool = Field(description="no tick in the last second was late by a period or more")
    rate_hz: float = Field(description="target rate, Hz")
    measured_hz: float = Field(description="ticks per second over the last second, Hz")
    late_ms_p95: float = Field(description="95th percentile tick lateness over the last second, "
                               "ms")
    late_ms_max: float = Field(description="worst lateness over the last second, ms")
    overruns: int = Field(description="ticks since start that were late by a period or more")
    ticks: int
    since_start: LoopTotals = Field(default_factory=LoopTotals, description="lateness over "
                                    "every tick since start")
    scheduling: Literal["fifo", "other"] = Field(
        "other", description="how the loop's thread is scheduled: fifo (SCHED_FIFO, a "
        "real-time task) or other (an ordinary task at its niceness)")


class BridgeHealth(Response):
    """The robot bridge."""

    name: str
    connected: bool
    ok: bool = Field(description="state fresh and the watchdog not tripped")
    message: str = ""


class TrackHealth(Response):
    """One obstacle tracked by motion capture (``rosbridge.mocap.obstacles``)."""

    name: str
    topic: str
    state: Literal["ok", "stale", "missing"] = Field(
        description="ok: a pose within stale_s; stale: kept where it was, growing; missing: no "
        "pose yet (not an obstacle: its place is unknown)")
    age_s: float | None = Field(None, description="age of the last pose by its header stamp "
                                "(on this machine's clock), s; None: none yet")
    rate_hz: float = Field(0.0, description="poses per second over the fit window (by stamp), "
                           "0 unless ok, Hz")
    received: int = Field(0, description="poses taken")
    rejected: int = Field(0, description="poses refused (not readable, not finite, another "
                          "frame, out of order, a jump)")
    ballistic: bool = Field(False, description="flying: its fitted vertical acceleration is -g")
    message: str = Field("", description="why the last refused pose was refused")


class ViewerHealth(Response):
    """The viser 3D view."""

    enabled: bool
    port: int | None = None
    measured_hz: float = Field(0.0, description="scene updates per second, Hz")


class ControllerAvailability(Response):
    """Whether a controller can be used here."""

    name: str
    available: bool
    reason: str = ""


class HealthResponse(Response):
    """``GET /api/health``: liveness and whether the loop runs on time."""

    status: Literal["ok", "degraded"]
    loop: LoopHealth
    bridge: BridgeHealth
    viewer: ViewerHealth
    estop: bool
    default_controller: str
    controllers: list[ControllerAvailability]
    auth: bool = Field(description="a token is required for commands and telemetry")
    mocap: list[TrackHealth] = Field(default_factory=list, description="motion-capture "
                                     "tracks of obstacles (rosbridge bridge); a stale or missing "
                                     "one makes the status degraded")


