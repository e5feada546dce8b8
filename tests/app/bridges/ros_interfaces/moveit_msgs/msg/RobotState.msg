# The state of the robot: its joints and the bodies attached to its links.

# the single-DOF joints
sensor_msgs/JointState joint_state

# the multi-DOF joints
sensor_msgs/MultiDOFJointState multi_dof_joint_state

# the collision objects attached to the robot's links
AttachedCollisionObject[] attached_collision_objects

# whether this state is a difference to apply to another one (rather than a whole state)
bool is_diff
