"""The one place where a container's motion drives its slosh pendulum.

Everything that simulates water from a container's motion (the twin's cup bodies, the RL
environments, the service's estimate for a real robot, the trajectory check) goes through here:

- :func:`container_motion`: a container's pose and velocity from the tray frame's motion and the
  container's place ``base`` on the tray (``Liquid.base``): ``R = R_tray`` (containers are never
  yawed or tilted against the tray), ``p = p_tray + R_tray base``,
  ``v = v_tray + omega x (R_tray base)``, ``omega = omega_tray``.
- :func:`container_drive`: the pendulum's drive from the tray frame's *analytic* acceleration
  (vectorised over samples): the container frame's specific force
  ``f_cup = R^T (a_tray + alpha x r + omega x (omega x r) - g_world)`` (``r = R_tray base``), its
  angular velocity ``R^T omega`` and angular acceleration ``R^T alpha``, all in the container
  frame.
- :class:`WaterDrive`: one container's :class:`controller.slosh.SloshSimulator` stepped either
  from sampled velocities (:meth:`WaterDrive.update`: the acceleration, the angular acceleration
  and the mid-interval angular velocity by finite differences over each interval), or from a
  drive already known (:meth:`WaterDrive.step`), and kicked by an instant change of the
  container's velocity (:meth:`WaterDrive.velocity_step`).

Frames: the container ("cup") frame has its origin at the centre of the container's bottom, z
along its axis; "world" is whatever inertial frame the caller's motion is in, z up (gravity
``-GRAVITY`` along z). SI units throughout.

Typical use (a real robot's telemetry: the tray from forward kinematics, one liquid ``lq``)::

    drive = WaterDrive(SloshParams.from_cup(lq.cup))
    drive.reset(R_world_tray)                       # calm, at rest
    ...every tick (t in s, dt since the last tick):
    _, R, v, w = container_motion(p_tray, R_world_tray, v_tray, omega_tray, lq.base)
    drive.update(t, dt, R, v, w)
    drive.sim.spill_margin, drive.surface_normal_cup, drive.rise_azimuth_deg, drive.first_spill_t
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.cup import GRAVITY
from sloshless.controller.slosh import SloshParams, SloshSimulator

G_WORLD = np.array([0.0, 0.0, -GRAVITY])


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``numpy.cross`` costs ~20x more on tiny arrays)."""
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]])


def equilibrium_state(f_cup: np.ndarray) -> np.ndarray:
    """Pendulum state ``(a, b, 0, 0)`` hanging along ``-f_cup`` (calm water under a steady
    specific force ``f_cup``, container frame, m/s^2)."""
    n = -np.asarray(f_cup, dtype=float)
    n = n / np.linalg.norm(n)
    b = math.asin(float(np.clip(n[1], -1.0, 1.0)))
    a = math.atan2(float(n[0]), float(-n[2]))
    return np.array([a, b, 0.0, 0.0])


