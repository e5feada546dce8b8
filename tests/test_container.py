"""The image, built and run for real with the container engine there is (docker, else podman):
it starts, answers /api/health, serves the API with its token, records into its /data volume,
and stops cleanly on SIGTERM.

Skipped, with the reason, where no engine is usable (none installed, or ``<engine> info``
fails: no daemon) or where the base image cannot be had (not present and the pull fails: its
registry is not reachable). ``SLOSHLESS_IMAGE_BASE`` names another Python 3.11 base image
(passed as the BASE_IMAGE build argument). The build downloads the dependencies from the package
registries: minutes the first time, cached after that.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
TAG = "localhost/sloshless:test"
TOKEN = "container-test-token"
BASE = os.environ.get("SLOSHLESS_IMAGE_BASE", "python:3.11-slim")


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1].strip() if lines else "(no output)"


def _engine() -> tuple[str | None, str]:
    """The first usable engine, or None and why none is."""
    why = []
    for name in ("docker", "podman"):
        exe = shutil.which(name)
        if exe is None:
            why.append(f"{name} is not installed")
            continue
        try:
            r = subprocess.run([exe, "info"], capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            why.append(f"`{name} info` did not answer within 60 s")
            continue
        if r.returncode == 0:
            return exe, ""
        why.append(f"`{name} info` fails: {_last_line(r.stderr or r.stdout)}")
    return None, "no usable container engine: " + "; ".join(why)


def _run(*args: str, timeout: float = 120.0, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(list(args), capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        raise AssertionError(f"{' '.join(args[:3])}... failed ({r.returncode}):\n"
                             f"{(r.stdout + r.stderr)[-4000:]}")
    return r


@pytest.fixture(scope="module")
def engine() -> str:
    exe, why = _engine()
    if exe is None:
        pytest.skip(why)
    if _run(exe, "image", "inspect", BASE, check=False).returncode != 0:
        pulled = _run(exe, "pull", BASE, timeout=600, check=False)
        if pulled.returncode != 0:
            pytest.skip(f"the base image {BASE} is not here and cannot be pulled "
                        f"({_last_line(pulled.stderr)}); set SLOSHLESS_IMAGE_BASE to a local "
                        f"Python 3.11 image")
    return exe


def test_the_image_builds_runs_and_stops(engine: str) -> None:
    _run(engine, "build", "-t", TAG, "--build-arg", f"BASE_IMAGE={BASE}", str(ROOT),
         timeout=3600)
    cid = _run(engine, "run", "-d", "-p", "127.0.0.1::8000", "-e", f"SLOSHLESS_TOKEN={TOKEN}",
               TAG).stdout.strip()
    try:
        port = _run(engine, "port", cid, "8000").stdout.strip().splitlines()[0].rsplit(":", 1)[1]
        http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0,
                            headers={"Authorization": f"Bearer {TOKEN}"})
        deadline = time.monotonic() + 180.0
        while True:
            try:
                health = http.get("/api/health")
                if health.status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            state = _run(engine, "inspect", "-f", "{{.State.Running}}", cid).stdout.strip()
            assert state == "true", _run(engine, "logs", cid, check=False).stderr[-4000:]
            assert time.monotonic() < deadline, "the container never answered /api/health"
            time.sleep(1.0)
        assert health.json()["auth"] is True
        assert httpx.get(f"http://127.0.0.1:{port}/api/goals").status_code == 401
        recordings = http.get("/api/recordings").json()["recordings"]
        assert [r["recording"] for r in recordings] == [True]  # into the /data volume
        r = http.post("/api/goals", json={"position": [0.7, -0.14, 0.78],
                                          "controller": "baseline"})
        assert r.status_code == 201, r.text
        http.close()
        stopped = _run(engine, "stop", "-t", "30", cid, timeout=60)
        assert stopped.returncode == 0
        code = _run(engine, "inspect", "-f", "{{.State.ExitCode}}", cid).stdout.strip()
        logs = _run(engine, "logs", cid, check=False)
        assert code == "0", (logs.stdout + logs.stderr)[-4000:]
        assert "sloshless serve: stopped" in logs.stdout + logs.stderr
    finally:
        _run(engine, "rm", "-f", "-v", cid, check=False)
