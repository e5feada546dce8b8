"""Small geometric helpers of the 3D view. Quaternions ``[w, x, y, z]``, world frame z up."""

from __future__ import annotations

import math

import numpy as np

#: Water colour stops by spill margin: calm blue, yellow at half the freeboard, red spilled.
_MARGIN_STOPS = ((1.0, (40, 120, 255)), (0.5, (255, 200, 0)), (0.0, (230, 30, 30)))


def margin_color(margin: float) -> tuple[int, int, int]:
    """RGB of the water surface for a spill margin (1 calm, <= 0 spilled)."""
    m = min(1.0, max(0.0, float(margin)))
    for (m_hi, c_hi), (m_lo, c_lo) in zip(_MARGIN_STOPS, _MARGIN_STOPS[1:], strict=False):
        if m >= m_lo:
            s = (m - m_lo) / (m_hi - m_lo)
            return tuple(int(round(lo + s * (hi - lo))) for lo, hi in zip(c_lo, c_hi, strict=True))
    return _MARGIN_STOPS[-1][1]


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """``[w, x, y, z]`` of a rotation by ``yaw`` (rad) about world z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def quat_z_to(n: np.ndarray) -> tuple[float, float, float, float]:
    """``[w, x, y, z]`` of the shortest rotation taking +z to the unit vector ``n``."""
    n = np.asarray(n, float)
    n = n / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, n))
    if c < -0.999999:
        return (0.0, 1.0, 0.0, 0.0)
    axis = np.cross(z, n)
    w = 1.0 + c
    q = np.array([w, *axis])
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)


def quat_rotate(q: list[float] | np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v`` for a quaternion ``[w, x, y, z]``."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    u = np.array([x, y, z])
    v = np.asarray(v, float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def floor_hit(origin: tuple[float, float, float],
              direction: tuple[float, float, float]) -> tuple[float, float] | None:
    """Where a ray meets the floor z = 0, as ``(x, y)``, or None if it points away from it."""
    oz, dz = float(origin[2]), float(direction[2])
    if abs(dz) < 1e-9:
        return None
    s = -oz / dz
    if s <= 0:
        return None
    return float(origin[0] + s * direction[0]), float(origin[1] + s * direction[1])


#: Where the view looks at the robot from, in the base frame (x ahead, y left, z up): its right
#: side, a little ahead of it and above, so the tray's pitch (the water's tilt while it drives
#: ahead) is seen edge on and the robot drives to the right of the picture.
VIEW_FROM = (0.75, -1.0, 0.45)
#: The view's vertical field of view (rad; viser's default, 75 deg, makes the robot small).
VIEW_FOV_RAD = math.radians(50.0)
#: Up of the view (world z).
UP = np.array([0.0, 0.0, 1.0])


def camera_basis(position: np.ndarray, look_at: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit ``(forward, right, up)`` of a camera at ``position`` looking at ``look_at`` (world,
    z up; the view's up is world z)."""
    f = np.asarray(look_at, float) - np.asarray(position, float)
    f /= np.linalg.norm(f)
    r = np.cross(f, UP)
    r /= np.linalg.norm(r)
    return f, r, np.cross(r, f)


def in_view(points: np.ndarray, position: np.ndarray, look_at: np.ndarray, fov_rad: float,
            aspect: float, fill: float = 1.0) -> np.ndarray:
    """Whether each world point (N x 3, m) lies in the view: in front of the camera and within
    ``fill`` of its half-widths (``fov_rad`` vertical, ``aspect`` width / height)."""
    f, r, u = camera_basis(position, look_at)
    v = np.asarray(points, float).reshape(-1, 3) - np.asarray(position, float)
    z = v @ f
    ty = math.tan(fov_rad / 2) * fill
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = (v @ r) / z, (v @ u) / z
    return (z > 0.05) & (np.abs(x) <= ty * aspect) & (np.abs(y) <= ty)


def frame_points(points: np.ndarray, yaw: float, fov_rad: float, aspect: float,
                 fill: float = 0.75, target: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Camera ``(position, look_at)`` (world, m) that shows every point (N x 3, m) within
    ``fill`` of the view's half-widths, looking from :data:`VIEW_FROM` turned by the base's
    ``yaw`` (rad) at ``target`` (default: the points' bounding-box centre), as close as that
    allows (bisection on the distance, 1 mm)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2 if target is None \
        else np.asarray(target, float)
    d = quat_rotate(yaw_quat(yaw), np.asarray(VIEW_FROM, float))
    d /= np.linalg.norm(d)
    near, far = 0.05, 50.0
    while far - near > 1e-3:
        mid = (near + far) / 2
        if in_view(pts, centre + mid * d, centre, fov_rad, aspect, fill).all():
            far = mid
        else:
            near = mid
    return centre + far * d, centre
