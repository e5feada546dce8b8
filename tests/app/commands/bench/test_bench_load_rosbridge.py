"""``sloshless bench load`` over rosbridge: the service drives the project's rosbridge peer as the
robot (it integrates the commands it receives) under REST, WebSocket and CPU load. The goals are
reached, the commands go out at the control rate (never faster: no backlog burst) and the
watchdog never trips. The bench runs in a process of its own, as a user runs it, so that its
clients do not share the peer's interpreter."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sloshless.controller.robot_description import default_robot_description
from tests.app.rosbridge_peer import RosbridgePeer

pytestmark = pytest.mark.slow

SECONDS = 15.0


@pytest.fixture
def robot():
    """The peer as a robot at home at the world's origin: its state follows the commands. Its
    thread is a real-time task where permitted: it stands for the robot's own driver, which the
    load on the service's machine does not starve."""
    peer = RosbridgePeer().start()
    with contextlib.suppress(OSError):
        os.sched_setscheduler(peer._thread.native_id, os.SCHED_FIFO, os.sched_param(60))
    robot_file = default_robot_description()
    peer.q, peer.dq = list(robot_file.home), [0.0] * robot_file.n_arm
    peer.pose, peer.twist = (0.0, 0.0, 0.0), (0.0, 0.0)
    peer.integrate = True
    yield peer
    peer.stop()


def test_goals_are_reached_over_rosbridge_under_load_at_the_control_rate(robot) -> None:
    env = {**os.environ, "SLOSHLESS_BRIDGE": "rosbridge", "SLOSHLESS_ROSBRIDGE__URL": robot.url}
    run = subprocess.run(
        [sys.executable, "-c", "from sloshless.app.cli import main; raise SystemExit(main())",
         "bench", "load", "--json", "--no-progress", "--seconds", str(SECONDS),
         "--rest-clients", "4", "--ws-clients", "20", "--hogs", "1", "--sample-s", "1"],
        env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout)
    goals = out["goals"]
    assert goals["reached"] >= 2, goals
    assert goals["aborted"] == goals["failed"] == goals["error"] == 0, [
        g for g in goals["list"] if g["status"] != "reached"]
    assert out["watchdog_trips"] == 0 and out["bridge_not_ok_samples"] == 0, out["faults"]
    # the commands as the robot got them: one per tick, at 100 Hz over the run, never a burst
    stamps = np.array(robot.arrivals("publish", "/cmd_vel"))
    assert stamps.size > 100 * SECONDS
    span = stamps[-1] - stamps[0]
    rate = (stamps.size - 1) / span
    # (the lower bound is loose: a loaded test machine delays ticks, 84.6 Hz in one full run of
    # the suite on the 2-core VM, 77.0 in another; the figure under the load is `bench
    # load`'s to report)
    assert 75.0 <= rate <= 101.0, f"{rate:.1f} commands/s"
    per_10ms = np.bincount(((stamps - stamps[0]) / 0.01).astype(int))
    # never a backlog sent at once (bins of 4 and more, often, before the writer sent only the
    # newest command per topic). These are arrival times at the peer, which shares the 2 cores
    # with the CPU hog: a late tick and the next one on time put 3 in a 10 ms bin now and then
    # (2 bins of 1,985 in one cold full run), and the peer's own delay once put 4 (1 bin of
    # 2,085, none of 3, in another)
    assert per_10ms.max() <= 4 and np.mean(per_10ms >= 3) <= 0.005, np.bincount(per_10ms)
