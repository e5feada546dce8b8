"""What a real robot adds to the twin's exact world: actuator lag, latency, sensor noise,
odometry drift and control-rate jitter. Every setting is off (0) by default.

The settings (:class:`RealismConfig`) are a block of :class:`sims.config.TwinConfig`, so a
scenario turns them on under ``twin: {realism: {...}}`` and every loop that drives a
:class:`sims.twin.Twin` (the headless runner, the benches, the service's sim bridge) gets them:
they live in the twin, not in a loop. Where they act:

- **Actuator lag**: :class:`sims.actuators.Actuators` passes its reference (the command, ramped
  over one control period with ``actuation: ramp``) through a first-order lag of time constant
  ``base_lag_s`` (v, omega) or ``arm_lag_s`` (joint rates) before the acceleration limits.
- **Command latency**: :meth:`Twin.apply` queues the command; the actuators receive it
  ``command_latency_s`` later (rounded to physics steps).
- **State latency**: :meth:`Twin.state` reports the robot as it was ``state_latency_s`` ago
  (rounded to physics steps), stamped with that time (``RobotState.t``), as a sensor message is.
- **Sensor noise**: white Gaussian noise on the reported joint angles and rates and on the
  odometry (base pose and twist), drawn once per control tick.
- **Odometry drift**: the reported base pose carries an error that random-walks with the
  distance travelled (``odom_drift_m_per_sqrt_m`` m per sqrt(m), ``odom_yaw_drift_rad_per_sqrt_m``
  rad per sqrt(m)), world frame, reset to zero at :meth:`Twin.reset`.
- **Control-rate jitter**: each :meth:`Twin.step` lasts one control period plus a Gaussian
  deviation of ``control_jitter_s`` standard deviation (rounded to physics steps, truncated to
  +-3 sigma and to at least one physics step), so the controller's commands land at irregular
  times and it sees irregularly spaced states.

Model mismatch (cup mass, fill, friction, slosh damping, an object's place) is not here: a
scenario's ``model: {payload: ...}`` override is that mechanism (:class:`sims.scenario.Scenario`).

Randomness: one seeded generator per effect (:class:`numpy.random.SeedSequence` of ``seed``
spawned), re-seeded at every reset, so a run is reproducible and turning one effect on does not
change the draws of another.

Where the numbers come from (reference values, not defaults):

- Jackal: ``jackal_control/config/control.yaml`` (Clearpath) publishes odometry at 50 Hz
  (a state up to 20 ms old), stops on a ``cmd_vel`` older than 0.25 s, and declares the
  odometry's covariances as 0.001 m^2 (x, y) and 0.03 rad^2 (yaw) for the pose, 0.001 (m/s)^2 and
  0.03 (rad/s)^2 for the twist: standard deviations of 0.032 m, 0.17 rad, 0.032 m/s, 0.17 rad/s
  (loose, conservative figures meant for an EKF that fuses the IMU).
- Jaco2: kinova-ros takes ``kinova_msgs/JointVelocity`` and publishes ``joint_states`` at 100 Hz
  (a state up to 10 ms old, a command held up to 10 ms). Kinova publishes no time constant for
  the velocity loop; 20-50 ms is an assumption to be replaced by a measured step response.
- Network: a rosbridge WebSocket over Wi-Fi adds a few ms to tens of ms each way; the sweeps
  cover 0-40 ms.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sloshless.controller.interface import RobotState


class RealismConfig(BaseModel):
    """Imperfections of a real robot (module docstring); all 0 = the exact twin."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    arm_lag_s: float = Field(
        0.0, ge=0.0, le=1.0, description="first-order time constant of the joint rates, s")
    base_lag_s: float = Field(
        0.0, ge=0.0, le=1.0, description="first-order time constant of the base (v, omega), s")
    command_latency_s: float = Field(
        0.0, ge=0.0, le=0.5, description="controller command to actuators, s")
    state_latency_s: float = Field(
        0.0, ge=0.0, le=0.5, description="age of the reported state, s")
    joint_noise_rad: float = Field(
        0.0, ge=0.0, le=0.1, description="std of the noise on reported joint angles, rad")
    joint_rate_noise_radps: float = Field(
        0.0, ge=0.0, le=1.0, description="std of the noise on reported joint rates, rad/s")
    odom_pos_noise_m: float = Field(
        0.0, ge=0.0, le=0.5, description="std of the noise on reported base x and y, m")
    odom_yaw_noise_rad: float = Field(
        0.0, ge=0.0, le=0.5, description="std of the noise on reported base yaw, rad")
    odom_v_noise_mps: float = Field(
        0.0, ge=0.0, le=1.0, description="std of the noise on reported forward speed, m/s")
    odom_omega_noise_radps: float = Field(
        0.0, ge=0.0, le=1.0, description="std of the noise on reported yaw rate, rad/s")
    odom_drift_m_per_sqrt_m: float = Field(
        0.0, ge=0.0, le=0.5,
        description="random walk of the reported base x and y (each), m per sqrt(m) travelled")
    odom_yaw_drift_rad_per_sqrt_m: float = Field(
        0.0, ge=0.0, le=0.5,
        description="random walk of the reported base yaw, rad per sqrt(m) travelled")
    control_jitter_s: float = Field(
        0.0, ge=0.0, le=0.05, description="std of the control period, s")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of every random effect")

    @property
    def active(self) -> bool:
        """Any effect is on."""
        return any(v > 0 for k, v in self.model_dump().items() if k != "seed")

    @property
    def noisy(self) -> bool:
        """Any sensor noise or drift is on."""
        return any(v > 0 for v in (
            self.joint_noise_rad, self.joint_rate_noise_radps, self.odom_pos_noise_m,
            self.odom_yaw_noise_rad, self.odom_v_noise_mps, self.odom_omega_noise_radps,
            self.odom_drift_m_per_sqrt_m, self.odom_yaw_drift_rad_per_sqrt_m))


