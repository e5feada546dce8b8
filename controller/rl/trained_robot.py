"""Which robot a learned policy was trained on, and the check that it fits the robot it drives.

A policy's record (the SB3 zip's ``sloshless.json``, the water policy's ``meta``) names its robot
under ``"robot"``: ``{"name": ..., "joints": [...]}`` (:func:`robot_record`). Policies recorded
before robots were data have none: they were all trained on the default robot, so that is what
:func:`check_trained_robot` assumes for them.
"""

from __future__ import annotations

from typing import Any

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.robot_description import default_robot_description


def robot_record(robot: RobotModel) -> dict[str, Any]:
    """The record of the robot a policy is trained on: its name and its arm's joints."""
    return {"name": robot.description.name, "joints": list(robot.joint_names)}


def default_record() -> dict[str, Any]:
    """The record of a policy without one: the default robot's."""
    desc = default_robot_description()
    return {"name": desc.name, "joints": list(desc.joint_names)}


def check_trained_robot(record: dict[str, Any] | None, robot: RobotModel, n_actions: int,
                        what: str, train_command: str) -> None:
    """Check that a policy (``what``: its name and file, for the message) trained on the robot
    of ``record`` (``None``: :func:`default_record`) and acting on ``n_actions`` joints can drive
    ``robot``; ``train_command`` is the command that trains one (for the message).

    Raises:
        ValueError: another number of joints, or other joints (names differ), than ``robot``'s
            arm; the message names both robots and how to train one for this robot.
    """
    trained = record or default_record()
    joints = tuple(trained.get("joints", ()))
    name = robot.description.name
    if n_actions != robot.n_arm or joints != tuple(robot.joint_names):
        raise ValueError(
            f"{what}: trained on robot {trained.get('name', '?')!r} ({len(joints)} joints: "
            f"{', '.join(joints)}), not on {name!r} ({robot.n_arm} joints: "
            f"{', '.join(robot.joint_names)}); train one for it: {train_command}")
