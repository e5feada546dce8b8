name: two-goal
description: Two goals in a row; the second once stalled 17 mm short with the tray tilted (issue 11).
robot:
  base: {x: 0.5, y: -0.5, yaw: -0.3}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
goals:
  - {position: [1.6, -1.2, 0.82], yaw: -0.5, timeout: 20.0}
  - {position: [3.0, 0.4, 0.62], yaw: 0.2, timeout: 25.0}
duration: 50.0
