# The default robot: a Clearpath Jackal with a Kinova Jaco2 j2n6s300 holding the tray.
# SI units, angles in rad. base_link: on the ground under the chassis centre, x forward, z up.
# The same robot as controller/data/robot.yaml and sloshless_robot.urdf: joints, limits, home,
# mount and tray (tests/controller/test_robot_file_shipped.py checks it).
name: jackal-j2n6s300
base:
  kind: diff_drive
  footprint: [0.508, 0.430]      # chassis length x width, m
  height: 0.290                  # chassis top (the arm's top plate), m
  ground_clearance: 0.040        # chassis bottom above the ground, m
  limits:                        # planning limits (hardware: 2.0 m/s, 4.0 rad/s)
    speed: {linear: 1.9, angular: 2.5}          # m/s, rad/s
    acceleration: {linear: 3.0, angular: 6.0}   # m/s^2, rad/s^2
    jerk: {linear: 30.0, angular: 50.0}         # m/s^3, rad/s^3
arm:
  urdf: j2n6s300/j2n6s300.urdf
  root_link: j2n6s300_link_base
  tip_link: j2n6s300_end_effector
  mount: {xyz: [0.10, 0.0, 0.290], rpy: [0.0, 0.0, 0.453057]}   # at home the hand points forward
  home: [4.8046852, 2.92482, 1.002, 4.2031852, 1.4458, 1.3233]  # Kinova's home, physical angles
  limits:
    acceleration: 3.0            # rad/s^2, every joint
    jerk: 30.0                   # rad/s^3, every joint
  # three spheres tuned with the NMPC (not the ones generated from the URDF's meshes):
  # upper_arm midway between shoulder and elbow (link_3's origin, at home, in link_2's frame)
  spheres:
    - {name: upper_arm, link: j2n6s300_link_2, xyz: [0.0, -0.205, 0.0], radius: 0.09}
    - {name: elbow, link: j2n6s300_link_3, radius: 0.08}
    - {name: wrist, link: j2n6s300_link_5, radius: 0.08}
tray:
  xyz: [0.000771, 0.003922, 0.149856]   # centre 0.15 m beyond the end effector, m
  # level at home (to 2e-5 deg: robot.yaml's angles, written to 6 decimals, so that the model and
  # its NMPC are today's to the last digit; level_at_home: true would give the exact level)
  rpy: [3.141593, -1.534893, 1.376635]
  size: [0.28, 0.22, 0.008]      # m
  mass: 0.25                     # kg
bridge:
  base_command: {topic: /cmd_vel, type: geometry_msgs/Twist}
  arm_command: {topic: /j2n6s300_driver/in/joint_velocity, type: kinova_msgs/JointVelocity}
  joint_state: {topic: /j2n6s300_driver/out/joint_state, type: sensor_msgs/JointState}
  odometry: {topic: /odometry/filtered, type: nav_msgs/Odometry}
