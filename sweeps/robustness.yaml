name: robustness
description: >
  Will the NMPC keep the water in on a real robot? The shipped full-cup (1.5 cm of freeboard)
  and low-friction (mu = 0.15 at the cup) transports, NMPC against the jerk-limited baseline,
  under a loop latency of 0-40 ms (half on the state, half on the command), the true friction
  70-130 % of the model's, the true fill 1 cm below to 1 cm above the model's, and odometry
  noise up to 1 cm. Every sample runs both scenarios with every controller (paired runs).
  nmpc-robust is the NMPC made to hold up: it predicts the measured state forward by a known
  latency of 20 ms (the middle of the range), plans with the friction 30 % below the model's
  (robust.friction) and keeps a spill margin of 0.7 instead of 0.45 (chosen from this sweep,
  where the default NMPC spilled with the true water well above the model's: docs/results.md).
  The NMPC runs without its wall-clock time budget here, so that a row does not depend on how
  loaded the machine is. 12 samples x 2 scenarios x 3 controllers fit a 2-core machine; a Ray
  cluster runs more samples of the same spec (--address).
seed: 2026
samples: 12
scenarios: [full-cup, low-friction]
controllers:
  - nmpc
  - baseline
  - name: nmpc
    label: nmpc-robust
    config: {latency_s: 0.02, robust: {friction: 0.3}, margins: {spill_margin_min: 0.7}}
factors:
  latency_s: {uniform: [0.0, 0.04]}
  friction_scale: {uniform: [0.7, 1.3]}
  fill_offset_m: {uniform: [-0.01, 0.01]}
  odom_pos_noise_m: {uniform: [0.0, 0.01]}
