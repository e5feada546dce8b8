"""A controller whose construction never ends and will not end on SIGTERM: it ignores the
signal, as a build inside a long C call of CasADi's cannot answer it, and runs a child in its
process group, as a build runs its compiler (the test of the build worker's stop)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path


class StuckController:
    """Writes its child's pid to ``$STUCK_PID_FILE`` and sleeps for ever."""

    def __init__(self, robot, payload, config) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        child = subprocess.Popen(["sleep", "600"])  # in the worker's group (as its compilers)
        Path(os.environ["STUCK_PID_FILE"]).write_text(f"{os.getpid()} {child.pid}")
        while True:
            time.sleep(1.0)
