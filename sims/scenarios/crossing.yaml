name: crossing
description: >-
  Carry the default cup 3.2 m ahead while a person (a cylinder of radius 0.25 m) walks across the
  path at 1.2 m/s, timed to meet the robot: the NMPC predicts the walker at constant velocity and
  lets it pass.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
obstacles:
  - {name: walker, shape: cylinder, radius: 0.25, height: 1.8, position: [2.0, 1.8, 0.0],
     velocity: [0.0, -1.2, 0.0]}
goals:
  - {position: [3.2, 0.0, 0.75], yaw: 0.0, timeout: 25.0}
duration: 30.0