def steps_of(seconds: float, physics_dt: float) -> int:
    """``seconds`` as a whole number of physics steps of ``physics_dt`` s."""
    return int(round(seconds / physics_dt))


@dataclass
class _Snapshot:
    t: float
    pose: np.ndarray
    twist: np.ndarray
    q: np.ndarray
    dq: np.ndarray


class Sensors:
    """What the robot reports: the true state delayed by the state latency, with noise and
    odometry drift (module docstring). Fed with the truth every physics step (without a state
    latency, once per control tick suffices: only the last record is read), asked once per
    control tick for the measurement.

    Args:
        config: the effects.
        physics_dt: physics step, s.
        base_axes: ``linear`` or ``angular`` for each of the base's velocity inputs
            (:attr:`controller.base_motion.BaseMotion.axes`: a differential drive's ``(v,
            omega)``); the odometry's speed noise is ``odom_v_noise_mps`` on each linear one,
            ``odom_omega_noise_radps`` on the yaw rate.
    """

    def __init__(self, config: RealismConfig, physics_dt: float,
                 base_axes: tuple[str, ...] = ("linear", "angular")) -> None:
        self.config = config
        self._twist_noise = np.array([config.odom_v_noise_mps if a == "linear"
                                      else config.odom_omega_noise_radps for a in base_axes])
        self._delay = steps_of(config.state_latency_s, physics_dt)
        self._history: deque[_Snapshot] = deque(maxlen=self._delay + 1)
        self.reset()

    @property
    def latency_steps(self) -> int:
        """The state latency in physics steps (0: :meth:`measure` reads the last record)."""
        return self._delay

    def reset(self) -> None:
        """No history, no drift; the noise sequence starts again from the seed."""
        noise_seq, _ = np.random.SeedSequence(self.config.seed).spawn(2)
        self._rng = np.random.default_rng(noise_seq)
        self._history.clear()
        self._drift = np.zeros(3)
        self._last_pose: np.ndarray | None = None

    def record(self, t: float, pose: np.ndarray, twist: np.ndarray, q: np.ndarray,
               dq: np.ndarray) -> None:
        """The true state at time ``t`` (s): base pose (x, y, yaw), twist (the base's velocity
        inputs), joints."""
        self._history.append(_Snapshot(t, pose.copy(), twist.copy(), q.copy(), dq.copy()))

    def measure(self) -> RobotState:
        """The reported state now (call once per control tick: it draws the tick's noise and
        advances the drift by the distance travelled since the last call)."""
        s = self._history[0]  # the oldest kept: state_latency_s ago (or the reset state)
        c = self.config
        pose, twist, q, dq = s.pose.copy(), s.twist.copy(), s.q.copy(), s.dq.copy()
        if c.noisy:
            rng = self._rng
            if self._last_pose is not None:
                ds = float(np.hypot(*(s.pose[:2] - self._last_pose[:2])))
                root = np.sqrt(ds)
                self._drift += rng.normal(0.0, 1.0, 3) * root * np.array([
                    c.odom_drift_m_per_sqrt_m, c.odom_drift_m_per_sqrt_m,
                    c.odom_yaw_drift_rad_per_sqrt_m])
            else:
                rng.normal(0.0, 1.0, 3)  # same number of draws every tick
            self._last_pose = s.pose.copy()
            pose += self._drift + rng.normal(0.0, 1.0, 3) * np.array([
                c.odom_pos_noise_m, c.odom_pos_noise_m, c.odom_yaw_noise_rad])
            twist += rng.normal(0.0, 1.0, twist.size) * self._twist_noise
            q += rng.normal(0.0, c.joint_noise_rad, q.size) if c.joint_noise_rad else 0.0
            dq += rng.normal(0.0, c.joint_rate_noise_radps, dq.size) \
                if c.joint_rate_noise_radps else 0.0
        return RobotState(t=s.t, base_pose=pose, base_twist=twist, q=q, dq=dq)

    @property
    def odom_drift(self) -> np.ndarray:
        """The odometry's accumulated error now (x m, y m, yaw rad), world frame."""
        return self._drift.copy()


