"""A real ``sloshless serve`` killed with SIGKILL mid-goal and started again: the earlier goals
are listed, the active one aborted (``service restart``); the recording the kill cut off opens
(read up to its last whole chunk before the restart, recovered into a finished MCAP by it) and
holds the telemetry up to about 1 s before the kill."""

from __future__ import annotations

import io
import json
import os
import signal
import time
from pathlib import Path

import httpx
import pytest
from mcap.reader import make_reader

from sloshless.app.goal_store import RESTART_MESSAGE
from sloshless.sims.recording import is_finished, read_messages
from tests.app.helpers import free_port, kill_service, spawn_service, stop_service

pytestmark = pytest.mark.slow

FLUSH_S = 0.5  # the default: what a kill may lose, besides what was queued


class Serve:
    """``sloshless serve`` on the twin, baseline controller (no NMPC build), on a free port."""

    def __init__(self, data_dir: Path) -> None:
        port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("SLOSHLESS_")}
        env |= {"SLOSHLESS_DATA_DIR": str(data_dir), "SLOSHLESS_CONTROLLER": "baseline"}
        self.proc, self.tag = spawn_service(["serve", "--port", str(port), "--no-viewer"], env)
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        deadline = time.monotonic() + 120.0
        while True:
            assert self.proc.poll() is None, "serve exited:\n" + self.proc.stdout.read()
            try:
                if self.http.get("/api/health").status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, "service not ready"
            time.sleep(0.2)

    def wait_goal(self, gid: str, statuses: tuple[str, ...], timeout_s: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while (g := self.http.get(f"/api/goals/{gid}").json())["status"] not in statuses:
            assert time.monotonic() < deadline, f"goal {gid} still {g['status']}"
            time.sleep(0.05)
        return g

    def close(self, sig: int = signal.SIGTERM) -> None:
        self.http.close()
        stop_service(self.proc, self.tag, sig)


def test_sigkill_mid_goal_then_restart(tmp_path: Path) -> None:
    first = Serve(tmp_path)
    try:
        near = first.http.post("/api/goals", json={"position": [0.7, -0.14, 0.78]}).json()
        # the first goal waits, pending, while the NMPC is built (compiled, on a cold cache)
        assert first.wait_goal(near["id"], ("reached", "failed"),
                               timeout_s=300.0)["status"] == "reached"
        far = first.http.post("/api/goals", json={"position": [3.0, 0.3, 0.8]}).json()
        first.wait_goal(far["id"], ("active",))
        deadline = time.monotonic() + 30.0
        while (state := first.http.get("/api/state").json())["base"]["v"] < 0.2:
            assert time.monotonic() < deadline, "the robot never got going"
            time.sleep(0.05)
        time.sleep(1.0)
        t_last_seen = first.http.get("/api/state").json()["t"]  # robot clock, s
        kill_service(first.proc)  # the API and the loop process: the whole service crashes
        first.proc.wait(10)
    finally:
        first.close(signal.SIGKILL)
    assert state["goal"]["id"] == far["id"]

    (path,) = (tmp_path / "recordings").glob("*.mcap")
    assert not is_finished(path)  # cut off: no summary, no footer
    telemetry = [m.data for m in read_messages(path, topics=["/telemetry"])]
    print(f"telemetry recorded up to {t_last_seen - telemetry[-1]['t']:.3f} s before the last "
          f"frame seen before the kill")
    assert telemetry[-1]["t"] >= t_last_seen - 2 * FLUSH_S, (telemetry[-1]["t"], t_last_seen)
    assert telemetry[-1]["goal"] == {"id": far["id"], "status": "active"}

    second = Serve(tmp_path)
    try:
        goals = {g["id"]: g for g in second.http.get("/api/goals").json()}
        assert goals[near["id"]]["status"] == "reached"
        assert goals[far["id"]]["status"] == "aborted"
        assert goals[far["id"]]["message"] == RESTART_MESSAGE
        listing = second.http.get("/api/recordings").json()["recordings"]
        old = next(r for r in listing if r["id"] == path.stem)
        assert old["recovered"] and old["finished"] and not old["recording"]
        assert any(r["recording"] for r in listing if r["id"] != path.stem)
        data = second.http.get(f"/api/recordings/{path.stem}").content
        with io.BytesIO(data) as f:  # the plain mcap reader, with the summary's index
            reader = make_reader(f)
            assert reader.get_summary().statistics.message_count > 0
            frames = [m for _, ch, m in reader.iter_messages(topics=["/telemetry"])]
        last = json.loads(frames[-1].data)
        assert last["t"] >= t_last_seen - 2 * FLUSH_S
        goal_events = [json.loads(m.data) for _, _, m in
                       make_reader(io.BytesIO(data)).iter_messages(topics=["/goals"])]
        assert (far["id"], "active") in {(e["id"], e["status"]) for e in goal_events}
    finally:
        second.close()
