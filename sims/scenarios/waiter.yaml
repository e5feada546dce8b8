name: waiter
description: >
  A waiter's tray: a glass of water, a 0.75 l bottle (heavy, tall, slippery: it tips above about
  2.7 m/s^2 and slides above 2.5 m/s^2), and an espresso cup of coffee standing on its saucer (a
  stack: the cup can slide on the saucer, the saucer on the tray). The issue's example places the
  saucer at x = 0.09 m, which does not fit the 0.28 x 0.22 m tray; here everything is shifted to fit.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
payload:
  - {name: left, shape: cylinder, radius: 0.035, height: 0.10, mass: 0.05, friction: 0.5,
     position: [-0.09, 0.06], fill_height: 0.07}
  - {name: bottle, shape: cylinder, radius: 0.035, height: 0.255, mass: 0.827, friction: 0.26,
     position: [-0.09, -0.06]}
  - {name: saucer, shape: cylinder, radius: 0.065, height: 0.012, mass: 0.15, friction: 0.4,
     position: [0.065, 0.0]}
  - {name: espresso, shape: cylinder, radius: 0.03, height: 0.07, mass: 0.08, friction: 0.35,
     on: saucer, position: [0.0, 0.0], fill_height: 0.045}
controller: nmpc
goals:
  - {position: [2.0, 0.5, 0.78], yaw: 0.3, timeout: 30.0}
duration: 40.0