class CommandDelay:
    """Commands reach the actuators ``command_latency_s`` after they are sent.

    Args:
        latency_steps: the latency in physics steps.
    """

    def __init__(self, latency_steps: int) -> None:
        self.latency_steps = int(latency_steps)
        self._queue: deque[tuple[int, object]] = deque()

    def reset(self) -> None:
        """Nothing in flight."""
        self._queue.clear()

    def send(self, k: int, command: object) -> None:
        """``command`` sent at physics step ``k``."""
        self._queue.append((k + self.latency_steps, command))

    def due(self, k: int) -> list[object]:
        """The commands that arrive at physics step ``k`` (oldest first)."""
        out = []
        while self._queue and self._queue[0][0] <= k:
            out.append(self._queue.popleft()[1])
        return out


class Jitter:
    """The number of physics steps of each control period (module docstring).

    Args:
        config: the effects (``control_jitter_s``, ``seed``).
        substeps: physics steps of a nominal control period.
        physics_dt: physics step, s.
    """

    def __init__(self, config: RealismConfig, substeps: int, physics_dt: float) -> None:
        self.substeps = substeps
        self.sigma_steps = config.control_jitter_s / physics_dt
        self.seed = config.seed
        self.reset()

    def reset(self) -> None:
        """The jitter sequence starts again from the seed."""
        _, jitter_seq = np.random.SeedSequence(self.seed).spawn(2)
        self._rng = np.random.default_rng(jitter_seq)

    def next_steps(self) -> int:
        """Physics steps of the next control period (>= 1)."""
        if self.sigma_steps <= 0:
            return self.substeps
        dev = float(np.clip(self._rng.normal(0.0, self.sigma_steps),
                            -3 * self.sigma_steps, 3 * self.sigma_steps))
        return max(1, self.substeps + int(round(dev)))