def container_motion(p_world_tray: np.ndarray, R_world_tray: np.ndarray,
                     v_world_tray: np.ndarray, omega_world: np.ndarray, base: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A container's frame motion from the tray frame's.

    Args:
        p_world_tray: tray frame origin, m (3).
        R_world_tray: tray orientation (3, 3).
        v_world_tray: velocity of the tray frame origin, m/s, world axes (3).
        omega_world: angular velocity of the tray, rad/s, world axes (3).
        base: the container's base centre in the tray frame, m (3) (``Liquid.base``).

    Returns:
        ``(p_world_cup, R_world_cup, v_world_cup, omega_world)``: position (m), orientation,
        velocity of the container frame origin (m/s) and angular velocity (rad/s), world axes.
    """
    r = R_world_tray @ np.asarray(base, dtype=float)
    v = np.asarray(v_world_tray, dtype=float) + _cross(np.asarray(omega_world, float), r)
    return np.asarray(p_world_tray, float) + r, R_world_tray, v, np.asarray(omega_world, float)


def container_drive(R_world_tray: np.ndarray, a_world_tray: np.ndarray, omega_world: np.ndarray,
                    alpha_world: np.ndarray, base: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pendulum drive of a container at ``base`` from the tray's analytic motion.

    Args (one sample (3,) / (3, 3), or S samples (S, 3) / (S, 3, 3)):
        R_world_tray: tray orientation.
        a_world_tray: classical acceleration of the tray frame origin, m/s^2, world axes.
        omega_world: tray angular velocity, rad/s, world axes.
        alpha_world: tray angular acceleration, rad/s^2, world axes.
        base: the container's base centre in the tray frame, m (3); default the origin.

    Returns:
        ``(f_cup, omega_cup, alpha_cup)``: specific force of the container frame origin
        (m/s^2), angular velocity (rad/s) and angular acceleration (rad/s^2), container frame,
        shaped like ``a_world_tray``.
    """
    R = np.asarray(R_world_tray, dtype=float)
    a = np.asarray(a_world_tray, dtype=float)
    w = np.asarray(omega_world, dtype=float)
    al = np.asarray(alpha_world, dtype=float)
    if base is not None and np.any(np.asarray(base, dtype=float) != 0.0):
        r = np.einsum("...ij,j->...i", R, np.asarray(base, dtype=float))
        a = a + np.cross(al, r) + np.cross(w, np.cross(w, r))
    Rt = np.swapaxes(R, -1, -2)
    f_cup = np.einsum("...ij,...j->...i", Rt, a - G_WORLD)
    return f_cup, np.einsum("...ij,...j->...i", Rt, w), np.einsum("...ij,...j->...i", Rt, al)


def rise_azimuth_deg(n_cup: np.ndarray) -> float:
    """Where a free surface of upward normal ``n_cup`` (container frame) is highest at the wall:
    deg from the container's x axis, counter-clockwise."""
    return math.degrees(math.atan2(-float(n_cup[1]), -float(n_cup[0])))


class WaterDrive:
    """One container's water, driven by the container's motion.

    Args:
        params: the container's pendulum (:meth:`SloshParams.from_cup`).

    Attributes:
        sim: the slosh state (angle, spill margin, latched spill record).
        first_spill_t: time (the caller's ``t``, s) of the first spill since the reset, or None.
        f_cup, omega_cup, alpha_cup: the last drive, container frame (m/s^2, rad/s, rad/s^2).
    """

    def __init__(self, params: SloshParams) -> None:
        self.params = params
        self.sim = SloshSimulator(params)
        self.first_spill_t: float | None = None
        self._v_prev: np.ndarray | None = None
        self._omega_prev: np.ndarray | None = None
        self.f_cup = -G_WORLD.copy()
        self.omega_cup = np.zeros(3)
        self.alpha_cup = np.zeros(3)

    def reset(self, R_world_cup: np.ndarray, v_world_cup: np.ndarray | None = None,
              omega_world: np.ndarray | None = None, f_cup: np.ndarray | None = None) -> None:
        """Calm water in a container of orientation ``R_world_cup``; clears the spill record.

        Args:
            R_world_cup: container orientation.
            v_world_cup, omega_world: its velocity now (m/s, rad/s, world axes), the start of
                the finite-difference history; None: taken from the first :meth:`update`.
            f_cup: the steady specific force the water hangs along, container frame, m/s^2;
                default gravity alone (``R^T (0, 0, g)``).
        """
        f = R_world_cup.T @ -G_WORLD if f_cup is None else np.asarray(f_cup, dtype=float)
        self.sim.reset(equilibrium_state(f))
        self.first_spill_t = None
        self._v_prev = None if v_world_cup is None else np.array(v_world_cup, dtype=float)
        self._omega_prev = None if omega_world is None else np.array(omega_world, dtype=float)
        self.f_cup, self.omega_cup, self.alpha_cup = f, np.zeros(3), np.zeros(3)

    def update(self, t: float, dt: float, R_world_cup: np.ndarray, v_world_cup: np.ndarray,
               omega_world: np.ndarray) -> None:
        """Advance the water by ``dt`` s to time ``t`` (s) from the container's state at ``t``.

        The drive over the interval: ``a = (v - v_prev) / dt``, ``alpha = (omega - omega_prev)
        / dt``, the mid-interval ``omega``; ``f_cup = R^T (a - g_world)`` with ``R`` at ``t``.
        The first call after a :meth:`reset` without a velocity sees zero acceleration.

        Args:
            t: time at the end of the interval, s.
            dt: length of the interval, s (> 0).
            R_world_cup: container orientation at ``t``.
            v_world_cup: velocity of the container frame origin at ``t``, m/s, world axes.
            omega_world: angular velocity at ``t``, rad/s, world axes.

        Raises:
            ValueError: ``dt`` not positive, or :class:`controller.slosh.SloshDivergedError` (the
                pendulum diverged: a violent impact, the water is long spilled); the state is
                unchanged.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        v = np.asarray(v_world_cup, dtype=float)
        w = np.asarray(omega_world, dtype=float)
        if self._v_prev is None:
            self._v_prev = v.copy()
        if self._omega_prev is None:
            self._omega_prev = w.copy()
        a_world = (v - self._v_prev) / dt
        alpha_world = (w - self._omega_prev) / dt
        omega_mid = 0.5 * (w + self._omega_prev)
        R_T = R_world_cup.T
        self.step(dt, R_T @ (a_world - G_WORLD), R_T @ omega_mid, R_T @ alpha_world, t)
        self._v_prev, self._omega_prev = v.copy(), w.copy()

    def step(self, dt: float, f_cup: np.ndarray, omega_cup: np.ndarray, alpha_cup: np.ndarray,
             t: float | None = None) -> None:
        """Advance the water by ``dt`` s under a known drive (container frame; see
        :func:`container_drive`); ``t`` (s) dates a first spill (default the sim's own clock).

        Raises:
            ValueError: as :meth:`update`.
        """
        was_spilled = self.sim.spilled
        self.sim.step(dt, f_cup, omega_cup, alpha_cup)
        self.f_cup = np.asarray(f_cup, dtype=float)
        self.omega_cup = np.asarray(omega_cup, dtype=float)
        self.alpha_cup = np.asarray(alpha_cup, dtype=float)
        if self.sim.spilled and not was_spilled:
            self.first_spill_t = self.sim.t if t is None else float(t)

    def velocity_step(self, dv_cup: np.ndarray, domega_cup: np.ndarray) -> None:
        """An instant change of the container's velocity: the water's inertial velocity is kept.

        An impulse of the container (a velocity step: an unbounded acceleration over no time)
        moves neither it nor the bob; the rod takes the impulse along itself, so the bob keeps
        its inertial velocity across the rod and its velocity relative to the container jumps by
        ``-(dv + domega x r)``, projected on the chart's tangents (``r`` the bob's position).
        The spill record is unchanged (the surface has not moved yet).

        Args:
            dv_cup: jump of the velocity of the container frame origin, m/s, container frame.
            domega_cup: jump of its angular velocity, rad/s, container frame.

        Raises:
            ValueError: a jump that is not 3 finite numbers.
        """
        dv = np.asarray(dv_cup, dtype=float).reshape(-1)
        dw = np.asarray(domega_cup, dtype=float).reshape(-1)
        if dv.shape != (3,) or dw.shape != (3,) or not np.all(np.isfinite(np.r_[dv, dw])):
            raise ValueError("a velocity step must be two finite 3-vectors (m/s, rad/s)")
        a, b, da, db = (float(v) for v in self.sim.x)
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        L = self.params.length
        r = np.asarray(self.params.p_cup_pivot, dtype=float) + L * np.array(
            [sa * cb, sb, -ca * cb])
        dv_rel = -(dv + _cross(dw, r))
        n_a = np.array([ca * cb, 0.0, sa * cb])  # |n_a| = cos b, n_a . n_b = 0
        n_b = np.array([-sa * sb, cb, ca * sb])
        self.sim.x = np.array([a, b, da + float(dv_rel @ n_a) / (L * cb * cb),
                               db + float(dv_rel @ n_b) / L])

    def reaction_force_cup(self) -> np.ndarray:
        """Force of the sloshing mass on the container at the pivot under the last drive, N,
        container frame (``(0, 0, -m1 g)`` at rest)."""
        return self.sim.reaction_force(self.f_cup, self.omega_cup, self.alpha_cup)

    @property
    def surface_normal_cup(self) -> np.ndarray:
        """Upward unit normal of the free surface, container frame."""
        return np.asarray(self.sim.surface_normal, dtype=float)

    @property
    def rise_azimuth_deg(self) -> float:
        """Direction in the container's xy plane (deg from its x axis, counter-clockwise) where
        the surface is highest at the wall."""
        return rise_azimuth_deg(self.surface_normal_cup)
