"""A velocity-controlled robot in pure NumPy for closed-loop tests: the base and the arm follow the
commanded velocities exactly; the water is the project's slosh simulator, driven by the tray's
motion; the cup's contact margins are evaluated from the same motion."""

from __future__ import annotations

import numpy as np

from sloshless.controller import nonprehensile
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.slosh import SloshSimulator


class KinematicPlant:
    """Integrates commands; records tray motion, contact margins and the water."""

    def __init__(self, robot, cup, model, base_pose, q, friction=None, dt=0.01) -> None:
        self.robot, self.cup, self.model, self.dt = robot, cup, model, dt
        self.friction = friction or cup.friction
        self.base = np.asarray(base_pose, float).copy()
        self.q = np.asarray(q, float).copy()
        self.nu = np.zeros(robot.n_base_inputs + robot.n_arm)  # (v, omega, dq)
        self.t = 0.0
        self.water = SloshSimulator.from_cup(cup)
        self.margins: list[tuple[float, float, float]] = []
        self.commands: list[np.ndarray] = []

    def state(self) -> RobotState:
        return RobotState(self.t, self.base.copy(), self.nu[:2].copy(), self.q.copy(),
                          self.nu[2:].copy())

    def apply(self, cmd: Command) -> None:
        nu_new = np.concatenate([[cmd.v, cmd.omega], cmd.dq])
        assert np.all(np.isfinite(nu_new))
        acc = (nu_new - self.nu) / self.dt
        _, _, f, w, al = (np.asarray(v).ravel() for v in self.model.motion(self.q, nu_new, acc))
        self.water.step(self.dt, f, w, al)
        r = np.array([0, 0, self.cup.com_height])
        f_com = f + np.cross(al, r) + np.cross(w, np.cross(w, r))
        cup = self.cup.model_copy(update={"friction": self.friction})
        m = nonprehensile.contact_margins(f_com, cup, alpha_tray=al, omega_tray=w)
        self.margins.append((float(m.normal), float(m.slip), float(m.tip)))
        self.nu = nu_new
        self.commands.append(nu_new)
        yaw = self.base[2]
        self.base = self.base + self.dt * np.array(
            [nu_new[0] * np.cos(yaw), nu_new[0] * np.sin(yaw), nu_new[1]]
        )
        self.q = self.q + self.dt * nu_new[2:]
        self.t += self.dt

    def tray(self):
        return self.robot.frame_pose(self.base, self.q)


def run(controller, plant, seconds, on_step=None):
    """Closed loop for ``seconds`` as the project's loop runs it (step, send, prepare); returns
    the list of infos."""
    infos = []
    for k in range(int(round(seconds / plant.dt))):
        if on_step is not None:
            on_step(k, controller)
        cmd = controller.step(plant.state())
        infos.append(controller.info)
        plant.apply(cmd)
        controller.prepare()  # the next tick's preparation, once the command is out
    return infos
