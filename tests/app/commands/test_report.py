"""``sloshless report``: the committed results page is what the stored runs render, a changed
figure in a stored run makes ``--check`` fail, the page's tables hold the stored numbers, and bad
input exits 2 with one line. No bench runs (``--run`` is checked with ``sloshless slosh``, a
model's step response of about a second)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from sloshless.app.cli import main
from sloshless.app.commands import report as report_module
from sloshless.app.commands.report import ReportError, StoredRun, load_runs, render

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "results"
PAGE = ROOT / "docs" / "results.md"


def report(*argv: str) -> int:
    return main(["report", *argv])


@pytest.fixture
def results(tmp_path: Path) -> Path:
    """A copy of the committed results directory."""
    return Path(shutil.copytree(RESULTS, tmp_path / "results"))


def edit(results: Path, name: str, change) -> None:
    """Apply ``change`` to the stored run ``name``'s JSON in place."""
    path = results / f"{name}.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def table(page: str, heading: str, first: int = 0) -> list[list[str]]:
    """The cells of the ``first``-th Markdown table under ``## heading`` (header row and
    separator dropped)."""
    section = page.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    tables, rows, inside = [], [], False
    for line in section.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
            inside = True
        elif inside:
            tables.append(rows[2:])
            rows, inside = [], False
    if inside:
        tables.append(rows[2:])
    return tables[first]


def test_committed_page_is_what_the_stored_runs_render(capsys) -> None:
    assert report("--results-dir", str(RESULTS), "--out", str(PAGE), "--check") == 0
    assert capsys.readouterr().err == ""


def test_a_changed_figure_fails_the_check(results: Path, capsys) -> None:
    def change(d):
        d["output"]["stops"][0]["stop_time_s"] += 0.1

    edit(results, "estop", change)
    assert report("--results-dir", str(results), "--out", str(PAGE), "--check") == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "differs" in err


def test_a_page_edited_by_hand_fails_the_check(tmp_path: Path, capsys) -> None:
    page = tmp_path / "results.md"
    page.write_text(PAGE.read_text().replace("## E-stop", "## E-stop (edited)"))
    assert report("--results-dir", str(RESULTS), "--out", str(page), "--check") == 1


def test_estop_table_holds_the_stored_numbers(results: Path, tmp_path: Path) -> None:
    def change(d):
        d["output"]["stops"][1]["stop_time_s"] = 0.777
        d["output"]["ratio_to_optimal_p50"] = 1.5

    edit(results, "estop", change)
    out = tmp_path / "results.md"
    assert report("--results-dir", str(results), "--out", str(out)) == 0
    page = out.read_text()
    stops = json.loads((results / "estop.json").read_text())["output"]["stops"]
    rows = table(page, "E-stop")
    assert len(rows) == len(stops)
    for row, s in zip(rows, stops, strict=True):
        assert row[0] == s["scenario"]
        assert float(row[1]) == pytest.approx(s["at_s"], abs=0.05)
        assert float(row[3]) == pytest.approx(s["stop_time_s"], abs=0.005)
        assert float(row[4]) == pytest.approx(s["optimal_rest_time_s"], abs=0.005)
        assert row[9] == ("yes" if s["spilled"] else "no")
    assert rows[1][3] == "0.78"
    assert "**1.500**" in page
    assert "load average" in page.split("## E-stop", 1)[1].split("\n## ", 1)[0]


