"""The goal database: goals and e-stop events outlive the process; goals left unfinished are
aborted at the next start; ids continue; the API lists earlier runs' goals."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from sloshless.app.goal_store import RESTART_MESSAGE, GoalStore
from sloshless.app.goals import GoalBook
from sloshless.app.settings import Settings
from sloshless.controller.interface import Goal
from tests.app.conftest import make_client
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for


def test_goals_outlive_the_book_and_unfinished_ones_are_aborted(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    store = GoalStore(db, run="first")
    book = GoalBook(listener=store.save_goal)
    g1, _ = book.add(Goal((1.0, 0.0, 0.8)), "nmpc", False, 60.0, 0.0)
    book.activate_next(0.1)
    book.finish(g1.id, "reached", None, "within 0.5 cm", 2.0)
    g2, _ = book.add(Goal((2.0, 0.0, 0.8)), "nmpc", False, 60.0, 3.0)
    book.activate_next(3.1)  # the service dies here, g2 active
    store.add_estop(True, "e-stop", 3.5)
    store.flush()
    # (no close: as if killed) a new run opens the same database
    store2 = GoalStore(db, run="second")
    assert store2.abort_unfinished() == [g2.id]
    earlier = store2.load_goals(200)
    assert [(g.id, g.status, g.message) for g in earlier] == [
        (g1.id, "reached", "within 0.5 cm"), (g2.id, "aborted", RESTART_MESSAGE)]
    book2 = GoalBook(listener=store2.save_goal, earlier=earlier)
    g3, _ = book2.add(Goal((0.5, 0.0, 0.8)), "nmpc", False, 60.0, 0.0)
    assert g3.id == "g3" and [g.id for g in book2.list()] == ["g1", "g2", "g3"]
    store2.flush()
    assert store2.estop_events()[-1] | {"at": 0} == {"run": "first", "at": 0, "t": 3.5,
                                                     "engaged": True, "reason": "e-stop"}
    with sqlite3.connect(db) as c:
        assert c.execute("PRAGMA journal_mode").fetchone() == ("wal",)
    store.close()
    store2.close()


def test_the_api_lists_goals_of_the_run_before(tmp_path: Path) -> None:
    settings = Settings(viewer=False, controller="fake", controller_builds="thread",
                        data_dir=tmp_path)
    with make_client(settings, FakeBridge()) as client:
        g = client.post("/api/goals", json={"position": near_goal()}).json()
        wait_for(lambda: client.get(f"/api/goals/{g['id']}").json()["status"] == "reached")
        client.post("/api/estop")
    with make_client(settings, FakeBridge()) as client:
        goals = client.get("/api/goals").json()
        assert [(x["id"], x["status"]) for x in goals] == [(g["id"], "reached")]
        g2 = client.post("/api/goals", json={"position": near_goal()}).json()
        assert g2["id"] != g["id"]
    store = GoalStore(tmp_path / "sloshless.db", run="x")
    events = store.estop_events()
    store.close()
    assert [(e["engaged"], e["reason"]) for e in events] == [(True, "e-stop")]
