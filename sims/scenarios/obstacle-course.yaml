name: obstacle-course
description: >-
  Four obstacles at once (every obstacle slot of the NMPC in use): a pillar on the line to the
  goal, a box beside the start, a person walking across the far end of the path and a ball
  thrown across it. For the solve time with four obstacles (bench mpc) and bench obstacles.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc
obstacles:
  - {name: pillar, shape: cylinder, radius: 0.15, height: 2.0, position: [1.6, 0.0, 0.0]}
  - {name: crate, shape: box, size: [0.4, 0.4, 0.6], position: [0.8, -1.1, 0.0]}
  - {name: walker, shape: cylinder, radius: 0.25, height: 1.8, position: [3.0, -3.5, 0.0],
     velocity: [0.0, 1.0, 0.0]}
  - {name: ball, shape: sphere, radius: 0.11, position: [2.4, 2.0, 0.8],
     velocity: [0.0, -2.67, 3.68], ballistic: true, launch_t: 2.0}
goals:
  - {position: [4.2, 0.0, 0.75], yaw: 0.0, timeout: 25.0}
duration: 30.0