def test_the_generated_tables_hold_the_stored_numbers() -> None:
    runs = load_runs(RESULTS)
    page = render(runs)
    t = runs["telemetry"].output
    with_clients, without = table(page, "Telemetry fan-out")
    assert float(with_clients[2].split("/")[0]) == pytest.approx(
        t["loop_with_clients"]["late_ms_p95_median"], abs=0.005)
    assert int(without[4]) == t["loop_without_clients"]["overruns"]
    slosh = table(page, "Models", 0)
    assert [float(r[1]) for r in slosh] == [
        pytest.approx(runs[n].output["natural_frequency_hz"], abs=5e-4)
        for n in ("slosh-2", "slosh-6")]
    assert slosh[1][6].startswith("after")
    g = runs["goals"].output
    [row] = table(page, "Random goals")
    assert [int(row[0]), int(row[1].strip("*")), int(row[2]), int(row[3])] == [
        g["n"], g["reached"], g["spilled"], g["stalls"]]
    assert float(row[4]) == pytest.approx(g["time_s_p50"], abs=0.005)
    o = runs["obstacles"].output
    rows = table(page, "Obstacles")
    assert [r[0] for r in rows] == [s["scenario"] for s in o["scenarios"]]
    assert [float(r[3]) for r in rows] == [pytest.approx(s["min_clearance_m"], abs=5e-4)
                                           for s in o["scenarios"]]
    assert f"**{o['throws']['dodged']} of {o['throws']['n']} dodged**" in page
    sp = runs["speed"].output["variants"]
    summary = table(page, "The NMPC tick and the twin's real-time factor", 0)
    assert [r[0].split(" ")[0] for r in summary] == list(sp)
    for row, v in zip(summary, sp.values(), strict=True):
        assert [float(c) for c in row[1:4]] == [
            pytest.approx(v["summary"][k], abs=0.005)
            for k in ("tick_ms_p50", "tick_ms_p99", "tick_ms_max")]
    checks = table(page, "Models", 1)
    assert checks[0][1] == "none" and checks[1][1].startswith("spill at")
    opt = runs["optimal"].output
    rows = table(page, "Transport: time to the goal")
    off = 1 if "transport" in runs else 0  # the baseline's column
    assert [r[0] for r in rows] == [s["scenario"] for s in opt["scenarios"]]
    for row, s in zip(rows, opt["scenarios"], strict=True):
        assert float(row[2 + off]) == pytest.approx(s["nmpc_time_s"], abs=0.005)
        if s["optimal_time_s"] is None:  # IPOPT did not settle: no optimum, no ratio
            assert row[3 + off] == row[4 + off] == "—" and s["ratio"] is None
            continue
        assert float(row[3 + off]) == pytest.approx(s["optimal_time_s"], abs=0.005)
        assert float(row[4 + off]) == pytest.approx(s["ratio"], abs=0.005)
    assert f"**{opt['ratio_mean']:.3f}**" in page
    f = runs["fallback"].output
    rows = table(page, "Solver failures")
    assert len(rows) == f["runs_total"] == len(f["runs"])
    for row, r in zip(rows, f["runs"], strict=True):
        assert row[0] == r["scenario"]
        assert float(row[1]) == pytest.approx(r["fail_at_s"], abs=0.05)
        assert float(row[7]) == pytest.approx(r["max_cup_slip_m"] * 1000, abs=0.005)
        assert row[9] == ("yes" if r["safe"] else "**no**")
    assert f"**{f['runs_total'] - f['unsafe']} of {f['runs_total']} safe**" in page
    sw = runs["sweep"].output["by_controller"]
    rows = table(page, "Robustness sweep")
    assert [r[0].strip("`") for r in rows] == list(sw)
    for row, c in zip(rows, sw.values(), strict=True):
        assert int(row[1]) == c["n"]
        assert float(row[2].split(" %")[0]) == pytest.approx(c["spill_rate"] * 100, abs=0.5)
        assert float(row[6]) == pytest.approx(c["reach_time_s_median"], abs=0.005)
    gen3 = "Another robot: a Kinova Gen3 (7 joints) on the Jackal"
    g3 = runs["goals-gen3"].output
    [row] = table(page, gen3, 0)
    assert [int(row[0]), int(row[1].strip("*")), int(row[2])] == [
        g3["n"], g3["reached"], g3["spilled"]]
    if "mpc-gen3" in runs:
        m3 = runs["mpc-gen3"].output
        rows = table(page, gen3, 1 if not g3["failures"] else 2)
        assert [r[0] for r in rows] == [s["scenario"] for s in m3["scenarios"]]
        assert [r[4] for r in rows] == ["yes" if s["all_reached"] else "no"
                                        for s in m3["scenarios"]]
        assert [float(r[6]) for r in rows] == [
            pytest.approx(s["max_cup_slip_m"] * 1000, abs=0.005) for s in m3["scenarios"]]
    rl = [runs[n].output for n in ("rl", "rl-cup") if n in runs]
    rows = table(page, "RL")
    assert [r[0].strip("`") for r in rows] == [o["env"] for o in rl]
    for row, o in zip(rows, rl, strict=True):
        assert int(row[1]) == o["episodes"]
        assert float(row[3]) == pytest.approx(o["success_rate"], abs=0.005)
        assert float(row[5]) == pytest.approx(o["mean_final_distance_m"] * 1000, abs=0.05)
    if "rl-water" in runs:
        w = runs["rl-water"].output
        rows = table(page, "The waiter task: `rl-water`")
        assert [r[0] for r in rows][0].startswith("reached")
        assert float(rows[0][1]) == pytest.approx(w["reached_rate"], abs=0.005)
        assert float(rows[2][1]) == pytest.approx(w["spilled_rate"], abs=0.005)
        assert float(rows[4][1]) == pytest.approx(w["time_s_p50"], abs=0.005)
        assert float(rows[4][2]) == pytest.approx(w["nmpc"]["time_s_p50"], abs=0.005)
        assert float(rows[5][1]) == pytest.approx(w["time_ratio_to_nmpc_p50"], abs=0.005)


