name: estop-turn
description: The issue-11 e-stop case, a goal behind and to the right; sloshless bench estop stops it at 1 s.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
goals:
  - {position: [0.0, -1.5, 0.7], yaw: -1.5, timeout: 20.0}
duration: 25.0
