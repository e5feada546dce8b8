"""Motion-capture tracks (app.bridges.mocap) on synthetic PoseStamped streams: the velocity from
the stamps, bad poses refused with their reason, staleness, and the settings that declare them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.app.bridges.mocap import MocapTracks
from sloshless.app.settings import MocapSettings, load_settings
from sloshless.controller.cup import GRAVITY
from tests.app.rosbridge_peer import pose_stamped

TOPIC = "/vrpn_client_node/walker/pose"
BALL = "/vrpn_client_node/ball/pose"
T0 = 1_765_000_000.0  # the mocap's clock (Unix time), s
LATENCY = 0.004  # s from stamp to arrival, at least


def _tracks(**kw) -> MocapTracks:
    return MocapTracks(MocapSettings(obstacles=[
        {"name": "walker", "shape": "cylinder", "radius": 0.25, "height": 1.8,
         "offset": [0.0, 0.0, -1.8]},
        {"name": "ball", "shape": "sphere", "radius": 0.11}], **kw))


def _feed(tracks: MocapTracks, topic: str, path, t_from: float, t_to: float, hz: float = 100.0,
          clock_offset: float = -T0 + 10.0, jitter=None) -> float:
    """Publish ``path(t)`` (m) stamped ``T0 + t`` for t in [t_from, t_to); arrival on the
    bridge's clock: stamp + clock_offset + LATENCY (+ jitter). Returns the last arrival."""
    n = round((t_to - t_from) * hz)
    arrival = 0.0
    for i in range(n):
        t = t_from + i / hz
        extra = 0.0 if jitter is None else jitter()
        arrival = T0 + t + clock_offset + LATENCY + extra
        assert tracks.on_message(topic, pose_stamped(T0 + t, path(t)), arrival) == ""
    return arrival


def _walker(t: float) -> tuple[float, float, float]:
    return (2.0 + 0.6 * t, 1.0 - 0.3 * t, 1.8)  # a helmet marker 1.8 m up, walking


def _health(tracks: MocapTracks, name: str, now: float):
    return next(h for h in tracks.health(now) if h.name == name)


def test_constant_velocity_from_the_stamps_placed_on_the_bridge_clock() -> None:
    tracks = _tracks()
    rng = np.random.default_rng(0)
    # network jitter on arrival (0..20 ms) must not matter: the velocity is the stamps'
    now = _feed(tracks, TOPIC, _walker, 0.0, 1.0, jitter=lambda: float(rng.uniform(0, 0.02)))
    (ob,) = tracks.obstacles(now)
    assert ob.name == "walker" and ob.shape == "cylinder" and not ob.ballistic
    assert ob.velocity == pytest.approx((0.6, -0.3, 0.0), abs=1e-4)
    assert ob.position == pytest.approx((2.0 + 0.6 * 0.99, 1.0 - 0.3 * 0.99, 0.0), abs=1e-4)
    # the latest stamp on the bridge's clock: stamp + the smallest (arrival - stamp) of the
    # window: the latency, and what is left of the jitter (its least over 10 poses)
    assert 0.0 <= ob.launch_t - (10.0 + 0.99 + LATENCY) < 0.005
    # extrapolated by the one definition of motion, as the NMPC predicts it
    assert ob.position_at(ob.launch_t + 0.5)[:2] == pytest.approx(
        [2.0 + 0.6 * 1.49, 1.0 - 0.3 * 1.49], abs=1e-4)
    h = _health(tracks, "walker", now)
    assert h.state == "ok" and h.rate_hz == pytest.approx(100.0) and h.received == 100
    assert h.rejected == 0 and h.age_s == pytest.approx(now - ob.launch_t)
    assert _health(tracks, "ball", now).state == "missing"


