"""``sloshless bench retime``: one small trajectory, its report with the twin's replay."""

from __future__ import annotations

import json

from sloshless.app.cli import main


def test_one_trajectory_retimed_checked_and_replayed(capsys) -> None:
    assert main(["bench", "retime", "--n", "1", "--points", "50", "--payloads", "cup",
                 "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["trajectories"]
    assert row["passes"] and row["method"] in ("topp-ra", "uniform scaling")
    assert row["ratio_to_uniform"] <= 1.0 + 1e-9  # never slower than the uniform scaling
    assert row["retimed_ratio_to_uniform"] > 0 and row["solve_cpu_ms"] > 0
    assert row["twin_passes"] is True and row["twin_spilled"] is False
    summary = out["summary"]
    assert summary["passes"] == 1 and summary["twin_replayed"] == 1
    assert summary["twin_spills"] == 0 and summary["twin_max_slip_mm"] <= 5.0


def test_another_robots_trajectories_with_its_base(capsys) -> None:
    """``--robot``: the Gen3's seven joints, its base driving in the second round; a robot file
    that is not there is one line and exit 2."""
    from tests.robots import ROBOTS_DIR

    gen3 = str(ROBOTS_DIR / "jackal-gen3.yaml")
    assert main(["bench", "retime", "--n", "2", "--points", "50", "--payloads", "cup",
                 "--json", "--no-progress", "--no-replay", "--robot", gen3]) == 0
    rows = json.loads(capsys.readouterr().out)["trajectories"]
    assert [r["base"] for r in rows] == [False, True] and all(r["passes"] for r in rows)
    assert main(["bench", "retime", "--n", "1", "--robot", "/nonexistent.yaml"]) == 2
    assert "no robot description file" in capsys.readouterr().err
