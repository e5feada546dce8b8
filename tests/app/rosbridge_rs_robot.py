"""The robot's side on rosbridge-server-rs, for test_rosbridge_strict.py: a roslibpy client (run by
the server's own venv: ``python rosbridge_rs_robot.py PORT SECONDS [mocap]``) that publishes the
arm's joint state and the base's odometry at 100 Hz, at home and at rest, counts the commands it
gets, and prints what it got as one JSON line when the time is up. With ``mocap`` it is the
motion-capture system too: ``geometry_msgs/PoseStamped`` of a walker (``WALKER_V``, ROS 2 stamps
from this clock, frame ``world``) on ``/vrpn_client_node/walker/pose``, as vrpn_client_ros. With
``ros2_control NAMES HOME`` (comma-separated) it is an arm under ros2_control instead: those
joints at HOME on ``/joint_states``, commanded on ``/forward_velocity_controller/commands``
(``std_msgs/Float64MultiArray``)."""

import json
import sys
import time

import roslibpy

HOME = [4.8046852, 2.92482, 1.002, 4.2031852, 1.4458, 1.3233]
WALKER_V = (0.5, 0.2, 0.0)  # m/s


def main() -> None:
    port, seconds = int(sys.argv[1]), float(sys.argv[2])
    mocap = sys.argv[3:] == ["mocap"]
    ros2_control = sys.argv[3:4] == ["ros2_control"]
    ros = roslibpy.Ros(host="127.0.0.1", port=port)
    ros.run()
    names = [f"j2n6s300_joint_{i}" for i in range(1, 7)]
    home, state_topic = HOME, "/j2n6s300_driver/out/joint_state"
    arm_topic, arm_type = "/j2n6s300_driver/in/joint_velocity", "kinova_msgs/JointVelocity"
    if ros2_control:
        names = sys.argv[4].split(",")
        home = [float(v) for v in sys.argv[5].split(",")]
        state_topic = "/joint_states"
        arm_topic, arm_type = "/forward_velocity_controller/commands", "std_msgs/Float64MultiArray"
    joints = roslibpy.Topic(ros, state_topic, "sensor_msgs/JointState")
    odom = roslibpy.Topic(ros, "/odometry/filtered", "nav_msgs/Odometry")
    joints.advertise()
    odom.advertise()
    walker = roslibpy.Topic(ros, "/vrpn_client_node/walker/pose", "geometry_msgs/PoseStamped")
    if mocap:
        walker.advertise()
    got: dict[str, list] = {"cmd_vel": [], "joint_velocity": []}
    roslibpy.Topic(ros, "/cmd_vel", "geometry_msgs/Twist").subscribe(got["cmd_vel"].append)
    roslibpy.Topic(ros, arm_topic, arm_type).subscribe(got["joint_velocity"].append)
    zero3 = {"x": 0.0, "y": 0.0, "z": 0.0}
    t0 = time.time()
    while time.time() - t0 < seconds:
        joints.publish(roslibpy.Message({"name": names, "position": home,
                                         "velocity": [0.0] * len(names),
                                         "effort": [0.0] * len(names)}))
        odom.publish(roslibpy.Message({
            "header": {"frame_id": "odom"}, "child_frame_id": "base_link",
            "pose": {"pose": {"position": zero3,
                              "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
            "twist": {"twist": {"linear": zero3, "angular": zero3}}}))
        if mocap:
            now = time.time()
            sec, nanosec = divmod(round(now * 1e9), 1_000_000_000)
            p = {k: 3.0 + v * (now - t0) for k, v in zip("xyz", WALKER_V, strict=True)}
            walker.publish(roslibpy.Message({
                "header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": "world"},
                "pose": {"position": p,
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}))
        time.sleep(0.01)
    moving = [m for m in got["cmd_vel"] if m["linear"]["x"] != 0.0]
    print(json.dumps({"cmd_vel": len(got["cmd_vel"]), "moving_cmd_vel": len(moving),
                      "last_moving_cmd_vel": (moving or [None])[-1],
                      "joint_velocity": len(got["joint_velocity"]),
                      "last_joint_velocity": (got["joint_velocity"] or [None])[-1]}), flush=True)
    ros.terminate()


if __name__ == "__main__":
    main()
