"""``bench load``'s pieces beside the service: the targets, the loop over a window, the
recordings against their limits, the faults recorded, the goal history, /proc and the hogs."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from sloshless.app.goal_store import GoalStore
from sloshless.app.load_probe import (
    Hogs,
    check_history,
    history_integrity,
    loop_window,
    missed_targets,
    process_tree,
    recorded_faults,
    recordings_summary,
    recordings_usage,
    resources,
)
from sloshless.app.loop_stats import LoopStats
from sloshless.app.schemas import GoalResponse
from sloshless.sims.record_messages import FAULTS, FaultMsg, declare_event_channels
from sloshless.sims.recording import McapRecorder


def _report(**over) -> dict:
    """A bench load report meeting every target; ``over`` replaces sections' fields."""
    rep = {
        "loop": {"late_ms_p99": 0.8, "overruns": 0},
        "goals": {"aborted": 0},
        "rest": {"latency_ms_p99": 12.0},
        "service": {"rss_growth_percent": 1.0, "threads_start": 20, "threads_end": 20,
                    "fds_start": 50, "fds_end": 51},
        "recordings": {"within_limits": True, "largest_file_bytes": 10, "bytes_max": 10,
                       "stalled_samples": 0},
        "history": {"consistent": True, "integrity": "ok", "missing": [], "mismatched": [],
                    "unfinished": []},
    }
    for key, fields in over.items():
        rep[key] = rep[key] | fields
    return rep


def test_a_report_within_the_targets_misses_none() -> None:
    assert missed_targets(_report(), soak=True) == []


@pytest.mark.parametrize(("section", "fields", "named"), [
    ("loop", {"late_ms_p99": 2.5}, "loop lateness p99 2.50 ms > 2 ms"),
    ("loop", {"overruns": 3}, "3 overruns"),
    ("goals", {"aborted": 1}, "1 aborted goals"),
    ("rest", {"latency_ms_p99": 135.0}, "REST p99 135.0 ms > 50 ms"),
    ("rest", {"latency_ms_p99": None}, "REST p99 not measured"),
])
def test_each_load_target_missed_is_named(section, fields, named) -> None:
    (miss,) = missed_targets(_report(**{section: fields}), soak=False)
    assert miss.startswith(named)


@pytest.mark.parametrize(("section", "fields", "named"), [
    ("service", {"rss_growth_percent": 5.0}, "resident memory grew 5.0 %"),
    ("service", {"threads_end": 23}, "threads 20 -> 23"),
    ("service", {"fds_end": 59}, "open files 50 -> 59"),
    ("recordings", {"within_limits": False}, "recordings beyond their limits"),
    ("recordings", {"stalled_samples": 2}, "the recording stopped growing (2 samples)"),
    ("history", {"consistent": False, "missing": ["g3"]}, "goal history not consistent"),
])
def test_the_soak_targets_count_only_in_a_soak(section, fields, named) -> None:
    rep = _report(**{section: fields})
    assert missed_targets(rep, soak=False) == []
    (miss,) = missed_targets(rep, soak=True)
    assert named in miss


def _health(stats: LoopStats) -> dict:
    return {"rate_hz": 100.0, "since_start": stats.since_start()}


def test_the_loop_over_a_window_leaves_out_what_came_before() -> None:
    stats = LoopStats(period_s=0.01)
    for k in range(100):  # a slow start: 30 ms late, every tick an overrun
        stats.record(k * 0.01, 0.03)
    first = _health(stats)
    for k in range(100, 600):
        stats.record(k * 0.01, 2e-4 if k % 50 else 1.5e-3)  # 0.2 ms, every 50th 1.5 ms
    w = loop_window(first, _health(stats), elapsed_s=5.0)
    assert w["ticks"] == 500 and w["overruns"] == 0 and w["measured_hz"] == 100.0
    assert 0.2 <= w["late_ms_p50"] <= 0.2 * 1.06
    assert 1.5 <= w["late_ms_max"] <= 1.5 * 1.06  # the window's worst, not the start's 30 ms
    assert w["late_ms_mean"] == pytest.approx((490 * 0.2 + 10 * 1.5) / 500)
    assert w["target_hz"] == 100.0


def _usage(total: int, largest: int, names: list[str], t_s: float = 0.0) -> dict:
    return {"bytes": total, "files": len(names), "largest_bytes": largest, "names": names,
            "t_s": t_s}


