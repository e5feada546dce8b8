# A trajectory of the robot: its single-DOF joints and its multi-DOF joints (e.g. a planar base)
trajectory_msgs/JointTrajectory joint_trajectory
trajectory_msgs/MultiDOFJointTrajectory multi_dof_joint_trajectory
