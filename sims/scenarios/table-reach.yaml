name: table-reach
description: Two goals within reach of an arm standing at the origin (on a table, a fixed base), the tray raised to 0.55 and 0.60 m.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}        # m, m, rad: where the arm stands
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
goals:                                     # tray frame origin in world, tray level, yaw in rad
  - {position: [0.50, 0.30, 0.55], yaw: 0.6, timeout: 20.0}
  - {position: [0.65, -0.10, 0.60], yaw: -0.3, timeout: 20.0}
duration: 30.0