def test_noise_gives_a_close_velocity_and_a_still_body_is_static() -> None:
    tracks = _tracks()
    rng = np.random.default_rng(1)

    def noisy(path):
        return lambda t: tuple(np.asarray(path(t)) + rng.normal(0.0, 0.0005, 3))  # 0.5 mm

    _feed(tracks, TOPIC, noisy(_walker), 0.0, 1.0)
    now = _feed(tracks, BALL, noisy(lambda t: (0.5, 0.5, 0.11)), 0.0, 1.0)
    walker, ball = tracks.obstacles(now)
    assert np.allclose(walker.velocity, (0.6, -0.3, 0.0), atol=0.05)
    assert ball.velocity is None and not ball.moving  # below static_speed_mps: no drift
    assert ball.position == pytest.approx((0.5, 0.5, 0.11), abs=0.002)


def test_a_thrown_ball_is_ballistic_with_its_velocity_now() -> None:
    tracks = _tracks()
    v0 = np.array([0.0, 2.67, 3.68])  # upright's throw

    def ball(t: float):
        p = np.array([1.0, -2.0, 0.6]) + v0 * t
        p[2] -= 0.5 * GRAVITY * t * t
        return tuple(p)

    now = _feed(tracks, BALL, ball, 0.0, 0.3)
    (ob,) = tracks.obstacles(now)
    t = 0.29
    assert ob.ballistic and _health(tracks, "ball", now).ballistic
    # (exact but for the stamps' float resolution: 0.24 us at 1.8e9 s)
    assert ob.velocity == pytest.approx((0.0, 2.67, 3.68 - GRAVITY * t), abs=1e-4)
    assert ob.position == pytest.approx(ball(t), abs=1e-5)
    # a walker is not: its vertical acceleration is nil
    _feed(tracks, TOPIC, _walker, 0.0, 0.3)
    assert not next(o for o in tracks.obstacles(now) if o.name == "walker").ballistic
    # off: never ballistic, and the vertical velocity is the mean over the window (0.19..0.29 s)
    off = _tracks(ballistic_tolerance_mps2=0.0)
    _feed(off, BALL, ball, 0.0, 0.3)
    (ob,) = off.obstacles(now)
    assert not ob.ballistic and ob.velocity[2] == pytest.approx(3.68 - GRAVITY * 0.24, abs=1e-3)


@pytest.mark.parametrize("msg, why", [
    ({"header": {"stamp": {"secs": 1, "nsecs": 0}, "frame_id": "world"},
      "pose": {"position": {"x": float("nan"), "y": 0.0, "z": 1.0}}}, "position.x is not finite"),
    ({"header": {"stamp": {"secs": 1, "nsecs": 0}, "frame_id": "world"},
      "pose": {"position": {"x": "1", "y": 0.0, "z": 1.0}}}, "position.x is not a number"),
    ([1, 2, 3], "the message is list, not an object"),
    ({"pose": {"position": {"x": 0.0, "y": 0.0, "z": 1.0}}}, "lacks 'header'"),
    ({"header": {"stamp": 5, "frame_id": "world"}, "pose": {"position": {}}},
     "header.stamp is not an object"),
    ({"header": {"stamp": {"secs": 0, "nsecs": 0}, "frame_id": "world"},
      "pose": {"position": {"x": 0.0, "y": 0.0, "z": 1.0}}}, "does not stamp its poses"),
], ids=["nan", "string", "not-an-object", "no-header", "bad-stamp", "zero-stamp"])
def test_unreadable_poses_are_refused_with_the_reason(msg, why: str) -> None:
    tracks = _tracks()
    got = tracks.on_message(TOPIC, msg, 1.0)
    assert got.startswith("bad pose:") and why in got
    h = _health(tracks, "walker", 1.5)
    assert h.state == "missing" and h.rejected == 1 and why in h.message
    assert h.message.endswith("(0.5 s ago)")
    assert tracks.obstacles(1.5) == ()


