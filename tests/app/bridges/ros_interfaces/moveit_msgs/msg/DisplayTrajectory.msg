# A plan to display, as MoveIt publishes every plan it makes (on /display_planned_path).

# the robot model the plan was made for
string model_id

# the plan: one or more trajectories, each starting where the one before it ended
RobotTrajectory[] trajectory

# the robot's state at the start of the plan (the joints the trajectories do not move)
RobotState trajectory_start
