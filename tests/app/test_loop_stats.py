"""The loop's lateness since start: the histogram's bins, its percentiles, and windows taken as
the difference of two readings."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.app.loop_stats import (
    EDGES_MS,
    LoopStats,
    bin_of,
    histogram_difference,
    histogram_quantile,
)
from sloshless.app.schemas.health import LoopHealth, LoopTotals


def test_every_lateness_falls_in_the_bin_its_edges_bound() -> None:
    rng = np.random.default_rng(7)
    for v in 10.0 ** rng.uniform(-3.5, 6.5, 2000):
        i = bin_of(float(v))
        assert v <= EDGES_MS[i] or i == len(EDGES_MS) - 1
        assert i == 0 or v > EDGES_MS[i - 1]
    for i, edge in enumerate(EDGES_MS):  # a value on an edge belongs to that edge's bin
        assert bin_of(edge) == i
    assert bin_of(0.0) == 0 and bin_of(-1.0) == 0 and bin_of(float("nan")) == 0
    assert EDGES_MS[0] == 1e-3 and EDGES_MS[-1] == 1e6


def test_since_start_reports_every_tick() -> None:
    stats = LoopStats(period_s=0.01)
    late_ms = [0.0] * 50 + [0.5] * 45 + [3.0] * 4 + [25.0]  # 100 ticks, one overrun
    for k, v in enumerate(late_ms):
        stats.record(k * 0.01, v * 1e-3)
    tot = stats.since_start()
    assert tot["ticks"] == 100 and tot["overruns"] == 1
    assert tot["late_ms_max"] == pytest.approx(25.0)
    assert tot["late_ms_mean"] == pytest.approx(np.mean(late_ms))
    assert tot["late_ms_p50"] == EDGES_MS[0]  # half the ticks on time
    assert 3.0 <= tot["late_ms_p99"] <= 3.0 * 1.06  # the bin above 3 ms, within its width
    assert sum(b["count"] for b in tot["histogram"]) == 100
    assert [b["le_ms"] for b in tot["histogram"]] == sorted(b["le_ms"] for b in tot["histogram"])
    LoopTotals.model_validate(tot)  # what the runtime hands LoopHealth as it is


def test_a_window_is_the_difference_of_two_readings() -> None:
    stats = LoopStats(period_s=0.01)
    for k in range(200):
        stats.record(k * 0.01, 0.02)  # 20 ms late: a bad start
    before = [(b["le_ms"], b["count"]) for b in stats.since_start()["histogram"]]
    for k in range(200, 1200):
        stats.record(k * 0.01, 1e-4 * (k % 10))  # 0 to 0.9 ms late
    after_tot = stats.since_start()
    after = [(b["le_ms"], b["count"]) for b in after_tot["histogram"]]
    window = histogram_difference(after, before)
    assert sum(n for _, n in window) == 1000
    assert max(le for le, _ in window) < 1.0  # the bad start is not in the window
    assert 0.8 <= histogram_quantile(window, 0.99) <= 0.9 * 1.06
    assert after_tot["late_ms_p99"] >= 20.0  # since start it is
    with pytest.raises(ValueError, match="went down"):
        histogram_difference(before, after)


def test_a_quantile_is_capped_by_the_worst_tick_and_zero_when_empty() -> None:
    assert histogram_quantile([], 0.99) == 0.0
    (edge,) = [e for e in EDGES_MS if 2.0 < e < 2.12]
    assert histogram_quantile([(edge, 10)], 0.5) == edge
    assert histogram_quantile([(edge, 10)], 0.5, max_ms=2.05) == 2.05


def test_loop_health_without_figures_since_start_still_validates() -> None:
    h = LoopHealth(running=True, on_time=True, rate_hz=100.0, measured_hz=100.0,
                   late_ms_p95=0.1, late_ms_max=0.2, overruns=0, ticks=5)
    assert h.since_start.ticks == 0 and h.since_start.histogram == []