def test_a_section_without_its_stored_run_is_an_error_naming_it(results: Path) -> None:
    """No figure typed by hand stands in for a run that is not stored."""
    (results / "estop.json").unlink()
    with pytest.raises(ReportError, match="section estop needs the stored run.* estop"):
        render(load_runs(results))


def test_run_reruns_a_stored_command_and_stores_its_json(results: Path, tmp_path: Path) -> None:
    def change(d):
        d["output"]["natural_frequency_hz"] = 99.0
        d["date"] = "2000-01-01"

    edit(results, "slosh-2", change)
    out = tmp_path / "results.md"
    assert report("--results-dir", str(results), "--out", str(out), "--run", "slosh-2") == 0
    stored = StoredRun.model_validate_json((results / "slosh-2.json").read_text())
    assert stored.command == "sloshless slosh --accel 2 --json"
    assert str(stored.date) != "2000-01-01"
    assert stored.output["natural_frequency_hz"] == pytest.approx(3.613, abs=1e-3)
    assert "| 3.613 |" in out.read_text()
    assert (results / "slosh-2.json").read_text().count("\n") == 1


def test_add_runs_a_new_command_and_stores_its_json(results: Path, tmp_path: Path) -> None:
    out = tmp_path / "results.md"
    assert report("--results-dir", str(results), "--out", str(out), "--add", "slosh-3",
                  "sloshless slosh --accel 3 --json") == 0
    stored = StoredRun.model_validate_json((results / "slosh-3.json").read_text())
    assert stored.command == "sloshless slosh --accel 3 --json"
    assert stored.machine and stored.machine["cores"] >= 1
    assert stored.output["natural_frequency_hz"] == pytest.approx(3.613, abs=1e-3)
    assert out.read_text() == PAGE.read_text()  # no section reads slosh-3


@pytest.mark.parametrize(("setup", "argv", "needle"), [
    (None, ["--results-dir", "{tmp}/none"], "--results-dir"),
    ("broken", [], "not JSON"),
    ("no-output", [], "not a stored run"),
    (None, ["--run", "nonesuch"], "no stored run 'nonesuch'"),
    (None, ["--run", ","], "--run"),
    ("no-template", [], "no template estop.md.j2"),
    (None, ["--run", "estop", "--check"], "--run and --check"),
    (None, ["--add", "x", "sloshless slosh --json", "--check"], "--add and --check"),
    (None, ["--add", "estop", "sloshless slosh --json"], "--run estop"),
    (None, ["--add", "a/b", "sloshless slosh --json"], "--add: the name"),
    (None, ["--add", "x", "ls -l"], "not a sloshless command"),
])
def test_bad_input_exits_2_with_one_line(results: Path, tmp_path: Path, capsys, monkeypatch,
                                         setup, argv, needle) -> None:
    if setup == "no-template":  # a run stored for a section with no template for it yet
        templates = Path(shutil.copytree(report_module.TEMPLATES_DIR, tmp_path / "templates"))
        (templates / "estop.md.j2").unlink()
        monkeypatch.setattr(report_module, "TEMPLATES_DIR", templates)
    if setup == "broken":
        (results / "estop.json").write_text('{"command": ')
    elif setup == "no-output":
        edit(results, "estop", lambda d: d.pop("output"))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code = report("--results-dir", str(results), "--out", str(tmp_path / "out.md"), *argv)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "out.md").exists()
