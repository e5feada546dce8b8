"""The strict third-party rosbridge server (rosbridge-server-rs, built by the shared tool's
``setup.sh`` into ``$ROSBRIDGE_RS_CACHE``) started for a test: its paths, and the server on a
free port until the test ends."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

from tests.app.helpers import free_port, wait_for

CACHE = Path(os.environ.get("ROSBRIDGE_RS_CACHE",
                            Path.home() / ".cache" / "rosbridge-server-rs"))
#: The shared set-up's start script, and the one with the project's message overlay
#: (``ros_interfaces/setup_overlay.sh``: trajectory_msgs, moveit_msgs).
START = CACHE / "start_server.sh"
OVERLAY_START = CACHE / "sloshless_overlay" / "start_server.sh"
#: The ROS venv's Python (roslibpy), for the robot and MoveIt stand-ins.
ROS_PYTHON = CACHE / "venv" / "bin" / "python"


@contextlib.contextmanager
def strict_server(start: Path, log_path: Path) -> Iterator[int]:
    """``start PORT DOMAIN`` on a free port with a DDS domain of its own, its output in
    ``log_path``; yields the port once it listens, and stops the server afterwards.

    Raises:
        AssertionError: the server exited before it listened (its log attached).
    """
    port = free_port()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(["bash", str(start), str(port), str(100 + port % 100)],
                                stdout=log, stderr=subprocess.STDOUT)

    def listening() -> bool:
        if proc.poll() is not None:
            raise AssertionError("rosbridge-server-rs exited:\n" + log_path.read_text())
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    try:
        wait_for(listening, timeout=30.0, period=0.1)
        yield port
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
