"""Every REST body and the telemetry frame round-trips through JSON; requests are strict."""

from __future__ import annotations

import json

import pytest
from pydantic import BaseModel, ValidationError

from sloshless.app import schemas as s
from sloshless.controller.cup import CupConfig
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload
from sloshless.controller.trajectory_schema import CheckResult, TrajectoryCheckRequest


def _frame() -> s.TelemetryFrame:
    return s.TelemetryFrame(
        seq=3, t=1.25,
        base=s.BaseFrame(x=1.0, y=-0.5, yaw=0.3, v=0.2, omega=-0.1),
        arm=s.ArmFrame(q=[0.1] * 6, dq=[0.0] * 6),
        tray=s.TrayFrame(position=[0.5, 0.0, 0.8], quaternion=[1.0, 0.0, 0.0, 0.0], tilt_deg=0.1,
                         speed_mps=0.3, acc_mps2=0.9),
        cup=s.CupFrame(position=[0.5, 0.0, 0.8], quaternion=[1.0, 0.0, 0.0, 0.0], slip_m=0.001,
                       tilt_deg=0.2, fell=False),
        water=s.WaterFrame(slosh_deg=2.0, wall_rise_m=0.001, spill_margin=0.97, spilled=False,
                           surface_normal=[0.0, 0.03, 0.9995]),
        objects=[s.ObjectFrame(name="left", shape="cylinder", position=[0.4, 0.06, 0.8],
                               quat_wxyz=[1.0, 0.0, 0.0, 0.0], slip_m=0.001, tilt_deg=0.2,
                               fell=False,
                               water=s.ObjectWaterFrame(slosh_deg=2.0, spill_margin=0.97,
                                                        wall_rise_m=0.001,
                                                        normal=[0.0, 0.03, 0.9995],
                                                        rise_azimuth_deg=-90.0, spilled=False)),
                 s.ObjectFrame(name="bottle", shape="cylinder", observed=False,
                               position=[0.4, -0.06, 0.8], quat_wxyz=[1.0, 0.0, 0.0, 0.0],
                               slip_m=None, tilt_deg=None, fell=None)],
        controller=s.ControllerFrame(name="nmpc", status="ok", solve_ms=3.2),
        goal=s.GoalRef(id="g1", status="active"), estop=False,
        bridge=s.BridgeHealth(name="sim", connected=True, ok=True),
        loop=s.LoopFrame(late_ms=0.4, on_time=True),
        predicted_tray_path=[[0.5, 0.0, 0.8], [0.6, 0.0, 0.8]],
        obstacles=[s.ObstacleFrame(name="walker", shape="cylinder", position=[2.5, 1.4, 0.0],
                                   velocity=[0.0, -0.6, 0.0], radius=0.25, height=1.8,
                                   clearance_m=1.2)],
        min_clearance_m=1.2)


EXAMPLES: dict[type[BaseModel], BaseModel] = {
    s.ErrorResponse: s.ErrorResponse(detail="position.2: too high",
                                     errors=[s.FieldError(field="position.2", reason="too high")]),
    s.GoalRequest: s.GoalRequest(position=[1.0, 2.0, 0.7], yaw=0.5, controller="nmpc", queue=True,
                                 timeout_s=30.0),
    s.GoalResponse: s.GoalResponse(id="g1", status="failed", reason="timeout", message="late",
                                   position=[1.0, 2.0, 0.7], yaw=0.5, controller="nmpc",
                                   queue=False, timeout_s=60.0, created_t=0.0, started_t=0.1,
                                   finished_t=60.2, distance_m=0.3),
    s.EstopResponse: s.EstopResponse(estop=True, aborted=["g1", "g2"]),
    s.ResetResponse: s.ResetResponse(t=0.0, base_pose=[0.0, 0.0, 0.0], q=[1.0] * 6,
                                     canceled=["g3"]),
    s.CupRequest: s.CupRequest(radius=0.04, height=0.12, fill_height=0.08, mass=0.1,
                               friction=0.6),
    s.CupResponse: s.CupResponse(cup=CupConfig(), water_mass_kg=0.27, freeboard_m=0.03,
                                 applied_to=["bridge", "controllers"]),
    s.HealthResponse: s.HealthResponse(
        status="ok",
        loop=s.LoopHealth(running=True, on_time=True, rate_hz=100.0, measured_hz=99.0,
                          late_ms_p95=0.5, late_ms_max=1.0, overruns=0, ticks=100),
        bridge=s.BridgeHealth(name="sim", connected=True, ok=True),
        viewer=s.ViewerHealth(enabled=True, port=8080, measured_hz=30.0), estop=False,
        default_controller="nmpc",
        controllers=[s.ControllerAvailability(name="rl", available=False, reason="no torch")],
        auth=True,
        mocap=[s.TrackHealth(name="walker", topic="/vrpn_client_node/walker/pose", state="stale",
                             age_s=0.4, rate_hz=0.0, received=120, rejected=1,
                             message="duplicate stamp (2.0 s ago)"),
               s.TrackHealth(name="ball", topic="/vrpn_client_node/ball/pose", state="missing")]),
    s.PayloadRequest: s.PayloadRequest.model_validate(s.WAITER_PAYLOAD),
    s.PayloadResponse: s.PayloadResponse.of(Payload.model_validate(s.WAITER_PAYLOAD),
                                            ["bridge", "controllers"]),
    s.TelemetryFrame: _frame(),
    s.ObstaclesResponse: s.ObstaclesResponse(
        obstacles=[Obstacle(name="ball", shape="sphere", radius=0.11, position=(1.0, -2.0, 0.6),
                            velocity=(0.0, 2.67, 3.68), ballistic=True, launch_t=3.5)],
        t=2.5, applied_to=["bridge", "controllers", "telemetry"]),
}


