"""A fixed-length history of the plotted telemetry signals."""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from sloshless.app.schemas import TelemetryFrame

#: Plotted signals: key -> (label, unit).
SIGNALS: dict[str, tuple[str, str]] = {
    "slosh_deg": ("largest slosh angle", "deg"),
    "spill_margin": ("smallest spill margin", "1"),
    "tray_speed": ("tray speed", "m/s"),
    "solve_ms": ("solve time", "ms"),
}


class History:
    """The last ``length`` samples of each signal, with their times (s)."""

    def __init__(self, length: int) -> None:
        self._lock = threading.Lock()
        self.t: deque[float] = deque(maxlen=length)
        self.values: dict[str, deque[float]] = {k: deque(maxlen=length) for k in SIGNALS}

    def add(self, frame: TelemetryFrame) -> None:
        waters = [o.water for o in frame.objects if o.water is not None]
        if not waters and frame.water is not None:
            waters = [frame.water]
        sample = {
            "slosh_deg": max((w.slosh_deg for w in waters), default=float("nan")),
            "spill_margin": min((w.spill_margin for w in waters), default=float("nan")),
            "tray_speed": frame.tray.speed_mps,
            "solve_ms": frame.controller.solve_ms,
        }
        with self._lock:
            if self.t and frame.t < self.t[-1]:  # the twin was reset: start afresh
                self.clear_locked()
            self.t.append(frame.t)
            for k, v in sample.items():
                self.values[k].append(v)

    def clear_locked(self) -> None:
        self.t.clear()
        for d in self.values.values():
            d.clear()

    def arrays(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, values)`` of one signal (at least two samples, for uPlot)."""
        with self._lock:
            t = np.array(self.t, float)
            v = np.array(self.values[key], float)
        if t.size < 2:
            return np.array([0.0, 1e-3]), np.zeros(2)
        return t, v
