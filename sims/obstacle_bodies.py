"""The scene's obstacles in the twin: kinematic pybullet bodies, contacts and clearances.

Each :class:`controller.obstacles.Obstacle` is a massless (kinematic) pybullet body of its
shape, put at :meth:`Obstacle.position_at` (with its velocity) before every physics step, so
pybullet's contact solver sees it move: a ball that hits the payload knocks it. It does not
collide with the floor.

After every physics step the contact points between each obstacle and the robot (any link: base,
arm, tray) and every payload body are read (``getContactPoints``): an obstacle *collides* while
one of them has a non-positive distance, and each start of such contact after at least
:data:`EVENT_GAP_S` without one counts as one *collision event* (a ball glancing off the tray and
the cup in one pass is one event). Clearance (``getClosestPoints``, the distance between the
surfaces, negative when they interpenetrate) is measured every control tick, and at every
collision: the smallest distance from the robot and the payload on one side to any obstacle on
the other, up to :data:`CLEARANCE_RANGE_M`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sloshless.controller.obstacles import Obstacle

#: Clearances beyond this (m) are reported as this.
CLEARANCE_RANGE_M = 10.0
#: Contact of one obstacle that resumes within this (s) continues the same collision event.
EVENT_GAP_S = 0.1


@dataclass
class ObstacleMetrics:
    """How close one obstacle came since the last reset.

    Attributes:
        name: the obstacle's name.
        min_clearance_m: smallest distance to the robot or payload, m (<= 0: touched).
        collided: it touched the robot or the payload at some point.
        collisions: separate contact events.
    """

    name: str
    min_clearance_m: float = CLEARANCE_RANGE_M
    collided: bool = False
    collisions: int = 0


@dataclass
class _Body:
    obstacle: Obstacle
    body: int
    static: bool = False  # never moves (no velocity): placed once
    in_contact: bool = False
    last_contact_t: float = -float("inf")
    clearance_m: float = CLEARANCE_RANGE_M
    metrics: ObstacleMetrics = field(default_factory=lambda: ObstacleMetrics(""))


class ObstacleBodies:
    """The obstacles of one twin.

    Args:
        client: the twin's pybullet client.
        floor: the floor body (obstacles do not collide with it).
    """

    def __init__(self, client: Any, floor: int) -> None:
        self._c = client
        self._floor = floor
        self._bodies: list[_Body] = []
        self._moving: list[_Body] = []  # those with a velocity (moved every physics step)

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The obstacles, in order."""
        return tuple(b.obstacle for b in self._bodies)

    def set(self, obstacles: tuple[Obstacle, ...] | list[Obstacle], t: float) -> None:
        """Replace the obstacles (their records start afresh), placed for time ``t`` (s)."""
        self.remove()
        c = self._c
        for ob in obstacles:
            if ob.shape == "sphere":
                shape = c.createCollisionShape(c.GEOM_SPHERE, radius=float(ob.radius))
            elif ob.shape == "cylinder":
                shape = c.createCollisionShape(c.GEOM_CYLINDER, radius=float(ob.radius),
                                               height=float(ob.height))
            else:
                shape = c.createCollisionShape(
                    c.GEOM_BOX, halfExtents=[float(s) / 2 for s in ob.size])
            body = c.createMultiBody(0.0, shape, -1, list(self._centre(ob, t)), [0, 0, 0, 1])
            c.setCollisionFilterPair(body, self._floor, -1, -1, 0)
            c.changeDynamics(body, -1, restitution=0.3, lateralFriction=0.5)
            self._bodies.append(_Body(ob, body, static=ob.velocity is None,
                                      metrics=ObstacleMetrics(ob.name)))
        self._moving = [b for b in self._bodies if not b.static]

    def replace(self, obstacles: tuple[Obstacle, ...] | list[Obstacle], t: float) -> None:
        """Replace the obstacles, keeping the records of those whose name stays."""
        old = {b.obstacle.name: b.metrics for b in self._bodies}
        self.set(obstacles, t)
        for b in self._bodies:
            if b.obstacle.name in old:
                b.metrics = old[b.obstacle.name]

    def remove(self) -> None:
        """Remove every obstacle body."""
        for b in self._bodies:
            self._c.removeBody(b.body)
        self._bodies = []
        self._moving = []

    def reset_records(self) -> None:
        """Clearance and collision records start afresh."""
        for b in self._bodies:
            b.metrics = ObstacleMetrics(b.obstacle.name)
            b.in_contact = False
            b.last_contact_t = -float("inf")

    @staticmethod
    def _centre(ob: Obstacle, t: float) -> np.ndarray:
        return ob.position_at(t) + ob.centre_offset

    def move(self, t: float) -> None:
        """Put every obstacle where it is at time ``t`` (s), moving with its velocity then (a
        static one stays where :meth:`set` put it, at rest)."""
        c = self._c
        for b in self._moving:
            ob = b.obstacle
            c.resetBasePositionAndOrientation(b.body, self._centre(ob, t).tolist(), [0, 0, 0, 1])
            c.resetBaseVelocity(b.body, ob.velocity_at(t).tolist(), [0.0, 0.0, 0.0])

    def detect_contacts(self, targets: frozenset[int] | list[int], t: float) -> None:
        """Read the contacts of the last physics step (ending at ``t``, s) between each obstacle
        and ``targets`` (pybullet body ids: the robot and the payload bodies); count each new
        collision event."""
        c = self._c
        for b in self._bodies:
            touching = False
            depth = np.inf
            for pt in c.getContactPoints(bodyA=b.body):
                if pt[2] in targets and pt[8] <= 0.0:
                    touching = True
                    depth = min(depth, pt[8])
            if touching:
                if t - b.last_contact_t > EVENT_GAP_S:
                    b.metrics.collisions += 1
                b.metrics.collided = True
                b.last_contact_t = t
                b.metrics.min_clearance_m = min(b.metrics.min_clearance_m, float(depth))
            b.in_contact = touching

    def measure_clearance(self, targets: list[int]) -> None:
        """Distance between each obstacle and the nearest of ``targets``, now (m)."""
        c = self._c
        for b in self._bodies:
            d = CLEARANCE_RANGE_M
            for tgt in targets:
                for pt in c.getClosestPoints(b.body, tgt, CLEARANCE_RANGE_M):
                    d = min(d, float(pt[8]))
            b.clearance_m = d
            b.metrics.min_clearance_m = min(b.metrics.min_clearance_m, d)

    @property
    def clearances(self) -> list[float]:
        """Each obstacle's clearance at the last measurement, m."""
        return [b.clearance_m for b in self._bodies]

    @property
    def metrics(self) -> list[ObstacleMetrics]:
        """Each obstacle's record (copies)."""
        return [ObstacleMetrics(**vars(b.metrics)) for b in self._bodies]

    def bodies(self) -> list[int]:
        """The pybullet body ids."""
        return [b.body for b in self._bodies]

