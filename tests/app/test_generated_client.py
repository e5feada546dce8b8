"""A client generated from the live service's OpenAPI spec works as generated.

A real ``sloshless serve`` (with a token, the baseline controller) serves ``/openapi.json``;
``openapi-python-client`` (the test extra) generates a package from it into ``tmp_path`` exactly
as a user would (``openapi-python-client generate --path spec.json --meta none``); the test imports
that package and, through it alone, reads the health and the telemetry, sends a goal, reads the
goal back until it is reached and lists the goals. Without the token the same calls answer 401,
parsed as the spec's ``ErrorResponse``. If the generator refuses the spec or the client it makes
breaks, the spec is what needs fixing (app/api, app/schemas), not the client."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.app.helpers import near_goal, serve_running, wait_for

TOKEN = "generated-client-token"
PACKAGE = "sloshless_client"


def generate(spec_text: str, where: Path) -> subprocess.CompletedProcess:
    """``openapi-python-client generate`` of ``spec_text`` into ``where / PACKAGE``."""
    exe = Path(sys.executable).with_name("openapi-python-client")
    if not exe.exists():
        pytest.skip("openapi-python-client (the test extra) is not installed")
    spec = where / "openapi.json"
    spec.write_text(spec_text)
    bin_dir = str(Path(sys.executable).parent)  # its post-generation hook runs ruff from PATH
    env = {**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}
    return subprocess.run([str(exe), "generate", "--path", str(spec), "--meta", "none",
                           "--output-path", str(where / PACKAGE)], cwd=where, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture
def client_package(tmp_path: Path):
    """Imports the generated package from ``tmp_path`` (and forgets it afterwards)."""
    sys.path.insert(0, str(tmp_path))
    try:
        yield lambda name: importlib.import_module(f"{PACKAGE}.{name}" if name else PACKAGE)
    finally:
        sys.path.remove(str(tmp_path))
        for mod in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
            del sys.modules[mod]


@pytest.mark.slow
def test_a_generated_client_sends_a_goal_and_reads_it_back(tmp_path, client_package) -> None:
    with serve_running("--controller", "baseline",
                       env={"SLOSHLESS_TOKEN": TOKEN, "SLOSHLESS_DATA_DIR": str(tmp_path)}
                       ) as (_, http, port):
        spec = http.get("/openapi.json")
        assert spec.status_code == 200, spec.text
        gen = generate(spec.text, tmp_path)
        assert gen.returncode == 0, gen.stdout + gen.stderr
        # a warning means parts of the spec were left out of the client
        assert "Warning" not in gen.stdout + gen.stderr, gen.stdout + gen.stderr
        from openapi_python_client.strings import snake_case  # the generator's module names

        for path, ops in spec.json()["paths"].items():  # every operation has its function
            for method, op in ops.items():
                fn = client_package(f"api.{snake_case(op['tags'][0])}."
                                    f"{snake_case(op['operationId'])}")
                assert callable(fn.sync_detailed), (method, path)

        root = client_package("")
        goals = client_package("api.goals")
        models = client_package("models")
        health_api = client_package("api.health.health_api_health_get")
        state_api = client_package("api.telemetry.state_api_state_get")
        post_goal = client_package("api.goals.post_goal_api_goals_post")
        get_goal = client_package("api.goals.get_goal_api_goals_goal_id_get")
        list_goals = client_package("api.goals.list_goals_api_goals_get")
        assert goals.__name__.endswith("api.goals")

        url = f"http://127.0.0.1:{port}"
        client = root.AuthenticatedClient(base_url=url, token=TOKEN,
                                          raise_on_unexpected_status=True)
        anonymous = root.Client(base_url=url, raise_on_unexpected_status=True)

        health = health_api.sync(client=anonymous)  # the one route without the token
        assert isinstance(health, models.HealthResponse), health
        assert health.auth is True, health

        frame = state_api.sync(client=client)
        assert isinstance(frame, models.TelemetryFrame), frame
        assert len(frame.tray.position) == 3 and frame.objects[0].name == "cup"

        refused = post_goal.sync_detailed(client=anonymous, body=models.GoalRequest(
            position=near_goal()))
        assert refused.status_code == 401 and isinstance(refused.parsed, models.ErrorResponse)

        body = models.GoalRequest(position=near_goal(), yaw=0.0, controller="baseline")
        sent = post_goal.sync_detailed(client=client, body=body)
        assert sent.status_code == 201 and isinstance(sent.parsed, models.GoalResponse), sent
        gid = sent.parsed.id
        assert sent.parsed.position == pytest.approx(near_goal())

        def finished():
            g = get_goal.sync(client=client, goal_id=gid)
            return g if g.status.value not in ("pending", "active") else None

        done = wait_for(finished, timeout=60.0, period=0.2)
        assert isinstance(done, models.GoalResponse) and done.status.value == "reached", done
        assert done.controller == "baseline" and done.distance_m < 0.01
        assert [g.id for g in list_goals.sync(client=client)] == [gid]
        # the raw service agrees with what the client parsed
        raw = http.get(f"/api/goals/{gid}", headers={"Authorization": f"Bearer {TOKEN}"}).json()
        assert raw == done.to_dict(), (raw, done.to_dict())

        # a body read through the client goes back through it: the payload, and the e-stop
        get_payload = client_package("api.twin.get_payload_api_payload_get")
        put_payload = client_package("api.twin.put_payload_api_payload_put")
        payload = get_payload.sync(client=client)
        mug = {**payload.to_dict()["objects"][0], "name": "mug"}
        put = put_payload.sync(client=client, body=models.PayloadRequest.from_dict(
            {"objects": [mug]}))
        assert isinstance(put, models.PayloadResponse), put
        assert [o.name for o in get_payload.sync(client=client).objects] == ["mug"]
        estop = client_package("api.estop.estop_api_estop_post")
        release = client_package("api.estop.release_api_estop_release_post")
        assert estop.sync(client=client).estop is True
        assert release.sync(client=client).estop is False
