"""What the service tells the world about each tick: the latest telemetry frame, the frames at the
telemetry rate to their listeners (the WebSocket, the viewer), and the records (MCAP recording,
the goal and e-stop database).

The loop only hands things over here: frames are built once per tick and encoded once per
telemetry period, listeners must only queue them, and the recorder and the database queue to
their own writer threads.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from sloshless.app.goal_store import GoalStore
from sloshless.app.schemas import GoalResponse, TelemetryFrame
from sloshless.app.telemetry import EncodedFrame
from sloshless.controller.interface import Command
from sloshless.sims import record_messages as topics
from sloshless.sims.recording import McapRecorder, model_schema

log = logging.getLogger(__name__)


class Listeners:
    """Functions to call with each telemetry packet: subscribed and unsubscribed from any
    thread, called on the publishing one (each must only hand the packet on; one that raises
    is logged, the others still called)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._fns: list[Callable] = []

    def subscribe(self, listener: Callable) -> Callable[[], None]:
        """Add ``listener``; returns the function that removes it."""
        with self._lock:
            self._fns = [*self._fns, listener]

        def unsubscribe() -> None:
            with self._lock:
                self._fns = [f for f in self._fns if f is not listener]

        return unsubscribe

    def notify(self, packet: object) -> None:
        for listener in self._fns:
            try:
                listener(packet)
            except Exception:
                log.exception("telemetry listener")


class Publisher:
    """Frames and records of one service run.

    Args:
        telemetry_hz: frames a second to the listeners and the recording.
        control_period_s: the loop's period, s.
        store: the goal and e-stop database, if any.
    """

    def __init__(self, telemetry_hz: float, control_period_s: float,
                 store: GoalStore | None = None) -> None:
        self.store = store
        self.recorder: McapRecorder | None = None
        self._lock = threading.Lock()
        self._frame: TelemetryFrame | None = None
        self._packet: EncodedFrame | None = None
        self._listeners = Listeners()
        self._period_s = 1.0 / telemetry_hz
        self._control_period_s = control_period_s
        self._next_packet = 0.0  # perf_counter time of the next telemetry frame: the first tick
        self._fault_noted = ""
        self._fault_source = ""

    # ----------------------------------------------------------------- frames
    def latest_frame(self) -> TelemetryFrame | None:
        with self._lock:
            return self._frame

    def latest_packet(self) -> EncodedFrame | None:
        """The latest frame published at the telemetry rate (with its JSON, encoded once)."""
        with self._lock:
            return self._packet

    def subscribe(self, listener: Callable[[EncodedFrame], None]) -> Callable[[], None]:
        """Call ``listener`` (on the loop thread: it must only hand the packet on) with each
        frame published at the telemetry rate; returns the function that unsubscribes."""
        return self._listeners.subscribe(listener)

    def publish(self, frame: TelemetryFrame) -> None:
        """This tick's frame: the latest; at the telemetry rate of wall time also to the
        listeners and the recording (a tick within half a control period of the due time counts,
        so the loop's jitter does not alias 50 Hz from 100 Hz down)."""
        now = time.perf_counter()
        packet = None
        if now >= self._next_packet - 0.5 * self._control_period_s:
            self._next_packet = max(self._next_packet + self._period_s, now)
            packet = EncodedFrame(frame)
        with self._lock:
            self._frame = frame
            if packet is not None:
                self._packet = packet
        if packet is None:
            return
        self._listeners.notify(packet)
        if self.recorder is not None:
            now_ns = time.time_ns()
            self.record(topics.TELEMETRY, packet.data, now_ns)
            if frame.predicted_tray_path:  # stamped with the log time, as the /tf it is drawn in
                path = frame.predicted_tray_path
                self.record(topics.PREDICTED_PATH, lambda: topics.plan_message(now_ns, path),
                            now_ns)

    # ----------------------------------------------------------------- records
    def start_recording(self, recorder: McapRecorder) -> None:
        """Record from now on: telemetry frames and the event channels."""
        self.recorder = recorder
        recorder.add_channel(topics.TELEMETRY, "sloshless.TelemetryFrame",
                             model_schema(TelemetryFrame))
        topics.declare_event_channels(recorder)

    def record(self, topic: str, message, t_ns: int | None = None) -> None:
        rec = self.recorder
        if rec is not None:
            rec.log(topic, message, time.time_ns() if t_ns is None else t_ns)

    def command(self, t: float, cmd: Command, source: str) -> None:
        """A command sent at robot time ``t`` (s) and who gave it."""
        if self.recorder is not None:
            sent = Command(cmd.v, cmd.omega, np.array(cmd.dq, float))  # the controller's may
            self.record(topics.COMMANDS, lambda: topics.command_msg(t, sent, source))  # reuse it

    def goal_changed(self, goal: GoalResponse) -> None:
        """The goal book's listener (its lock held): queue the change for the database and the
        recording."""
        if self.store is not None:
            self.store.save_goal(goal)
        self.record(topics.GOALS, lambda: topics.GoalEventMsg(
            t=goal.finished_t if goal.finished_t is not None else
            (goal.started_t if goal.started_t is not None else goal.created_t),
            id=goal.id, status=goal.status, reason=goal.reason, message=goal.message,
            position=goal.position, yaw=goal.yaw, controller=goal.controller))

    def estop_event(self, engaged: bool, reason: str, t: float) -> None:
        if self.store is not None:
            self.store.add_estop(engaged, reason, t)
        self.record(topics.ESTOP, topics.EstopMsg(t=t, engaged=engaged, reason=reason))

    def note_fault(self, source: str, message: str, t: float) -> None:
        """Record a fault when it appears, changes or clears (not every tick)."""
        if message == self._fault_noted:
            return
        if not message:  # cleared: say what cleared
            source, message_cleared = self._fault_source, self._fault_noted
        else:
            self._fault_source, message_cleared = source, ""
        self._fault_noted = message
        self.record(topics.FAULTS, topics.FaultMsg(t=t, active=bool(message), source=source,
                                                   message=message or message_cleared))
