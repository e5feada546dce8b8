"""A trajectory played in the 3D view: the check's track thinned to the view's rate, and a ghost
of the robot (a real viser server's scene) placed at the frame of the time."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.app.viewer.geometry import margin_color, quat_rotate
from sloshless.app.viewer.trajectory_playback import PlaybackFrames, TrajectoryPlayer
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.trajectory_check import check_with_track, load_trajectory
from tests.app.api.test_api_retime import EXAMPLES


@pytest.fixture(scope="module")
def dash():
    """The shipped spilling dash: its verdict and track (500 Hz, 2 s of settling)."""
    return check_with_track(load_trajectory(EXAMPLES / "violent_dash.json"))


def test_frames_keep_the_ends_and_every_brush_of_the_rim(dash) -> None:
    verdict, track = dash
    f = PlaybackFrames.from_track(track, 30.0, "dash")
    assert f.t[0] == 0.0 and f.duration_s == pytest.approx(verdict.checked_s)
    assert np.diff(f.t) == pytest.approx(np.full(f.t.size - 1, 1 / 30), abs=2.1e-3)
    assert f.base[-1] == pytest.approx(track.base[-1]) and f.q[0] == pytest.approx(track.q[0])
    # each frame's margin is the least since the frame before: the spill shows even at 1 Hz
    coarse = PlaybackFrames.from_track(track, 1.0)
    assert coarse.t.size == 5  # 0, 1, 2, 3 s and the last sample (3.1 s)
    assert verdict.min_spill_margin < 0
    assert coarse.margins.min() == pytest.approx(verdict.min_spill_margin)
    assert f.margins.min() == pytest.approx(verdict.min_spill_margin)
    # normals in the world: the tray's rotation applied to the tray-axes normals
    k = f.index_at(0.8)
    j = int(np.searchsorted(track.t, f.t[k]))
    assert f.normals[0, k] == pytest.approx(track.tray_rotation[j] @ track.surface_normals[0, j])
    assert f.index_at(-1.0) == 0 and f.index_at(99.0) == f.t.size - 1


def test_the_ghost_follows_the_clock_loops_and_hides(dash) -> None:
    import viser

    from sloshless.app.viewer.scene import RobotNodes

    verdict, track = dash
    robot = RobotModel()
    now = [100.0]
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        ghost = RobotNodes(server, robot, track.payload, prefix="/playback", ghost=True)
        assert not ghost.visible  # nothing plays yet
        player = TrajectoryPlayer(ghost, clock=lambda: now[0])
        player.step()
        assert not ghost.visible
        frames = PlaybackFrames.from_track(track, 30.0, "dash")
        playing = player.play(frames, speed=0.5, verdict=verdict)
        assert playing.verdict is verdict
        now[0] += 1.625  # 0.8125 s of the trajectory at half speed: the water near the rim
        player.step()
        assert ghost.visible
        k = frames.index_at(0.8125)
        base = np.asarray(ghost._base.position)
        assert base[:2] == pytest.approx(frames.base[k, :2])
        p, _ = robot.frame_pose(tuple(frames.base[k]), frames.q[k], TRAY_FRAME)
        cup = ghost.objects[0]
        assert np.asarray(cup.frame.position) == pytest.approx(
            p + quat_rotate(frames.tray_wxyz[k], ghost.places[0]), abs=1e-6)
        assert tuple(cup.surface.color) == margin_color(float(frames.margins[0, k]))
        assert player.status()[1] == pytest.approx(0.8125)
        now[0] += 100.0  # past the end: the last frame held
        player.step()
        assert player.status()[1] == pytest.approx(frames.duration_s)
        assert np.asarray(ghost._base.position)[0] == pytest.approx(frames.base[-1, 0])
        player.play(frames, speed=1.0, loop=True)
        now[0] += frames.duration_s + 0.5  # looped round once
        assert player.status()[1] == pytest.approx(0.5)
        player.stop()
        player.step()
        assert not ghost.visible and player.status() == (None, 0.0)
    finally:
        server.stop()
