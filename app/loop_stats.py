"""Timing of the fixed-rate control loop: how late each tick started, over a sliding window and
since start.

Since start, lateness goes into a fixed-bin histogram: :data:`BINS_PER_DECADE` logarithmic bins
per decade from :data:`FIRST_EDGE_MS` (1 µs) to :data:`LAST_EDGE_MS` (1000 s), each bin named by
its upper edge ``le_ms`` (a tick late by ``v`` ms counts in the first bin with ``v <= le_ms``;
the first bin also holds the ticks on time, the last everything beyond). A percentile read from
it is the upper edge of the bin it falls in (at most 6 % above the true value), never above the
worst tick. Two histograms of the same service subtract into the histogram of the time between
them (:func:`histogram_difference`), so a client can measure any window without a reset.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque
from collections.abc import Iterable, Mapping

import numpy as np

#: Logarithmic bins per decade of lateness (bin width 10^(1/40) - 1 = 5.9 %).
BINS_PER_DECADE = 40
#: Upper edge of the first bin (which also holds the ticks on time), ms.
FIRST_EDGE_MS = 1e-3
#: Upper edge of the last bin (which also holds anything later), ms.
LAST_EDGE_MS = 1e6
_N_BINS = BINS_PER_DECADE * round(math.log10(LAST_EDGE_MS / FIRST_EDGE_MS)) + 1
#: The bins' upper edges, ms (6 significant digits, as JSON carries them).
EDGES_MS: tuple[float, ...] = tuple(
    float(f"{FIRST_EDGE_MS * 10.0 ** (i / BINS_PER_DECADE):.6g}") for i in range(_N_BINS))


def bin_of(late_ms: float) -> int:
    """Index of the bin that holds a lateness of ``late_ms`` (ms; <= 0 is on time)."""
    if not late_ms > FIRST_EDGE_MS:  # on time, or nan
        return 0
    return min(bisect.bisect_left(EDGES_MS, late_ms), _N_BINS - 1)


def histogram_quantile(bins: Iterable[tuple[float, int]], q: float,
                       max_ms: float | None = None) -> float:
    """The ``q`` quantile (0..1) of a lateness histogram, ms: the upper edge of the bin where
    the cumulative count reaches ``q`` of the total (capped at ``max_ms``, the worst tick, when
    given); 0 for an empty one.

    Args:
        bins: ``(le_ms, count)`` pairs in any order (empty bins may be left out).
        q: quantile, 0..1.
        max_ms: the worst lateness the histogram holds, ms (None: not known).
    """
    pairs = sorted((float(le), int(n)) for le, n in bins if n > 0)
    total = sum(n for _, n in pairs)
    if total == 0:
        return 0.0
    need = q * total
    acc = 0
    edge = pairs[-1][0]
    for le, n in pairs:
        acc += n
        if acc >= need:
            edge = le
            break
    return min(edge, max_ms) if max_ms is not None else edge


def histogram_difference(later: Iterable[tuple[float, int]],
                         earlier: Iterable[tuple[float, int]]) -> list[tuple[float, int]]:
    """``later - earlier``, bin by bin: the ticks between two readings of the same histogram,
    as ``(le_ms, count)`` pairs of the bins not empty, in order.

    Raises:
        ValueError: a bin of ``earlier`` holds more than ``later``'s (not the same service, or
            not in that order).
    """
    before: Mapping[float, int] = {float(le): int(n) for le, n in earlier}
    after = {float(le): int(n) for le, n in later}
    out = []
    for le in sorted(set(before) | set(after)):
        d = after.get(le, 0) - before.get(le, 0)
        if d < 0:
            raise ValueError(f"the bin le_ms={le} went down ({before[le]} -> {after.get(le, 0)})"
                             ": not two readings of one histogram, in order")
        if d:
            out.append((le, d))
    return out


class LoopStats:
    """Lateness of ticks over the last ``window_s`` of wall time, and since start.

    A tick is *late* by ``start - deadline`` (s); an *overrun* is a tick late by a whole period or
    more (the loop then skips the missed deadlines instead of bursting to catch up).

    Args:
        period_s: control period, s.
        window_s: sliding window, s.
    """

    def __init__(self, period_s: float, window_s: float = 1.0) -> None:
        self.period_s = period_s
        self.window_s = window_s
        self._lock = threading.Lock()
        self._ticks: deque[tuple[float, float]] = deque()  # (wall time, lateness s)
        self._hist = [0] * _N_BINS
        self._late_sum_s = 0.0
        self._late_max_s = 0.0
        self.overruns = 0
        self.count = 0
        self.last_late_s = 0.0

    def record(self, now: float, late_s: float) -> None:
        """One tick started at ``now`` (s, the loop's clock), late by ``late_s`` (s, >= 0)."""
        i = bin_of(late_s * 1e3)
        with self._lock:
            self._ticks.append((now, late_s))
            while self._ticks and self._ticks[0][0] < now - self.window_s:
                self._ticks.popleft()
            self.count += 1
            self.last_late_s = late_s
            self._hist[i] += 1
            self._late_sum_s += late_s
            self._late_max_s = max(self._late_max_s, late_s)
            if late_s >= self.period_s:
                self.overruns += 1

    def summary(self, now: float) -> dict[str, float | int | bool]:
        """``measured_hz``, ``late_ms_p95``, ``late_ms_max``, ``on_time`` over the window."""
        with self._lock:
            recent = [late for t, late in self._ticks if t >= now - self.window_s]
        if not recent:
            return {"measured_hz": 0.0, "late_ms_p95": 0.0, "late_ms_max": 0.0, "on_time": False}
        arr = np.asarray(recent) * 1e3
        return {
            "measured_hz": len(recent) / self.window_s,
            "late_ms_p95": float(np.percentile(arr, 95)),
            "late_ms_max": float(arr.max()),
            "on_time": bool(arr.max() < self.period_s * 1e3),
        }

    def since_start(self) -> dict[str, object]:
        """Every tick since start: ``ticks``, ``overruns``, lateness ``late_ms_p50``,
        ``late_ms_p99`` (from the histogram), ``late_ms_max``, ``late_ms_mean`` (exact), and
        ``histogram``: the bins not empty, in order, as ``{"le_ms", "count"}`` (the fields of
        :class:`app.schemas.health.LoopTotals`)."""
        with self._lock:
            hist = [(EDGES_MS[i], n) for i, n in enumerate(self._hist) if n]
            count, overruns = self.count, self.overruns
            late_sum_ms, max_ms = self._late_sum_s * 1e3, self._late_max_s * 1e3
        return {
            "ticks": count, "overruns": overruns,
            "late_ms_p50": histogram_quantile(hist, 0.50, max_ms),
            "late_ms_p99": histogram_quantile(hist, 0.99, max_ms),
            "late_ms_max": max_ms,
            "late_ms_mean": late_sum_ms / count if count else 0.0,
            "histogram": [{"le_ms": le, "count": n} for le, n in hist],
        }