def test_another_frame_duplicates_and_out_of_order_poses_are_refused() -> None:
    tracks = _tracks()
    now = _feed(tracks, TOPIC, _walker, 0.0, 0.5)
    got = tracks.on_message(TOPIC, pose_stamped(T0 + 0.5, _walker(0.5), frame_id="map"), now)
    assert got == "frame 'map' is not the world frame 'world' (rosbridge.mocap.frame_id)"
    assert tracks.on_message(TOPIC, pose_stamped(T0 + 0.49, _walker(0.49)), now) == \
        "duplicate stamp"
    late = tracks.on_message(TOPIC, pose_stamped(T0 + 0.45, _walker(0.45)), now)
    assert late.startswith("out of order: stamped 0.040 s before the last pose")
    (ob,) = tracks.obstacles(now)
    assert ob.velocity == pytest.approx((0.6, -0.3, 0.0), abs=1e-4)  # unchanged by them
    h = _health(tracks, "walker", now)
    assert h.rejected == 3 and h.received == 50 and "out of order" in h.message
    # a ROS 2 stamp ({sec, nanosec}) reads the same
    ros2 = pose_stamped(T0 + 0.5, _walker(0.5))
    ros2["header"]["stamp"] = {"sec": int(T0), "nanosec": 500_000_000}
    assert tracks.on_message(TOPIC, ros2, now + 0.01) == ""
    assert _health(tracks, "walker", now + 0.01).received == 51


def test_a_jump_is_an_outlier_until_it_persists() -> None:
    tracks = _tracks()
    now = _feed(tracks, TOPIC, _walker, 0.0, 0.5)
    far = (10.0, 10.0, 1.8)  # a marker swap: 8 m off
    got = tracks.on_message(TOPIC, pose_stamped(T0 + 0.5, far), now + 0.01)
    assert got.startswith("jump: ") and "from where the track predicts it" in got
    _feed(tracks, TOPIC, _walker, 0.51, 0.6)  # the track goes on where it was
    (ob,) = tracks.obstacles(now + 0.1)
    assert ob.velocity == pytest.approx((0.6, -0.3, 0.0), abs=1e-4)
    for i in range(3):  # three in a row: the body really is there now
        tracks.on_message(TOPIC, pose_stamped(T0 + 0.6 + 0.01 * i, far), now + 0.11 + 0.01 * i)
    (ob,) = tracks.obstacles(now + 0.13)
    assert ob.position == pytest.approx((10.0, 10.0, 0.0)) and ob.velocity is None
    h = _health(tracks, "walker", now + 0.13)
    assert h.rejected == 3 and "3 in a row: restarted the track there" in h.message


def test_the_mocap_clock_stepping_back_restarts_the_track() -> None:
    tracks = _tracks()
    _feed(tracks, TOPIC, _walker, 0.0, 0.5)
    # at t = 0.5 s the mocap PC's clock steps an hour back: its stamps are T0 - 3600 + t
    back = -T0 + 10.0 + 3600.0
    for t in (0.5, 0.51):
        got = tracks.on_message(TOPIC, pose_stamped(T0 - 3600.0 + t, _walker(t)),
                                T0 - 3600.0 + t + back + LATENCY)
        assert got.startswith("out of order")
    # the third in a row restarts the track; it goes on from there
    _feed(tracks, TOPIC, lambda t: _walker(t + 3600.0), 0.52 - 3600.0, 0.7 - 3600.0,
          clock_offset=back)
    end = 10.0 + 0.69 + LATENCY
    (ob,) = tracks.obstacles(end)
    assert ob.velocity == pytest.approx((0.6, -0.3, 0.0), abs=1e-5)
    assert ob.launch_t == pytest.approx(end, abs=1e-5)  # placed by the new offset
    h = _health(tracks, "walker", end)
    assert h.state == "ok" and h.rejected == 2 and "restarted the track there" in h.message


