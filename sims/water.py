"""The water in a container of the twin: a :class:`controller.water_drive.WaterDrive` driven by
the container body's own motion, and its force back on that body.

Every ``water_every`` physics steps the container's motion over the interval drives the pendulum
(:meth:`WaterDrive.update`: finite differences of the body's origin velocity and angular
velocity). The pendulum's force on the container is then held until the next water step.

The container body (:mod:`sims.cup_body`) already carries the sloshing mass ``m1`` rigidly at its
calm position ``r0``; what is applied here is the pendulum's true force at the pivot plus ``m1``
times the rigid specific force at ``r0`` at that point (removing the rigid share). Net force:
only the part due to the water moving relative to the container; at rest, zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import WaterDrive


class CupWater:
    """The slosh state of one container's water and its force on the container.

    Args:
        params: the container's pendulum.
    """

    def __init__(self, params: SloshParams) -> None:
        self.params = params
        self.drive = WaterDrive(params)
        self.F_world_pivot = np.zeros(3)  # force at the pivot, N, world axes
        self.F_world_r0 = np.zeros(3)  # rigid-share correction at r0, N, world axes
        self.forces = ([0.0] * 3, [0.0] * 3)  # the two as lists of floats, for pybullet
        self._r0 = np.array([0.0, 0.0, params.bob_rest_height])
        self._pivot = np.asarray(params.p_cup_pivot, dtype=float)
        self._pivot_f = tuple(float(v) for v in params.p_cup_pivot)
        self._r0_z = float(params.bob_rest_height)

    @property
    def sim(self):
        """The :class:`controller.slosh.SloshSimulator`."""
        return self.drive.sim

    @property
    def first_spill_t(self) -> float | None:
        """Time of the first spill since the reset, s."""
        return self.drive.first_spill_t

    def reset(self, R_world_cup: np.ndarray) -> None:
        """Calm water in a container at rest with orientation ``R_world_cup``."""
        self.drive.reset(R_world_cup)
        self._set_forces(R_world_cup)

    def update(self, t: float, dt: float, R_world_cup: np.ndarray, v_world_cup: np.ndarray,
               omega_world: np.ndarray) -> None:
        """Advance the water by ``dt`` s to time ``t`` (s) given the container's state at ``t``
        (see :meth:`WaterDrive.update`; world axes, m/s, rad/s).

        Raises:
            ValueError: the pendulum diverged (the water is lost).
        """
        self.drive.update(t, dt, R_world_cup, v_world_cup, omega_world)
        self._set_forces(R_world_cup)

    def _set_forces(self, R_world_cup: np.ndarray) -> None:
        d = self.drive
        # f_r0 = f_cup + alpha x r0 + omega x (omega x r0), r0 = (0, 0, z0), in floats
        fx, fy, fz = d.f_cup.tolist()
        wx, wy, wz = d.omega_cup.tolist()
        ax, ay, az = d.alpha_cup.tolist()
        z0 = self._r0_z
        ux, uy, uz = wy * z0 - wz * 0.0, wz * 0.0 - wx * z0, wx * 0.0 - wy * 0.0  # omega x r0
        f_r0 = np.array([
            fx + (ay * z0 - az * 0.0) + (wy * uz - wz * uy),
            fy + (az * 0.0 - ax * z0) + (wz * ux - wx * uz),
            fz + (ax * 0.0 - ay * 0.0) + (wx * uy - wy * ux),
        ])
        self.F_world_pivot = R_world_cup @ d.reaction_force_cup()
        self.F_world_r0 = R_world_cup @ (self.params.slosh_mass * f_r0)
        self.forces = (self.F_world_pivot.tolist(), self.F_world_r0.tolist())

    def points_world(self, p_world_cup: Sequence[float], R_world_cup: Sequence[float]
                     ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """World positions (m) of the pivot and of the bob's calm position ``r0``, from the
        container's origin (m) and orientation as nine row-major floats; plain floats."""
        px, py, pz = self._pivot_f
        R, z0 = R_world_cup, self._r0_z
        x, y, z = p_world_cup
        pivot = (x + (R[0] * px + R[1] * py + R[2] * pz), y + (R[3] * px + R[4] * py + R[5] * pz),
                 z + (R[6] * px + R[7] * py + R[8] * pz))
        return pivot, (x + R[2] * z0, y + R[5] * z0, z + R[8] * z0)

    @property
    def surface_normal_cup(self) -> np.ndarray:
        """Upward unit normal of the free surface, container frame."""
        return self.drive.surface_normal_cup

    @property
    def rise_azimuth_deg(self) -> float:
        """Direction of the highest wall point in the container's xy plane, deg."""
        return self.drive.rise_azimuth_deg
