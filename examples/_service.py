"""Shared by the service examples (04, 05): a running ``sloshless serve`` to talk to.

Either the one named on the command line (``--url`` and ``--token``, or ``SLOSHLESS_TOKEN``), or,
with ``--start``, one started here: the pybullet twin, the baseline controller (nothing to
compile), no 3D view, on a free loopback port, with a random token and a data directory of its
own (recordings, goal history) that is deleted afterwards. Not an example itself.
"""

from __future__ import annotations

import argparse
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx


@dataclass(frozen=True)
class Service:
    """Where the service is and how to authenticate to it."""

    url: str                 # e.g. http://127.0.0.1:8000
    token: str | None        # None: the service has no token (loopback only)

    @property
    def headers(self) -> dict[str, str]:
        """The ``Authorization: Bearer`` header REST requests need when there is a token."""
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}


def checked(r: httpx.Response) -> httpx.Response:
    """``r`` if it succeeded; else exit with the service's one-line reason (every error body is
    ``{"detail": "...", "errors": [{"field", "reason"}]}``)."""
    if r.is_success:
        return r
    try:
        detail = r.json()["detail"]
    except (ValueError, KeyError, TypeError):
        detail = r.text[:200]
    sys.exit(f"{r.request.method} {r.request.url.path}: {r.status_code} {detail}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--url``, ``--token``, ``--start``."""
    parser.add_argument("--url", default="http://127.0.0.1:8000",
                        help="a running sloshless serve (default %(default)s)")
    parser.add_argument("--token", default=os.environ.get("SLOSHLESS_TOKEN"),
                        help="its API token (default: $SLOSHLESS_TOKEN; none on loopback)")
    parser.add_argument("--start", action="store_true",
                        help="start a sloshless serve of our own for the example instead")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def service(args: argparse.Namespace, ready_s: float = 120.0) -> Iterator[Service]:
    """The service ``args`` name, or (``--start``) one started for the duration."""
    if not args.start:
        url = args.url.rstrip("/")
        try:
            httpx.get(f"{url}/api/health", timeout=5.0)
        except httpx.HTTPError as exc:
            sys.exit(f"no sloshless serve at {url} ({exc}); start one, or pass --start")
        yield Service(url, args.token)
        return
    port, token = _free_port(), secrets.token_hex(16)  # hex: never a leading "-" (argparse)
    with tempfile.TemporaryDirectory(prefix="sloshless-example-") as data:
        env = {**os.environ, "SLOSHLESS_TOKEN": token, "SLOSHLESS_DATA_DIR": data}
        exe = shutil.which("sloshless", path=str(Path(sys.executable).parent))
        cmd = [exe] if exe else [sys.executable, "-m", "sloshless.app.cli"]   # the console script
        cmd += ["serve", "--port", str(port), "--no-viewer", "--controller", "baseline"]
        print(f"starting: sloshless {' '.join(cmd[cmd.index('serve'):])}", flush=True)
        log = Path(data) / "serve.log"                  # its output, shown if it fails
        with open(log, "w") as out:
            proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + ready_s
            while True:                                 # /api/health needs no token
                if proc.poll() is not None:
                    sys.exit(f"sloshless serve exited:\n{log.read_text()[-2000:]}")
                try:
                    if httpx.get(f"{url}/api/health", timeout=2.0).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() > deadline:
                    sys.exit(f"sloshless serve not ready within {ready_s:.0f} s")
                time.sleep(0.2)
            yield Service(url, token)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)        # brakes the robot and stops cleanly
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
