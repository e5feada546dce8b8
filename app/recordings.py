"""The service's recordings directory: one MCAP recording per service run (split when a file
reaches ``max_file_bytes``), recovery of files cut off by a crash, retention, listing.

Files are ``<data_dir>/recordings/<id>.mcap``; an id is ``<UTC start>-<6 hex>`` and, for the
second and later files of a run, ``-<n>`` (e.g. ``20261217T041530Z-3fa2c1-002``). Ids are checked
against :data:`ID_PATTERN` and looked up in the directory, so a request can never name another
path.

Given the robot and its payload (:class:`sims.foxglove_scene.FoxgloveScene`), a recording also
holds the robot, payload, obstacles and goal in Foxglove's own schemas (``/tf``,
``/scene/payload``, ``/scene/obstacles``, ``/scene/goal``, ``/robot_description``, the attachment
``robot.urdf``): derived on the recorder's writer thread from each telemetry frame and goal event
the service records (:meth:`sims.recording.McapRecorder.derive`), so the loop pays nothing more.
"""

from __future__ import annotations

import logging
import re
import secrets
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

from sloshless.app.errors import InvalidInputError, NotFoundError
from sloshless.app.schemas import RecordingInfo
from sloshless.app.settings import RecordingSettings
from sloshless.sims import record_messages as topics
from sloshless.sims.foxglove_scene import FoxgloveScene
from sloshless.sims.recording import McapRecorder, is_finished, recover

log = logging.getLogger(__name__)

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,99}$"
_ID = re.compile(ID_PATTERN)
SUFFIX = ".mcap"


class RecordingDirectory:
    """Recordings in ``directory`` under ``settings``' limits.

    Args:
        directory: where the files go (created).
        settings: size and retention limits, flush interval.
    """

    def __init__(self, directory: Path, settings: RecordingSettings) -> None:
        self.directory = Path(directory)
        self.settings = settings
        self.directory.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._recorder: McapRecorder | None = None
        self._recovered: set[str] = set()

    # ----------------------------------------------------------------- writing
    def start(self, metadata: dict[str, str] | None = None,
              scene: FoxgloveScene | None = None) -> McapRecorder:
        """Recover the files a crash left unfinished, apply retention, and start this run's
        recording (with ``scene``: its Foxglove topics too, from the ``/telemetry`` frames and
        ``/goals`` events logged to it)."""
        self.recover_unfinished()
        self.apply_retention()
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        base = f"{stamp}-{secrets.token_hex(3)}"
        counter = iter(range(1, 1_000_000))

        def next_path() -> Path:
            n = next(counter)
            self.apply_retention()
            return self.directory / (f"{base}{SUFFIX}" if n == 1 else f"{base}-{n:03d}{SUFFIX}")

        rec = McapRecorder(next_path, flush_s=self.settings.flush_s,
                           max_file_bytes=self.settings.max_file_bytes,
                           metadata=metadata or {})
        if scene is not None:
            topics.declare_foxglove_channels(rec, scene, time.time_ns())
            rec.derive(topics.TELEMETRY, scene.from_frame_json)
            rec.derive(topics.GOALS, scene.from_goal_event_json)
        with self._lock:
            self._recorder = rec
        return rec

    def stop(self) -> None:
        """Finish the recording of this run."""
        with self._lock:
            rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.close()

    def recover_unfinished(self) -> list[str]:
        """Rewrite every unfinished file (not being written now) as a finished MCAP; the ids."""
        done = []
        active = self._active_paths()
        for path in sorted(self.directory.glob(f"*{SUFFIX}")):
            if path in active or is_finished(path):
                continue
            try:
                n = recover(path)
            except Exception as exc:  # not MCAP at all, or unreadable: leave it, say so
                log.warning("cannot recover recording %s: %s", path.name, exc)
                continue
            log.warning("recording %s was cut off (the service died): recovered %d messages",
                        path.name, n)
            self._recovered.add(path.stem)
            done.append(path.stem)
        for tmp in self.directory.glob(f"*{SUFFIX}.recovering"):  # a recovery that died
            tmp.unlink(missing_ok=True)
        return done

    def apply_retention(self) -> list[str]:
        """Delete the oldest finished recordings until the total is within
        ``max_total_bytes`` and none is older than ``keep_days``; the ids deleted."""
        active = self._active_paths()
        files = sorted(self.directory.glob(f"*{SUFFIX}"), key=lambda p: p.stat().st_mtime)
        total = sum(p.stat().st_size for p in files)
        horizon = (time.time() - self.settings.keep_days * 86400.0
                   if self.settings.keep_days is not None else None)
        deleted = []
        for path in files:
            if path in active:
                continue
            st = path.stat()
            too_old = horizon is not None and st.st_mtime < horizon
            if too_old or total > self.settings.max_total_bytes:
                path.unlink(missing_ok=True)
                total -= st.st_size
                deleted.append(path.stem)
        if deleted:
            log.info("retention deleted recordings %s", ", ".join(deleted))
        return deleted

    def _active_paths(self) -> set[Path]:
        with self._lock:
            rec = self._recorder
        return {rec.path} if rec is not None and rec.path is not None else set()

    # ----------------------------------------------------------------- reading
    def list(self) -> list[RecordingInfo]:
        """Every recording, oldest first."""
        active = self._active_paths()
        out = []
        for path in self.directory.glob(f"*{SUFFIX}"):
            if not _ID.match(path.stem):
                continue
            try:
                st = path.stat()
            except FileNotFoundError:  # deleted by retention meanwhile
                continue
            out.append(RecordingInfo(
                id=path.stem, size_bytes=st.st_size,
                modified_at=datetime.fromtimestamp(st.st_mtime, UTC),
                recording=path in active,
                finished=path not in active and is_finished(path),
                recovered=path.stem in self._recovered))
        out.sort(key=lambda r: (r.modified_at, r.id))
        return out

    def path_of(self, recording_id: str) -> Path:
        """The file of ``recording_id``.

        Raises:
            InvalidInputError: not a recording id (letters, digits, ``-`` and ``_`` only).
            NotFoundError: no such recording.
        """
        if not _ID.match(recording_id):
            raise InvalidInputError("not a recording id (letters, digits, '-' and '_', "
                                    "up to 100)", field="id")
        path = self.directory / f"{recording_id}{SUFFIX}"
        if not path.is_file():
            raise NotFoundError(f"no recording {recording_id!r}", field="id")
        return path
