"""rosbridge v2 protocol operations and the ROS messages the robot speaks, as plain dicts.

Protocol: RobotWebTools rosbridge_suite ``ROSBRIDGE_PROTOCOL.md`` (v2.0), ops ``advertise``,
``unadvertise``, ``publish``, ``subscribe``, ``unsubscribe``. Messages:

- ``geometry_msgs/Twist`` on the Jackal's ``/cmd_vel``: ``linear.x`` m/s, ``angular.z`` rad/s
  (and ``linear.y`` m/s on an omnidirectional base).
- ``kinova_msgs/JointVelocity`` on kinova-ros's ``/j2n6s300_driver/in/joint_velocity``: fields
  ``joint1`` .. ``joint7`` in deg/s (``joint7`` unused on a 6-joint arm), to be sent at 100 Hz.
- ``sensor_msgs/JointState`` from ``/j2n6s300_driver/out/joint_state``: joints BY NAME, rad and
  rad/s (Kinova's physical angles; the finger joints are ignored).
- ``nav_msgs/Odometry`` from ``/odometry/filtered``: pose (world frame ``odom``) and twist (in the
  child frame ``base_link``); the ROS quaternion is ``{x, y, z, w}``.
- ``geometry_msgs/PoseStamped`` from vrpn_client_ros's ``/vrpn_client_node/<name>/pose``: a
  motion-capture rigid body's pose in ``header.frame_id``, m; the header stamp is ROS 1's
  ``{secs, nsecs}`` or ROS 2's ``{sec, nanosec}``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from sloshless.controller.robot_description import default_robot_description

TWIST = "geometry_msgs/Twist"
JOINT_VELOCITY = "kinova_msgs/JointVelocity"
#: Joints a ``kinova_msgs/JointVelocity`` carries (joint1..joint7).
KINOVA_JOINTS = 7
JOINT_STATE = "sensor_msgs/JointState"
ODOMETRY = "nav_msgs/Odometry"
POSE_STAMPED = "geometry_msgs/PoseStamped"

Json = dict[str, Any]


def advertise(topic: str, msg_type: str, op_id: str) -> Json:
    return {"op": "advertise", "id": op_id, "topic": topic, "type": msg_type}


def unadvertise(topic: str, op_id: str) -> Json:
    return {"op": "unadvertise", "id": op_id, "topic": topic}


def subscribe(topic: str, msg_type: str, op_id: str, queue_length: int = 1) -> Json:
    return {"op": "subscribe", "id": op_id, "topic": topic, "type": msg_type,
            "queue_length": queue_length}


def unsubscribe(topic: str, op_id: str) -> Json:
    return {"op": "unsubscribe", "id": op_id, "topic": topic}


def publish(topic: str, msg: Json) -> Json:
    return {"op": "publish", "topic": topic, "msg": msg}


def twist(v: float, omega: float, vy: float = 0.0) -> Json:
    """``geometry_msgs/Twist`` of a base: forward m/s (``linear.x``), yaw rate rad/s
    (``angular.z``) and, for an omnidirectional base, sideways m/s (``linear.y``)."""
    return {"linear": {"x": float(v), "y": float(vy), "z": 0.0},
            "angular": {"x": 0.0, "y": 0.0, "z": float(omega)}}


def joint_velocity(dq: Sequence[float]) -> Json:
    """``kinova_msgs/JointVelocity`` of a Kinova arm's joint rates (1 to 7, root to tip) given in
    rad/s (sent in deg/s; the message's joints beyond the arm's are 0)."""
    if not 1 <= len(dq) <= KINOVA_JOINTS:
        raise ValueError(f"expected 1 to {KINOVA_JOINTS} joint rates, got {len(dq)}")
    msg = {f"joint{i + 1}": 0.0 for i in range(KINOVA_JOINTS)}
    msg.update({f"joint{i + 1}": math.degrees(float(w)) for i, w in enumerate(dq)})
    return msg


FLOAT64_MULTI_ARRAY = "std_msgs/Float64MultiArray"


def float64_multi_array(values: Sequence[float]) -> Json:
    """``std_msgs/Float64MultiArray`` of ``values`` (no layout: one flat vector), as ros2_control's
    ``forward_velocity_controller`` takes its joints' rates (rad/s, in its joints' order)."""
    return {"layout": {"dim": [], "data_offset": 0}, "data": [float(v) for v in values]}


def arm_velocity(msg_type: str, dq: Sequence[float]) -> Json:
    """The arm's joint rates (rad/s, root to tip) as a ``msg_type`` message
    (:data:`JOINT_VELOCITY` in deg/s, or :data:`FLOAT64_MULTI_ARRAY` in rad/s).

    Raises:
        ValueError: another type.
    """
    if msg_type == JOINT_VELOCITY:
        return joint_velocity(dq)
    if msg_type == FLOAT64_MULTI_ARRAY:
        return float64_multi_array(dq)
    raise ValueError(f"arm command type {msg_type!r}: give {JOINT_VELOCITY} or "
                     f"{FLOAT64_MULTI_ARRAY}")


def parse_joint_state(msg: Mapping[str, Any], joint_names: Sequence[str] | None = None
                      ) -> tuple[list[float], list[float]]:
    """Arm angles (rad) and rates (rad/s) of ``joint_names`` (default: the default robot's),
    root to tip, mapped by name.

    Raises:
        ValueError: an arm joint is missing, or a value is not a finite number.
    """
    if not isinstance(msg, Mapping):
        raise ValueError(f"joint_state is {type(msg).__name__}, not an object")
    names, position, velocity = (msg.get(k) or [] for k in ("name", "position", "velocity"))
    for key, value in (("name", names), ("position", position), ("velocity", velocity)):
        if not isinstance(value, list | tuple):
            raise ValueError(f"joint_state's {key} is {type(value).__name__}, not a list")
    index = {n: i for i, n in enumerate(names) if isinstance(n, str)}
    joints = (default_robot_description().joint_names if joint_names is None
              else tuple(joint_names))
    missing = [n for n in joints if n not in index]
    if missing:
        raise ValueError(f"joint_state lacks {', '.join(missing)}")
    q, dq = [], []
    for n in joints:
        i = index[n]
        if i >= len(position):
            raise ValueError(f"joint_state has no position for {n}")
        q.append(_finite(position[i], f"position of {n}"))
        dq.append(_finite(velocity[i], f"velocity of {n}") if i < len(velocity) else 0.0)
    return q, dq


def parse_odometry(msg: Mapping[str, Any]) -> tuple[float, float, float, float, float, float]:
    """``(x, y, yaw, v, vy, omega)`` from ``nav_msgs/Odometry``: m, m, rad, m/s (``linear.x``,
    ``linear.y``: the base's own axes, ROS's child frame), rad/s.

    Raises:
        ValueError: a field is missing or not a finite number.
    """
    try:
        p = msg["pose"]["pose"]["position"]
        o = msg["pose"]["pose"]["orientation"]
        lin = msg["twist"]["twist"]["linear"]
        ang = msg["twist"]["twist"]["angular"]
        x, y = _finite(p["x"], "x"), _finite(p["y"], "y")
        qx, qy, qz, qw = (_finite(o[k], f"orientation.{k}") for k in "xyzw")
        v, omega = _finite(lin["x"], "linear.x"), _finite(ang["z"], "angular.z")
        vy = _finite(lin.get("y", 0.0), "linear.y")
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"odometry message lacks {exc}") from None
    return x, y, yaw_from_quaternion(qw, qx, qy, qz), v, vy, omega


def parse_pose_stamped(msg: Any) -> tuple[float, str, tuple[float, float, float]]:
    """``(stamp, frame_id, (x, y, z))`` of a ``geometry_msgs/PoseStamped``: s (the publisher's
    clock), the frame's name, m. The orientation is not read (tracked obstacles are spheres and
    upright shapes).

    Raises:
        ValueError: not an object, a field missing, or a value not a finite number.
    """
    if not isinstance(msg, Mapping):
        raise ValueError(f"the message is {type(msg).__name__}, not an object")
    try:
        header, p = msg["header"], msg["pose"]["position"]
        stamp = header["stamp"]
        if not isinstance(stamp, Mapping):
            raise ValueError(f"header.stamp is not an object: {stamp!r}")
        if "sec" in stamp:  # ROS 2
            secs, nsecs = stamp["sec"], stamp.get("nanosec", 0)
        else:
            secs, nsecs = stamp["secs"], stamp.get("nsecs", 0)
        t = _finite(secs, "header.stamp seconds") + 1e-9 * _finite(nsecs, "header.stamp "
                                                                    "nanoseconds")
        frame = header.get("frame_id", "")
        if not isinstance(frame, str):
            raise ValueError(f"header.frame_id is not a string: {frame!r}")
        xyz = (_finite(p["x"], "position.x"), _finite(p["y"], "position.y"),
               _finite(p["z"], "position.z"))
    except KeyError as exc:
        raise ValueError(f"pose message lacks {exc}") from None
    except (TypeError, AttributeError) as exc:
        raise ValueError(f"pose message is malformed: {exc}") from None
    if t <= 0.0:
        raise ValueError("header.stamp is zero (the publisher does not stamp its poses)")
    return t, frame, xyz


def yaw_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    """Rotation about z (rad) of a unit quaternion (ZYX Euler yaw)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} is not a number: {_short(value)}")
    try:
        out = float(value)
    except OverflowError:  # an integer beyond the floats (JSON integers are unbounded)
        raise ValueError(f"{what} is too large: {_short(value)}") from None
    if not math.isfinite(out):
        raise ValueError(f"{what} is not finite")
    return out


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters, for a refusal's message."""
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        text = f"an integer of {value.bit_length()} bits"
    return text if len(text) <= limit else text[:limit] + "..."
