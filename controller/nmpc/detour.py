"""A base path around static obstacles: shortest path in a visibility graph of inflated discs.

Each static obstacle's footprint is a disc in the floor plane (a sphere's or cylinder's radius, a
box's half diagonal) inflated by the robot's half width and a margin
(:func:`inflated_discs`). The nodes are the start, the goal and the corners of a regular polygon
*circumscribed* about each inflated disc (so an edge between two neighbouring corners stays outside
the disc); an edge joins two nodes that see each other (the segment between them keeps out of
every disc); Dijkstra's algorithm gives the shortest path. Discs that contain the start or the goal
are shrunk to pass just inside them (a start next to an obstacle can still leave). Nothing here
plans around moving obstacles: the NMPC does that locally.

Units: m, world frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sloshless.controller.obstacles import Obstacle

#: Corners of the polygon around each disc.
POLYGON_SIDES = 16


def inflated_discs(obstacles: Sequence[Obstacle], inflate: float) -> list[tuple[float, float,
                                                                                 float]]:
    """``(x, y, radius)`` of each obstacle's footprint disc grown by ``inflate`` (m)."""
    out = []
    for ob in obstacles:
        rho, _, rounding = ob.capsule()
        x, y, _ = ob.position
        out.append((float(x), float(y), rho + rounding + inflate))
    return out


def prepared_discs(discs: Sequence[tuple[float, float, float]] | np.ndarray,
                   points: Sequence[Sequence[float]]) -> np.ndarray:
    """``discs`` as an ``(n, 3)`` array, each disc that holds one of ``points`` (x, y; m)
    shrunk to pass just inside it (a start next to an obstacle can still leave)."""
    D = np.array(discs, dtype=float).reshape(-1, 3)
    for p in points:
        if D.size:
            inside = np.linalg.norm(D[:, :2] - np.asarray(p, float)[:2], axis=1)
            D[:, 2] = np.where(inside < D[:, 2], np.maximum(inside - 1e-3, 0.0), D[:, 2])
    return D


def points_clear(points: np.ndarray, discs: np.ndarray) -> bool:
    """Whether every point of ``points`` ``(m, 2)`` is outside every disc ``(n, 3)``."""
    if discs.size == 0:
        return True
    d = np.linalg.norm(np.asarray(points, float)[:, None, :] - discs[None, :, :2], axis=2)
    return bool(np.all(d >= discs[None, :, 2] * (1.0 - 1e-9)))


def segment_clear(a: np.ndarray, b: np.ndarray, discs: np.ndarray) -> bool:
    """Whether the segment ``a``-``b`` keeps out of every disc ``(n, 3)``."""
    if discs.size == 0:
        return True
    d = b - a
    L2 = float(d @ d)
    c = discs[:, :2]
    if L2 < 1e-12:
        dist = np.linalg.norm(c - a, axis=1)
    else:
        s = np.clip(((c - a) @ d) / L2, 0.0, 1.0)
        dist = np.linalg.norm(a + s[:, None] * d - c, axis=1)
    return bool(np.all(dist >= discs[:, 2] * (1.0 - 1e-9)))


def detour(start: Sequence[float], goal: Sequence[float],
           discs: Sequence[tuple[float, float, float]] | np.ndarray) -> list[np.ndarray]:
    """The corners (``(2,)`` arrays, without start and goal) of the shortest path from ``start``
    to ``goal`` (x, y, m) around ``discs``; ``[]`` when the straight line is clear or no path
    exists (the NMPC is then left to keep clear on its own)."""
    a, b = np.asarray(start[:2], float), np.asarray(goal[:2], float)
    D = prepared_discs(discs, (a, b))
    if segment_clear(a, b, D):
        return []
    k = np.arange(POLYGON_SIDES) * 2 * math.pi / POLYGON_SIDES
    grow = 1.0 / math.cos(math.pi / POLYGON_SIDES) * (1 + 1e-6)
    ring = np.column_stack([np.cos(k), np.sin(k)]) * grow
    corners = (D[:, None, :2] + D[:, None, 2:3] * ring[None, :, :]).reshape(-1, 2)
    outside = np.all(np.linalg.norm(corners[:, None, :] - D[None, :, :2], axis=2) >= D[:, 2],
                     axis=1)
    N = np.vstack([a, b, corners[outside]])
    n = len(N)
    W = np.linalg.norm(N[:, None, :] - N[None, :, :], axis=2)
    W[~_visible(N, D)] = math.inf
    dist = np.full(n, math.inf)
    prev = np.full(n, -1)
    dist[0] = 0.0
    done = np.zeros(n, dtype=bool)
    while True:  # Dijkstra on the dense visibility graph
        u = int(np.argmin(np.where(done, math.inf, dist)))
        if done[u] or not math.isfinite(dist[u]) or u == 1:
            break
        done[u] = True
        better = ~done & (dist[u] + W[u] < dist)
        dist[better] = dist[u] + W[u, better]
        prev[better] = u
    if not math.isfinite(dist[1]):
        return []
    path, v = [], int(prev[1])
    while v > 0:
        path.append(N[v])
        v = int(prev[v])
    return path[::-1]


def _visible(N: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``(n, n)``: whether the segment between each two of the points ``N`` ``(n, 2)`` keeps out
    of every disc ``(m, 3)`` (as :func:`segment_clear`, for all pairs at once)."""
    a = N[:, None, None, :]
    d = N[None, :, None, :] - a
    c = D[None, None, :, :2]
    L2 = np.sum(d * d, axis=-1)
    s = np.clip(np.sum((c - a) * d, axis=-1) / np.maximum(L2, 1e-12), 0.0, 1.0)
    dist = np.linalg.norm(a + s[..., None] * d - c, axis=-1)
    return np.all(dist >= D[None, None, :, 2] * (1.0 - 1e-9), axis=-1)
