# A Universal Robots UR5e fixed on a table: base_link is the table top under the arm, z up.
# SI units, angles in rad.
name: table-ur5e
base:
  kind: fixed
arm:
  urdf: ur5e/ur5e.urdf
  root_link: base_link
  tip_link: tool0
  mount: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
  home: [0.0, -1.6, 1.9, -0.3, 1.57, 0.0]       # rad: the tool horizontal, forward
  limits: {acceleration: 3.0, jerk: 30.0}
tray:
  xyz: [0.0, 0.0, 0.15]          # tray centre in tool0, m
  level_at_home: true
  size: [0.28, 0.22, 0.008]      # m
  mass: 0.25                     # kg
bridge:
  arm_command: {topic: /forward_velocity_controller/commands, type: std_msgs/Float64MultiArray}
  joint_state: {topic: /joint_states, type: sensor_msgs/JointState}
