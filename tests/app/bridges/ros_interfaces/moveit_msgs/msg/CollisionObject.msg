# An object in the planning scene: its shapes, where they are, and what to do with it.

# the frame the poses are given in
std_msgs/Header header

# the object's pose in the header's frame; its shapes' and subframes' poses are relative to it
geometry_msgs/Pose pose

# the object's name in the planning scene
string id

# its type in a database of known objects
object_recognition_msgs/ObjectType type

# solid primitives, each at its pose
shape_msgs/SolidPrimitive[] primitives
geometry_msgs/Pose[] primitive_poses

# meshes, each at its pose
shape_msgs/Mesh[] meshes
geometry_msgs/Pose[] mesh_poses

# planes (their equations), each at its pose
shape_msgs/Plane[] planes
geometry_msgs/Pose[] plane_poses

# named frames on the object to plan with (the object's id/name), as many names as poses
string[] subframe_names
geometry_msgs/Pose[] subframe_poses

# the operations: add (or replace), remove, append shapes to it, move it (no shapes given)
byte ADD=0
byte REMOVE=1
byte APPEND=2
byte MOVE=3

# the operation to perform
byte operation
