name: thrown-ball
description: >-
  Carry the default cup 3.2 m ahead while a volleyball (radius 0.11 m) is thrown at the tray with
  upright's launch velocity v0 = [0, 2.67, 3.68] m/s (Heins & Schoellig 2023): launched 2 m to the
  side at t = 0.451 s, it would hit the tray origin (where the NMPC alone carries it) at t = 1.2 s.
  The ball is at rest until thrown; the NMPC sees it only as it flies (position and velocity) and
  predicts its ballistic path.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
obstacles:
  - {name: ball, shape: sphere, radius: 0.11, position: [1.885, -2.067, 0.774],
     velocity: [0.0, 2.67, 3.68], ballistic: true, launch_t: 0.451}
goals:
  - {position: [3.2, 0.0, 0.75], yaw: 0.0, timeout: 25.0}
duration: 30.0
