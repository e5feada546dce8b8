name: two-cups
description: >
  Two cups of water side by side on the tray, 12 cm apart across it, carried to a goal to the
  left: in the turn the outer cup sees more centripetal acceleration than the inner one, and each
  has its own water.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
payload:
  - {name: left, shape: cylinder, radius: 0.035, height: 0.10, mass: 0.05, friction: 0.5,
     position: [0.0, 0.06], fill_height: 0.07}
  - {name: right, shape: cylinder, radius: 0.035, height: 0.10, mass: 0.05, friction: 0.5,
     position: [0.0, -0.06], fill_height: 0.07}
controller: nmpc
goals:
  - {position: [1.5, 1.0, 0.78], yaw: 1.5708, timeout: 25.0}
duration: 35.0
