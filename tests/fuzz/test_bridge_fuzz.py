"""Fuzzed robot and motion-capture messages through the rosbridge bridge's decoding
(app.bridges.rosbridge_msgs, RosbridgeBridge's reader, app.bridges.mocap): a message is taken
with finite values, or refused with a one-line reason (the robot is held); nothing raises out of
the reader, and nothing non-finite reaches the loop's state or the tracked obstacles."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from sloshless.app.bridges import rosbridge_msgs as msgs
from sloshless.app.bridges.mocap import MocapTracks
from sloshless.app.bridges.rosbridge import RosbridgeBridge
from sloshless.app.errors import BridgeError
from sloshless.app.settings import MocapSettings, RosbridgeSettings
from tests.app.rosbridge_peer import JOINT_ORDER, pose_stamped
from tests.fuzz.strategies import FUZZ, assert_finite, assert_one_line, json_value, mutated

JS_TOPIC = "/j2n6s300_driver/out/joint_state"
ODOM_TOPIC = "/odometry/filtered"
POSE_TOPIC = "/vrpn_client_node/ball/pose"
T0 = 1_765_000_000.0  # the mocap's clock, s

JOINT_STATE = {"header": {"seq": 0, "stamp": {"secs": 1, "nsecs": 0}, "frame_id": ""},
               "name": JOINT_ORDER, "position": [0.5, 1.3, 4.2, 1.0, 2.9, 4.8, 0.5, 0.5],
               "velocity": [0.0, 0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.0], "effort": [0.0] * 8}
ODOMETRY = {"header": {"stamp": {"secs": 1, "nsecs": 0}, "frame_id": "odom"},
            "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": 1.0, "y": -0.5, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": 0.38, "w": 0.92}},
                     "covariance": [0.0] * 4},
            "twist": {"twist": {"linear": {"x": 0.4, "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": 0.2}},
                      "covariance": [0.0] * 4}}
POSE = pose_stamped(T0, (1.0, 2.0, 0.5))


def _decoded_or_refused(parse, msg) -> tuple | None:
    try:
        out = parse(msg)
    except ValueError as exc:
        assert_one_line(exc)
        return None
    assert_finite(out, parse.__name__)
    return out


@FUZZ
@given(st.one_of(mutated(JOINT_STATE, max_mutations=4), json_value))
@example(msg={**JOINT_STATE, "position": [10**400] * 8})  # OverflowError from math.isfinite
@example(msg={**JOINT_STATE, "name": [["a"], "b"]})  # unhashable names: TypeError
@example(msg=[1, 2])  # not an object: AttributeError
def test_joint_states_decode_or_are_refused(msg) -> None:
    out = _decoded_or_refused(msgs.parse_joint_state, msg)
    if out is not None:
        assert len(out[0]) == len(out[1]) == 6


@FUZZ
@given(st.one_of(mutated(ODOMETRY, max_mutations=4), json_value))
@example(msg={**ODOMETRY, "twist": {"twist": {"linear": {"x": -(10**400)},
                                              "angular": {"z": 0.0}}}})
def test_odometry_decodes_or_is_refused(msg) -> None:
    _decoded_or_refused(msgs.parse_odometry, msg)


@FUZZ
@given(st.one_of(mutated(POSE, max_mutations=4), json_value))
@example(msg={**POSE, "header": {"stamp": {"secs": 10**400}, "frame_id": "world"}})
def test_poses_decode_or_are_refused(msg) -> None:
    _decoded_or_refused(msgs.parse_pose_stamped, msg)


@pytest.fixture(scope="module")
def bridge() -> RosbridgeBridge:
    """A rosbridge bridge that is never connected: its reader is fed the messages directly."""
    return RosbridgeBridge(RosbridgeSettings(mocap=MocapSettings(obstacles=[
        {"name": "ball", "shape": "sphere", "radius": 0.11}])))


def _publish(topic: str, msg: object) -> str:
    return json.dumps({"op": "publish", "topic": topic, "msg": msg})


raw_messages = st.one_of(
    st.builds(_publish, st.just(JS_TOPIC), mutated(JOINT_STATE, max_mutations=3)),
    st.builds(_publish, st.just(ODOM_TOPIC), mutated(ODOMETRY, max_mutations=3)),
    st.builds(_publish, st.just(POSE_TOPIC), mutated(POSE, max_mutations=3)),
    mutated({"op": "publish", "topic": JS_TOPIC, "msg": JOINT_STATE}).map(json.dumps),
    mutated({"op": "status", "level": "error", "id": "x", "msg": "no"}).map(json.dumps),
    json_value.map(json.dumps),
    st.text(max_size=40),
    st.binary(max_size=40),
)


@FUZZ
@given(st.lists(raw_messages, min_size=1, max_size=6))
def test_the_reader_takes_any_message_and_the_state_stays_finite(bridge, raws) -> None:
    for raw in raws:
        bridge._on_message(raw)  # never raises: a raise would end the reader task
    try:
        reading = bridge.read()
    except BridgeError:
        return  # no whole state yet: the loop holds the robot
    s = reading.state
    for v in (s.base_pose, s.base_twist, s.q, s.dq):
        assert np.all(np.isfinite(v))
    for ob in reading.obstacles or ():
        assert_finite(ob, "tracked obstacle")


@st.composite
def pose_streams(draw: st.DrawFn) -> list[tuple[object, float]]:
    """Poses of a ball at 100 Hz, some stamped out of order, far off or at the epoch, some
    mutated, with their arrival times on the bridge's (monotonic) clock, s."""
    out = []
    for i in range(draw(st.integers(1, 12))):
        t = T0 + draw(st.sampled_from([i / 100] * 3 + [0.0, -1.0, 1e-7, 1e9, -T0, -T0 + 1e-300]))
        msg = pose_stamped(t, (1.0 + 0.02 * i, 0.5, max(0.11, 1.0 - 0.05 * i)))
        if draw(st.integers(0, 3)) == 0:
            msg = draw(mutated(msg, max_mutations=2))
        out.append((msg, 10.0 + i / 100 + draw(st.sampled_from([0.0, 0.0, 1e-3, 50.0]))))
    return out


def _stamped(secs: float) -> dict:
    return {"header": {"stamp": {"secs": secs, "nsecs": 0}, "frame_id": "world"},
            "pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.5}}}


@FUZZ
@given(pose_streams())
@example(stream=[(_stamped(1e-300), 10.0), (_stamped(2e-300), 10.01)])  # ZeroDivisionError
def test_mocap_tracks_take_any_pose_stream(stream) -> None:
    tracks = MocapTracks(MocapSettings(obstacles=[
        {"name": "ball", "shape": "sphere", "radius": 0.11}]))
    for msg, arrival in stream:
        why = tracks.on_message(POSE_TOPIC, msg, arrival)  # never raises
        assert isinstance(why, str) and "\n" not in why
        for now in (10.0, 10.5, 100.0):
            for ob in tracks.obstacles(now):
                assert_finite(ob, "tracked obstacle")
        assert all(isinstance(h.message, str) for h in tracks.health(10.0))
