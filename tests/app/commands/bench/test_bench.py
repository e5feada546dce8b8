"""``sloshless bench``: argument errors are clean; a one-scenario run prints the issue's keys."""

from __future__ import annotations

import json

import pytest

from sloshless.app.cli import main


def test_unknown_scenario_is_a_clear_error(capsys):
    assert main(["bench", "mpc", "--scenarios", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "--scenarios" in err and "no-such-scenario" in err and "Traceback" not in err


def test_negative_ipopt_samples_is_rejected(capsys):
    assert main(["bench", "mpc", "--ipopt-samples", "-1", "--scenarios", "straight-2m"]) == 2
    assert "--ipopt-samples" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_mpc_prints_the_figures(capsys):
    """One scenario on the twin (the IPOPT reference is tested in tests/controller/nmpc)."""
    assert main(["bench", "mpc", "--json", "--no-progress", "--scenarios", "straight-2m",
                 "--ipopt-samples", "0"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("solve_ms_p50", "solve_ms_p99", "solve_ms_max", "horizon_steps", "dt_s",
                "ipopt_ms_p50", "speedup_vs_ipopt", "failures", "scenarios"):
        assert key in out
    assert out["horizon_steps"] == 20 and out["dt_s"] == 0.05 and out["horizon_s"] == 2.0
    assert out["intervals_s"] == [0.05] * 8 + [0.1] * 8 + [0.2] * 4  # fine first, coarse later
    (run,) = out["scenarios"]
    assert run["scenario"] == "straight-2m" and run["all_reached"] and not run["spilled"]
    assert out["ipopt_samples"] == 0 and out["ipopt_ms_p50"] is None
    assert out["control_ticks"] == run["control_steps"] > 0
    assert 0 < out["solve_ms_p50"] <= out["solve_ms_p99"] <= out["solve_ms_max"]
    assert out["qp_backend"] in ("native-hpipm", "casadi-hpipm")


@pytest.mark.slow
def test_native_backend_missing_is_a_clear_error(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("SLOSHLESS_HPIPM_DIR", str(tmp_path))
    assert main(["bench", "mpc", "--no-progress", "--scenarios", "straight-2m",
                 "--ipopt-samples", "0", "--qp-backend", "native"]) == 2
    err = capsys.readouterr().err
    assert "--qp-backend native" in err and str(tmp_path) in err and "Traceback" not in err


def test_bench_fallback_bad_times_are_a_clear_error(capsys):
    assert main(["bench", "fallback", "--scenarios", "straight-2m", "--at", "soon"]) == 2
    err = capsys.readouterr().err
    assert "--at" in err and "Traceback" not in err
    assert main(["bench", "fallback", "--scenarios", "straight-2m", "--at", "-1"]) == 2
    assert "--at" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_fallback_reports_the_safe_stop(capsys):
    """A failure at 1.3 s of straight-2m (slowing down near the goal): stopped, cup kept."""
    assert main(["bench", "fallback", "--json", "--no-progress", "--scenarios", "straight-2m",
                 "--at", "1.3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs_total"] == 1 and out["unsafe"] == 0
    (run,) = out["runs"]
    assert run["scenario"] == "straight-2m" and run["fail_at_s"] == 1.3
    assert run["stopped"] and run["safe"] and not run["spilled"] and not run["cup_fell"]
    assert 0 < run["stop_time_s"] < 4.0 and run["tray_speed_mps"] > 0.05


@pytest.mark.slow
def test_bench_telemetry_runs_a_real_service_and_clients(capsys):
    """A short run: every client got frames, in order (the figures are the command's to print;
    no speed is asserted here)."""
    assert main(["bench", "telemetry", "--clients", "3", "--seconds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["clients"] == 3 and out["recording"] is True
    assert out["per_client_hz_min"] > 0 and out["clients_disconnected"] == 0
    assert out["out_of_order_frames"] == 0 and out["bytes_per_frame"] > 500
    for phase in ("loop_with_clients", "loop_without_clients"):
        assert {"late_ms_p95_median", "late_ms_max", "measured_hz_median", "overruns",
                "service_cpu_percent"} <= set(out[phase])


def test_bench_telemetry_refuses_bad_counts(capsys):
    assert main(["bench", "telemetry", "--clients", "0"]) == 2
    assert "--clients" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_obstacles_prints_the_issue_keys(capsys):
    """The thrown-ball scenario and one seeded random throw, in the issue's output form."""
    assert main(["bench", "obstacles", "--json", "--no-progress", "--scenarios", "thrown-ball",
                 "--throws", "1", "--seed", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"scenarios", "throws"}
    (row,) = out["scenarios"]
    assert set(row) == {"scenario", "reached", "collisions", "min_clearance_m", "spilled",
                        "time_s"}
    assert row["scenario"] == "thrown-ball" and row["reached"] and row["collisions"] == 0
    assert out["throws"] == {"n": 1, "dodged": 1, "spilled": 0}


def test_bench_obstacles_bad_throws_is_a_clear_error(capsys):
    assert main(["bench", "obstacles", "--throws", "-2"]) == 2
    assert "--throws" in capsys.readouterr().err
    for bad in ("1.5:0.3", "0.3", "a:b", "0:1"):
        assert main(["bench", "obstacles", "--warning", bad]) == 2
        assert "--warning" in capsys.readouterr().err
    assert main(["bench", "obstacles", "--bins", "0"]) == 2
    assert "--bins" in capsys.readouterr().err
    assert main(["bench", "obstacles", "--feasibility"]) == 2
    assert "--feasibility: only with --warning" in capsys.readouterr().err


def test_random_throws_with_a_warning_leave_a_hand_and_reach_their_aim_in_it() -> None:
    """Each throw's flight is its warning, drawn in the range; it leaves a hand 0.8-1.6 m up
    (a short throw with upright's upward speed would start below the floor) and passes its aim
    point at its hit time; without a warning, the default throws are unchanged."""
    import numpy as np

    from sloshless.sims.throws import LAUNCH_HEIGHT_M, random_throws

    t = np.linspace(0.0, 3.0, 31)
    p_tray = np.column_stack([np.linspace(0.0, 2.0, 31), np.zeros(31), np.full(31, 0.8)])
    throws = random_throws(12, 5, t, p_tray, (0.8, 2.0), warning=(0.3, 0.6))
    for th in throws:
        b = th.ball
        assert 0.3 <= th.warning_s <= 0.6 and th.t_hit >= th.warning_s
        assert LAUNCH_HEIGHT_M[0] <= b.position[2] <= LAUNCH_HEIGHT_M[1]
        dt = th.t_hit - b.launch_t
        z = b.position[2] + b.velocity[2] * dt - 0.5 * 9.81 * dt * dt
        assert z == pytest.approx(0.8 + 0.05, abs=1e-6)  # the aim: 5 cm above the tray
    plain = random_throws(3, 5, t, p_tray, (0.8, 2.0))
    assert [round(th.warning_s, 3) for th in plain] == [
        round(2.0 / float(np.hypot(*th.ball.velocity[:2])), 3) for th in plain]


def test_bench_estop_bad_input_is_a_clear_error(capsys):
    assert main(["bench", "estop", "--scenarios", "straight-2m", "--at", "soon"]) == 2
    err = capsys.readouterr().err
    assert "--at" in err and "Traceback" not in err
    assert main(["bench", "estop", "--scenarios", "nowhere", "--at", "1.0"]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_bench_optimal_bad_input_is_a_clear_error(capsys):
    assert main(["bench", "optimal", "--n", "1", "--scenarios", "straight-2m"]) == 2
    err = capsys.readouterr().err
    assert "--n" in err and "Traceback" not in err
    assert main(["bench", "optimal", "--scenarios", "nowhere"]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_bench_optimal_names_what_it_excludes(capsys):
    assert main(["bench", "optimal", "--scenarios", "crossing", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenarios"] == [] and out["ratio_mean"] is None
    assert [e["scenario"] for e in out["excluded"]] == ["crossing"]
    assert "moving obstacles" in out["excluded"][0]["reason"]
