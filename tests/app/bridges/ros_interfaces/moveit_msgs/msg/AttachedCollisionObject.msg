# A collision object attached to a link of the robot.

# the link the object is attached to (by a fixed joint)
string link_name

# the object (shapes and poses); with operation REMOVE and no id, every object on link_name
CollisionObject object

# the links the object may touch besides link_name
string[] touch_links

# the posture that releases the object (e.g. the gripper's open posture)
trajectory_msgs/JointTrajectory detach_posture

# the object's weight, if known
float64 weight
