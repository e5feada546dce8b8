name: pillar
description: >-
  Carry the default cup 3 m ahead past a pillar standing on the straight line between start and
  goal: the base path goes around it, the NMPC keeps base, arm, tray and cup clear of it.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
obstacles:
  - {name: pillar, shape: cylinder, radius: 0.15, height: 2.0, position: [1.6, 0.0, 0.0]}
goals:
  - {position: [3.2, 0.0, 0.75], yaw: 0.0, timeout: 25.0}
duration: 30.0