def test_a_stale_track_stays_where_it_went_stale_and_grows_never_dropped() -> None:
    tracks = _tracks(stale_s=0.25, stale_growth_mps=1.0, stale_max_growth_m=0.5)
    last = _feed(tracks, TOPIC, _walker, 0.0, 1.0)
    (ok,) = tracks.obstacles(last)
    t_stale = ok.launch_t + 0.25
    assert tracks.obstacles(t_stale - 1e-6) == (ok,)
    (ob,) = tracks.obstacles(t_stale + 0.2)
    h = _health(tracks, "walker", t_stale + 0.2)
    assert h.state == "stale" and h.rate_hz == 0.0 and h.age_s == pytest.approx(0.45)
    assert ob.velocity is None  # no longer moving ...
    assert ob.position == pytest.approx(tuple(ok.position_at(t_stale)))  # ... where it went stale
    assert ob.radius == pytest.approx(0.25 + 0.2) and ob.height == pytest.approx(1.8 + 0.2)
    assert tracks.obstacles(t_stale + 0.25)[0].radius == pytest.approx(0.25 + 0.3)  # 0.1 m steps
    assert tracks.obstacles(t_stale + 0.26)[0] is tracks.obstacles(t_stale + 0.29)[0]
    (ob,) = tracks.obstacles(t_stale + 60.0)  # an hour later: still there, grown by the cap
    assert ob.radius == pytest.approx(0.75) and ob.position[2] == 0.0
    # a stale sphere grows upwards from the floor; a missing track is no obstacle
    _feed(tracks, BALL, lambda t: (0.5, 0.5, 0.11), 0.0, 0.1)
    ball = next(o for o in tracks.obstacles(t_stale + 60.0) if o.name == "ball")
    assert ball.radius == pytest.approx(0.61) and ball.position[2] == pytest.approx(0.61)
    # a pose after the gap restarts it: ok again, no velocity fitted across the gap
    tracks.on_message(TOPIC, pose_stamped(T0 + 5.0, _walker(5.0)), 15.0 + LATENCY)
    (ob, _) = tracks.obstacles(15.0 + LATENCY)
    assert ob.radius == 0.25 and ob.velocity is None
    assert _health(tracks, "walker", 15.0 + LATENCY).state == "ok"


def test_below_the_floor_and_out_of_bounds_are_refused_small_noise_is_floored() -> None:
    tracks = _tracks()
    now = 10.0
    got = tracks.on_message(BALL, pose_stamped(T0, (0.0, 0.0, -0.5)), now)
    assert got == "below the floor: z = -0.500 m (check the offset)"
    assert tracks.on_message(BALL, pose_stamped(T0, (0.0, 0.0, 0.08)), now) == ""
    assert tracks.obstacles(now)[0].position[2] == pytest.approx(0.11)
    got = tracks.on_message(TOPIC, pose_stamped(T0, (150.0, 0.0, 1.8)), now)
    assert got.startswith("estimate refused: position: must have |x|, |y| <= 100 m")


def test_settings_declare_tracks_with_one_line_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    m = MocapSettings(obstacles=[{"name": "pillar", "shape": "cylinder", "radius": 0.1,
                                  "height": 2.0},
                                 {"name": "ball", "shape": "sphere", "radius": 0.11,
                                  "topic": "/optitrack/ball"}])
    assert [m.topic_of(o) for o in m.obstacles] == ["/vrpn_client_node/pillar/pose",
                                                    "/optitrack/ball"]
    monkeypatch.setenv("SLOSHLESS_ROSBRIDGE__MOCAP__OBSTACLES",
                       '[{"name": "ball", "shape": "sphere", "radius": 0.11}]')
    assert load_settings().rosbridge.mocap.obstacles[0].radius == 0.11
    for bad, why in [
        ('[{"name": "ball", "shape": "sphere"}]', "radius: a sphere needs radius"),
        ('[{"name": "ball", "shape": "sphere", "radius": 0.1, "height": 1}]',
         "height: not a field of a sphere"),
        ('[{"name": "b", "shape": "sphere", "radius": 0.1, "position": [0, 0, 1]}]',
         "Extra inputs are not permitted"),
        ('[{"name": "b", "shape": "sphere", "radius": 0.1}, {"name": "b", "shape": "sphere", '
         '"radius": 0.2}]', "name b is tracked twice"),
    ]:
        monkeypatch.setenv("SLOSHLESS_ROSBRIDGE__MOCAP__OBSTACLES", bad)
        with pytest.raises(ValueError, match="rosbridge.mocap") as err:
            load_settings()
        assert why in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ValueError, match="contain {name}"):
        MocapSettings(topic_pattern="/vrpn/pose")
    assert math.isclose(MocapSettings().stale_s, 0.25)
