# A Universal Robots UR5e on an omnidirectional base (Clearpath Ridgeback class: 0.96 x 0.79 m,
# 0.30 m high). SI units, angles in rad. base_link: on the ground under the base's centre.
name: ridgeback-ur5e
base:
  kind: omni
  footprint: [0.960, 0.793]      # m
  height: 0.296                  # m
  ground_clearance: 0.045        # m
  limits:                        # planning limits (hardware: 1.1 m/s, 2 rad/s)
    speed: {linear: 1.0, angular: 1.5}          # |vx|, |vy| m/s; |omega| rad/s
    acceleration: {linear: 1.5, angular: 3.0}   # m/s^2, rad/s^2
    jerk: {linear: 15.0, angular: 30.0}         # m/s^3, rad/s^3
arm:
  urdf: ur5e/ur5e.urdf
  root_link: base_link
  tip_link: tool0
  mount: {xyz: [0.20, 0.0, 0.296], rpy: [0.0, 0.0, 0.0]}
  home: [0.0, -1.6, 1.9, -0.3, 1.57, 0.0]       # rad: the tool horizontal, forward
  limits: {acceleration: 3.0, jerk: 30.0}
tray:
  xyz: [0.0, 0.0, 0.15]          # tray centre in tool0, m
  level_at_home: true
  size: [0.28, 0.22, 0.008]      # m
  mass: 0.25                     # kg
bridge:
  base_command: {topic: /cmd_vel, type: geometry_msgs/Twist}   # linear.y carries vy
  arm_command: {topic: /forward_velocity_controller/commands, type: std_msgs/Float64MultiArray}
  joint_state: {topic: /joint_states, type: sensor_msgs/JointState}
  odometry: {topic: /odometry/filtered, type: nav_msgs/Odometry}
