name: seven
description: >
  Seven objects, the seed's plan: two glasses of water, a bottle, an espresso cup of coffee on its
  saucer, and a sugar pot on a box of napkins (two stacks, three liquids, a box), to a goal ahead
  and to the right.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
payload:
  - {name: glass_a, radius: 0.03, height: 0.10, mass: 0.05, friction: 0.5,
     position: [-0.10, 0.07], fill_height: 0.07}
  - {name: glass_b, radius: 0.03, height: 0.10, mass: 0.05, friction: 0.5,
     position: [-0.10, -0.07], fill_height: 0.07}
  - {name: bottle, radius: 0.03, height: 0.20, mass: 0.5, friction: 0.3, position: [-0.03, 0.0]}
  - {name: saucer, radius: 0.055, height: 0.012, mass: 0.12, friction: 0.4,
     position: [0.075, 0.045]}
  - {name: espresso, radius: 0.028, height: 0.065, mass: 0.08, friction: 0.35, on: saucer,
     fill_height: 0.04}
  - {name: napkins, shape: box, size: [0.06, 0.04, 0.03], mass: 0.1, friction: 0.5,
     position: [0.08, -0.07]}
  - {name: sugar, radius: 0.015, height: 0.03, mass: 0.02, friction: 0.4, on: napkins}
controller: nmpc
goals:
  - {position: [2.0, -0.5, 0.78], yaw: -0.3, timeout: 30.0}
duration: 40.0
