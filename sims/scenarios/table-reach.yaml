name: table-reach
description: An arm on a fixed base (a table) carries the default cup within its reach, two goals.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}        # m, m, rad: where the arm stands
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
goals:                                     # tray frame origin in world, tray level, yaw in rad
  - {position: [0.45, 0.35, 0.45], yaw: 0.6, timeout: 20.0}
  - {position: [0.65, -0.10, 0.35], yaw: -0.3, timeout: 20.0}
duration: 30.0