def test_recordings_within_and_beyond_their_limits() -> None:
    mb = 1_000_000
    samples = [_usage(1 * mb, 1 * mb, ["a"], 5.0), _usage(5 * mb, 2 * mb, ["a", "b", "c"], 10.0)]
    end = _usage(4 * mb, 2 * mb, ["b", "c"])
    s = recordings_summary(samples, end, max_file_bytes=2 * mb, max_total_bytes=4 * mb)
    assert s["within_limits"] and s["files_written"] == 3 and s["files_deleted"] == 1
    assert s["bytes_max"] == 5 * mb and s["files_end"] == 2 and s["stalled_samples"] == 0
    over = recordings_summary([*samples, _usage(9 * mb, 2 * mb, ["b", "c", "d"], 15.0)], end,
                              max_file_bytes=2 * mb, max_total_bytes=4 * mb)
    assert not over["within_limits"]  # more than the total and the file being written
    big = recordings_summary([_usage(4 * mb, 4 * mb, ["a"])], end, max_file_bytes=2 * mb,
                             max_total_bytes=4 * mb)
    assert not big["within_limits"]  # one file not split


def test_a_recording_that_stops_growing_is_a_stall() -> None:
    same = ["a", "b"]
    samples = [_usage(100, 60, same, 5.0), _usage(100, 60, same, 5.5),  # too close to tell
               _usage(200, 160, same, 10.0), _usage(200, 160, same, 15.0),
               _usage(200, 160, same, 20.0)]
    s = recordings_summary(samples, _usage(220, 180, same), max_file_bytes=10_000,
                           max_total_bytes=10_000)
    assert s["stalled_samples"] == 2 and s["within_limits"]


def test_recorded_faults_counts_onsets_and_watchdog_trips(tmp_path) -> None:
    rec = McapRecorder(tmp_path / "run.mcap")
    declare_event_channels(rec)
    for t, active, msg in [(1.0, True, "watchdog: /joint_states silent for 0.12 s"),
                           (1.5, False, "watchdog: /joint_states silent for 0.12 s"),
                           (2.0, True, "control loop error: ValueError: x"),
                           (3.0, True, "Watchdog: control loop stalled for 0.10 s")]:
        source = "loop" if "error" in msg else "bridge"
        rec.log(FAULTS, FaultMsg(t=t, active=active, source=source, message=msg),
                int(t * 1e9))
    rec.close()
    (tmp_path / "notes.txt").write_text("not a recording")
    f = recorded_faults(tmp_path)
    assert f["files"] == 1 and f["onsets"] == {"bridge": 2, "loop": 1}
    assert f["watchdog_trips"] == 2 and len(f["messages"]) == 3
    assert recordings_usage(tmp_path)["files"] == 1


def _goal(goal_id: str, status: str) -> GoalResponse:
    return GoalResponse(id=goal_id, status=status, position=[1.0, 0.0, 0.8], yaw=0.0,
                        controller="baseline", queue=False, timeout_s=30.0, created_t=0.0)


def test_the_history_against_what_the_bench_saw(tmp_path) -> None:
    db = tmp_path / "sloshless.db"
    assert history_integrity(db) == "missing"
    store = GoalStore(db, run="r1")
    for gid, status in [("g1", "active"), ("g1", "reached"), ("g2", "aborted"),
                        ("g3", "active")]:
        store.save_goal(_goal(gid, status))
    store.close()
    ok = check_history(db, {"g1": "reached", "g2": "aborted"})
    assert ok["integrity"] == "ok" and ok["goals"] == 3 and ok["unfinished"] == ["g3"]
    assert not ok["consistent"]  # g3 was left active
    bad = check_history(db, {"g1": "failed", "g9": "reached"})
    assert bad["missing"] == ["g9"]
    assert bad["mismatched"] == [{"id": "g1", "bench": "failed", "history": "reached"}]
    other = tmp_path / "other.db"
    other.write_bytes(b"not a database" * 100)
    assert history_integrity(other).startswith("error")


def test_resources_sum_a_process_and_its_children() -> None:
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        assert child.pid in process_tree(os.getpid())
        alone = resources(child.pid)
        both = resources(os.getpid())
        assert alone["processes"] == 1 and alone["threads"] >= 1 and alone["rss_mib"] > 1
        assert both["processes"] >= 2 and both["rss_mib"] > alone["rss_mib"]
        assert both["fds"] > alone["fds"] >= 3
    finally:
        child.kill()
        child.wait()


def test_hogs_run_until_stopped() -> None:
    hogs = Hogs(1)
    hogs.start()
    try:
        assert len(process_tree(os.getpid())) >= 2
        (proc,) = hogs._procs
        assert proc.is_alive()
    finally:
        hogs.stop()
    deadline = time.monotonic() + 5.0
    while proc.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not proc.is_alive() and hogs._procs == []
