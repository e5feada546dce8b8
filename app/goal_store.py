"""Goal history and e-stop events in SQLite (``<data_dir>/sloshless.db``, WAL), so they outlive
the service.

Writes never wait on the disk in the caller: they are queued to a thread of its own that commits
each one (WAL with ``synchronous=NORMAL``: a committed row survives the process being killed;
only a power loss can take the last few). Reads open their own connection (WAL lets them run
beside the writer).

Each row names the robot the service ran (its robot file's ``name``): a service lists, aborts
and counts e-stops of its own robot's goals only, so a data directory shared by services of
different robots keeps their histories apart. Goal ids stay unique across robots (they
continue from the highest stored). Rows of a database made before the robot was stored keep
the robot ``""``.

At start-up :meth:`GoalStore.abort_unfinished` marks every goal of the robot still pending or
active, left by a service that died, as ``aborted`` with the message ``service restart``.
"""

from __future__ import annotations

import logging
import queue
import sqlite3
import threading
import time
from pathlib import Path

from sloshless.app.schemas import GoalResponse

log = logging.getLogger(__name__)

RESTART_MESSAGE = "service restart"
_STOP = object()
_SCHEMA = """
CREATE TABLE IF NOT EXISTS goals (
    id TEXT PRIMARY KEY,
    seq INTEGER NOT NULL,
    run TEXT NOT NULL,
    status TEXT NOT NULL,
    body TEXT NOT NULL,
    updated_at REAL NOT NULL,
    robot TEXT NOT NULL DEFAULT ''
);
CREATE INDEX IF NOT EXISTS goals_seq ON goals (seq);
CREATE TABLE IF NOT EXISTS estop_events (
    n INTEGER PRIMARY KEY AUTOINCREMENT,
    run TEXT NOT NULL,
    at REAL NOT NULL,
    t REAL NOT NULL,
    engaged INTEGER NOT NULL,
    reason TEXT NOT NULL,
    robot TEXT NOT NULL DEFAULT ''
);
"""
#: The tables that name their robot, for a database made before they did (a column added).
_ROBOT_TABLES = ("goals", "estop_events")


def goal_seq(goal_id: str) -> int:
    """The number in a goal id ``g<N>`` (0 for any other id)."""
    return int(goal_id[1:]) if goal_id[:1] == "g" and goal_id[1:].isdigit() else 0


class GoalStore:
    """The goal and e-stop database at ``path``.

    Args:
        path: the SQLite file (created, with its directory).
        run: this service run's id (stored with each row).
        robot: the robot's name (stored with each row; what is read is this robot's).
    """

    def __init__(self, path: Path, run: str, robot: str = "") -> None:
        self.path = Path(path)
        self.run = run
        self.robot = robot
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._connect() as db:
            db.execute("PRAGMA journal_mode=WAL")
            db.executescript(_SCHEMA)
            for table in _ROBOT_TABLES:
                columns = {row[1] for row in db.execute(f"PRAGMA table_info({table})")}
                if "robot" not in columns:
                    db.execute(f"ALTER TABLE {table} ADD COLUMN robot TEXT NOT NULL DEFAULT ''")
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self.error = ""
        self._thread = threading.Thread(target=self._run, name="goal-store", daemon=True)
        self._thread.start()

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, timeout=10.0, isolation_level=None)
        db.execute("PRAGMA synchronous=NORMAL")
        return db

    # ----------------------------------------------------------------- start-up (synchronous)
    def abort_unfinished(self, message: str = RESTART_MESSAGE) -> list[str]:
        """Mark every pending or active goal of the robot ``aborted`` with ``message``; their
        ids."""
        ids = []
        with self._connect() as db:
            rows = db.execute("SELECT id, body FROM goals WHERE status IN ('pending', 'active') "
                              "AND robot = ?", (self.robot,)).fetchall()
            for goal_id, body in rows:
                resp = GoalResponse.model_validate_json(body)
                resp = resp.model_copy(update={"status": "aborted", "reason": None,
                                               "message": message})
                db.execute("UPDATE goals SET status = ?, body = ?, updated_at = ? WHERE id = ?",
                           ("aborted", resp.model_dump_json(), time.time(), goal_id))
                ids.append(goal_id)
        if ids:
            log.warning("goals %s were unfinished when the service stopped: aborted",
                        ", ".join(ids))
        return ids

    def load_goals(self, limit: int) -> list[GoalResponse]:
        """The robot's last ``limit`` goals, oldest first."""
        with self._connect() as db:
            rows = db.execute("SELECT body FROM goals WHERE robot = ? ORDER BY seq DESC LIMIT ?",
                              (self.robot, limit)).fetchall()
        return [GoalResponse.model_validate_json(b) for (b,) in reversed(rows)]

    def max_seq(self) -> int:
        """The highest goal number stored, of any robot (0: none): ids stay unique."""
        with self._connect() as db:
            (n,) = db.execute("SELECT COALESCE(MAX(seq), 0) FROM goals").fetchone()
        return int(n)

    def estop_events(self, limit: int = 100) -> list[dict]:
        """The robot's last ``limit`` e-stop events, oldest first: ``at`` (Unix time, s), ``t``
        (robot clock, s), ``engaged``, ``reason``, ``run``."""
        with self._connect() as db:
            rows = db.execute("SELECT run, at, t, engaged, reason FROM estop_events "
                              "WHERE robot = ? ORDER BY n DESC LIMIT ?",
                              (self.robot, limit)).fetchall()
        return [{"run": r, "at": at, "t": t, "engaged": bool(e), "reason": why}
                for r, at, t, e, why in reversed(rows)]

    # ----------------------------------------------------------------- queued writes
    def save_goal(self, goal: GoalResponse) -> None:
        """Insert or update ``goal`` (queued)."""
        if not self._closed:
            self._queue.put(("goal", goal))

    def add_estop(self, engaged: bool, reason: str, t: float) -> None:
        """Record an e-stop engaged or released at robot time ``t`` (s) (queued)."""
        if not self._closed:
            self._queue.put(("estop", engaged, reason, float(t), time.time()))

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued and stop the thread. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join(timeout_s)

    def flush(self, timeout_s: float = 5.0) -> None:
        """Wait until everything queued so far is committed."""
        done = threading.Event()
        self._queue.put(("sync", done))
        done.wait(timeout_s)

    def _run(self) -> None:
        db = self._connect()
        try:
            while True:
                item = self._queue.get()
                if item is _STOP:
                    return
                try:
                    self._write(db, item)
                except sqlite3.Error as exc:  # a full disk, say: report, keep the service
                    self.error = f"goal database: {exc}"
                    log.error("goal database write failed: %s", exc)
        finally:
            db.close()

    def _write(self, db: sqlite3.Connection, item: tuple) -> None:
        kind = item[0]
        if kind == "goal":
            g: GoalResponse = item[1]
            db.execute("INSERT INTO goals (id, seq, run, status, body, updated_at, robot) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT(id) DO UPDATE SET "
                       "status = excluded.status, body = excluded.body, "
                       "updated_at = excluded.updated_at",
                       (g.id, goal_seq(g.id), self.run, g.status, g.model_dump_json(),
                        time.time(), self.robot))
        elif kind == "estop":
            _, engaged, reason, t, at = item
            db.execute("INSERT INTO estop_events (run, at, t, engaged, reason, robot) "
                       "VALUES (?, ?, ?, ?, ?, ?)",
                       (self.run, at, t, int(engaged), reason, self.robot))
        elif kind == "sync":
            item[1].set()