def test_every_message_has_an_example() -> None:
    missing = [m.__name__ for m in s.MESSAGES if m not in EXAMPLES
               and m not in (TrajectoryCheckRequest, CheckResult)]
    assert missing == []


@pytest.mark.parametrize("model", list(EXAMPLES), ids=lambda m: m.__name__)
def test_round_trip(model: type[BaseModel]) -> None:
    original = EXAMPLES[model]
    text = original.model_dump_json()
    again = model.model_validate_json(text)
    assert again == original
    assert json.loads(again.model_dump_json()) == json.loads(text)


def test_trajectory_models_round_trip() -> None:
    req = TrajectoryCheckRequest.model_validate({
        "joint_names": ["base_x", "base_y", "base_yaw", *[f"j2n6s300_joint_{i}" for i in
                                                           range(1, 7)]],
        "points": [{"positions": [0.0] * 3 + [4.8, 2.9, 1.0, 4.2, 1.4, 1.3],
                    "time_from_start": {"secs": 0, "nsecs": 0}},
                   {"positions": [0.1] + [0.0] * 2 + [4.8, 2.9, 1.0, 4.2, 1.4, 1.3],
                    "time_from_start": {"secs": 1, "nsecs": 0}}]})
    assert TrajectoryCheckRequest.model_validate_json(req.model_dump_json()) == req


@pytest.mark.parametrize("body, field", [
    ({"position": [1.0, 2.0]}, "position"),
    ({"position": [1.0, 2.0, 3.0, 4.0]}, "position"),
    ({"position": [1.0, "2", 0.5]}, "position.1"),
    ({"position": [1.0, True, 0.5]}, "position.1"),
    ({"position": [1.0, 2.0, float("nan")]}, "position.2"),
    ({"position": [1.0, 2.0, float("inf")]}, "position.2"),
    ({"position": [1.0, 2.0, 0.5], "yaw": "0"}, "yaw"),
    ({"position": [1.0, 2.0, 0.5], "yaw": float("-inf")}, "yaw"),
    ({"position": [1.0, 2.0, 0.5], "queue": "yes"}, "queue"),
    ({"position": [1.0, 2.0, 0.5], "timeout_s": -1.0}, "timeout_s"),
    ({"position": [1.0, 2.0, 0.5], "speed": 3}, "speed"),
    ({}, "position"),
])
def test_goal_request_rejects(body: dict, field: str) -> None:
    with pytest.raises(ValidationError) as info:
        s.GoalRequest.model_validate(body)
    locs = {".".join(str(p) for p in e["loc"]) for e in info.value.errors()}
    assert field in locs


def test_cup_request_rejects_nan_and_unknown_fields() -> None:
    with pytest.raises(ValidationError):
        s.CupRequest.model_validate({"fill_height": float("nan")})
    with pytest.raises(ValidationError):
        s.CupRequest.model_validate({"colour": "red"})
    with pytest.raises(ValidationError):
        s.CupRequest.model_validate({"height": 0.1, "fill_height": 0.1})


def test_payload_request_is_strict_and_names_the_object() -> None:
    bad = [dict(o) for o in s.WAITER_PAYLOAD]
    bad[2]["mass"] = "0.15"
    with pytest.raises(ValidationError):
        s.PayloadRequest.model_validate(bad)
    bad[2]["mass"] = True
    with pytest.raises(ValidationError):
        s.PayloadRequest.model_validate(bad)
    bad = [dict(o) for o in s.WAITER_PAYLOAD]
    bad[3]["on"] = "plate"
    with pytest.raises(s.PayloadError) as info:
        s.PayloadRequest.model_validate({"objects": bad}).to_payload()
    assert s.payload_error_field(str(info.value), bad) == (
        "objects.3.on", "object 'espresso': no object named 'plate'")
    assert s.object_error_field(["objects", 0], "fill_height: above the rim", bad) == (
        "objects.0.fill_height", "object 'left': above the rim")
    assert s.object_error_field(["objects", 1, "mass"], "must be > 0", bad) == (
        "objects.1.mass", "object 'bottle': must be > 0")


def test_payload_response_places_the_stack_on_its_support() -> None:
    r = s.PayloadResponse.of(Payload.model_validate(s.WAITER_PAYLOAD))
    by = {p.name: p for p in r.placements}
    assert by["espresso"].support == "saucer" and by["espresso"].liquid
    assert by["espresso"].base_tray == pytest.approx([0.065, 0.0, 0.012])
    assert by["bottle"].freeboard_m is None and by["left"].freeboard_m == pytest.approx(0.03)


def test_the_payload_example_is_the_shipped_waiter() -> None:
    """The OpenAPI example of ``PUT /api/payload`` is ``sims/scenarios/waiter.yaml``'s payload."""
    from sloshless.sims.scenario import load_payload, scenarios_dir

    shipped = load_payload(scenarios_dir() / "waiter.yaml")
    assert Payload.model_validate(s.WAITER_PAYLOAD) == shipped
