"""``sloshless bench load``: a short soak against a real service (the baseline controller: no
NMPC build) reports consistent counts; bad flags are one-line errors. No speed is asserted: the
figures are the command's to print."""

from __future__ import annotations

import json

import pytest

from sloshless.app.cli import main


def test_a_short_soak_reports_consistent_figures(capsys):
    code = main(["bench", "load", "--json", "--minutes", "0.06", "--controller", "baseline",
                 "--rest-clients", "2", "--ws-clients", "3", "--hogs", "1", "--sample-s", "1",
                 "--targets", "--no-progress"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert code == (0 if out["targets"]["met"] else 1)
    assert out["targets"]["checked"] and out["soak"] and out["controller"] == "baseline"
    if code == 1:  # the misses are named on stderr, one line
        assert "targets missed" in captured.err and "Traceback" not in captured.err
        assert all(m in captured.err for m in out["targets"]["missed"])
    assert out["load"] == {"rest_clients": 2, "ws_clients": 3, "hogs": 1, "viewer": False,
                           "recording": True}

    loop = out["loop"]
    assert loop["ticks"] > 0 and loop["measured_hz"] > 0 and loop["target_hz"] == 100.0
    assert 0.0 <= loop["late_ms_p50"] <= loop["late_ms_p99"] <= loop["late_ms_max"]
    assert 0 <= loop["overruns"] <= loop["ticks"] <= loop["since_start"]["ticks"]

    goals = out["goals"]
    assert goals["posted"] >= 1 and len(goals["list"]) >= goals["posted"]
    ended = ("reached", "failed", "aborted", "canceled", "refused", "error")
    assert sum(goals[k] for k in ended) == len(goals["list"])  # every goal's end recorded
    assert all(g["status"] in ended for g in goals["list"])
    assert goals["list"][0]["target"] == 0 and goals["list"][0]["id"] is not None

    rest = out["rest"]
    assert rest["clients"] == 2 and rest["requests"] > 0 and rest["errors"] == 0
    assert 0 < rest["latency_ms_p50"] <= rest["latency_ms_p99"] <= rest["latency_ms_max"]
    ws = out["websocket"]
    assert ws["clients"] == 3 and ws["frames"] > 0 and ws["disconnected"] == 0
    assert 0 < ws["per_client_hz_min"] <= ws["per_client_hz_median"]
    assert ws["out_of_order_frames"] == 0

    svc = out["service"]
    assert svc["rss_mib_start"] > 0 and svc["threads_start"] > 1 and svc["fds_start"] > 3
    assert out["service_exit_code"] == 0 and out["watchdog_trips"] == 0
    assert out["recordings"]["files_end"] >= 1 and out["recordings"]["within_limits"]
    hist = out["history"]  # every goal posted is in the history with the status it ended with
    assert hist["integrity"] == "ok" and hist["goals"] == goals["posted"] == hist["posted"]
    assert hist["missing"] == [] and hist["mismatched"] == [] and hist["consistent"]
    assert len(out["samples"]) >= 2 and out["machine"]["cores"] >= 1


@pytest.mark.parametrize(("argv", "flag"), [
    (["--seconds", "0"], "--seconds"),
    (["--seconds", "nan"], "--seconds"),
    (["--minutes", "-1"], "--minutes"),
    (["--ws-clients", "-1"], "--ws-clients"),
    (["--hogs", "99"], "--hogs"),
    (["--sample-s", "0"], "--sample-s"),
    (["--scenario", "no-such-scenario"], "no-such-scenario"),
    (["--recording-file-mb", "0.5"], "--recording-file-mb"),
])
def test_bad_flags_are_one_line_errors(capsys, argv, flag):
    assert main(["bench", "load", *argv]) == 2
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err and err.count("\n") == 1


def test_seconds_and_minutes_together_are_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "load", "--seconds", "5", "--minutes", "1"])
    assert exc.value.code == 2
    assert "--minutes" in capsys.readouterr().err
