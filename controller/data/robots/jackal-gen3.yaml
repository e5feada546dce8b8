# A Kinova Gen3 7-DOF (no vision module) on a Clearpath Jackal, the tray in front of its end
# effector. SI units, angles in rad. base_link: on the ground under the chassis centre, x forward.
name: jackal-gen3
base:
  kind: diff_drive
  footprint: [0.508, 0.430]      # m
  height: 0.290                  # m
  ground_clearance: 0.040        # m
  # limits: the diff_drive defaults (1.9 m/s, 2.5 rad/s; 3 m/s^2, 6 rad/s^2; 30, 50 per s^3)
arm:
  urdf: gen3/GEN3_URDF_V12.urdf
  root_link: base_link
  tip_link: EndEffector_Link
  mount: {xyz: [0.10, 0.0, 0.29], rpy: [0.0, 0.0, 0.0]}   # arm root in the base frame
  home: [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]          # Kinova's home, rad, root to tip
  limits: {acceleration: 3.0, jerk: 30.0}                  # rad/s^2, rad/s^3, every joint
tray:
  # tray centre in EndEffector_Link, m: on a 15 cm bracket beyond the flange, as the Jaco2's,
  # so that a payload's back row clears the wrist (at 5 cm the waiter's glass and bottle stood
  # in the bracelet and fell as the twin settled)
  xyz: [0.0, 0.0, 0.15]
  level_at_home: true
  size: [0.28, 0.22, 0.008]      # m
  mass: 0.25                     # kg
bridge:
  base_command: {topic: /cmd_vel, type: geometry_msgs/Twist}
  arm_command: {topic: /forward_velocity_controller/commands, type: std_msgs/Float64MultiArray}
  joint_state: {topic: /joint_states, type: sensor_msgs/JointState}
  odometry: {topic: /odometry/filtered, type: nav_msgs/Odometry}
