"""The goal database: goals and e-stop events outlive the process; goals left unfinished are
aborted at the next start; ids continue; the API lists earlier runs' goals."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from sloshless.app.goal_store import RESTART_MESSAGE, GoalStore
from sloshless.app.goals import GoalBook
from sloshless.app.settings import Settings
from sloshless.controller.interface import Goal
from sloshless.controller.robot_description import default_robot_description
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
    store = GoalStore(tmp_path / "sloshless.db", run="x",
                      robot=default_robot_description().name)
    events = store.estop_events()
    store.close()
    assert [(e["engaged"], e["reason"]) for e in events] == [(True, "e-stop")]


def test_robots_sharing_a_data_directory_keep_their_histories_apart(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    jaco = GoalStore(db, run="a", robot="jackal-j2n6s300")
    book = GoalBook(listener=jaco.save_goal)
    g1, _ = book.add(Goal((1.0, 0.0, 0.8)), "nmpc", False, 60.0, 0.0)
    book.activate_next(0.1)  # left active: the Jaco's service dies
    jaco.add_estop(True, "e-stop", 0.5)
    jaco.flush()
    ur = GoalStore(db, run="b", robot="table-ur5e")
    assert ur.abort_unfinished() == [] and ur.load_goals(200) == []
    assert ur.estop_events() == []
    book2 = GoalBook(listener=ur.save_goal, earlier=ur.load_goals(200),
                     first_id=ur.max_seq() + 1)
    g2, _ = book2.add(Goal((0.5, 0.1, 0.6)), "nmpc", False, 60.0, 0.0)
    assert g2.id != g1.id  # ids unique across robots
    ur.flush()
    again = GoalStore(db, run="c", robot="jackal-j2n6s300")
    assert again.abort_unfinished() == [g1.id]
    assert [g.id for g in again.load_goals(200)] == [g1.id]
    assert [e["reason"] for e in again.estop_events()] == ["e-stop"]
    assert [g.id for g in GoalStore(db, run="d", robot="table-ur5e").load_goals(200)] == [g2.id]
    for s in (jaco, ur, again):
        s.close()


def test_a_database_from_before_the_robot_column_gets_it(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    with sqlite3.connect(db) as c:
        c.executescript(
            "CREATE TABLE goals (id TEXT PRIMARY KEY, seq INTEGER NOT NULL, run TEXT NOT NULL, "
            "status TEXT NOT NULL, body TEXT NOT NULL, updated_at REAL NOT NULL);"
            "CREATE TABLE estop_events (n INTEGER PRIMARY KEY AUTOINCREMENT, run TEXT NOT NULL, "
            "at REAL NOT NULL, t REAL NOT NULL, engaged INTEGER NOT NULL, reason TEXT NOT NULL);"
            "INSERT INTO estop_events (run, at, t, engaged, reason) VALUES ('r', 1, 2, 1, 'old');")
    store = GoalStore(db, run="new", robot="jackal-j2n6s300")
    store.add_estop(False, "released", 3.0)
    store.flush()
    assert [e["reason"] for e in store.estop_events()] == ["released"]
    assert [e["reason"] for e in GoalStore(db, run="x").estop_events()] == ["old"]
    store.close()
