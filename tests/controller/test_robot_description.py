"""The shipped URDF: pinocchio, pybullet and yourdfpy load one file, with Kinova's limits."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import default_model, shipped_urdf_path
from sloshless.controller.robot_config import default_robot_config, load_robot_config
from sloshless.controller.urdf_builder import build_urdf


def test_shipped_urdf_is_the_generated_one() -> None:
    assert shipped_urdf_path().read_text() == build_urdf(default_robot_config()), (
        "run `sloshless urdf --out shipped` after changing the robot description"
    )


def test_joint_limits_are_kinovas() -> None:
    root = ET.fromstring(shipped_urdf_path().read_text())
    joints = {j.get("name"): j for j in root.iter("joint")}
    for i in (1, 4, 5, 6):
        assert joints[f"j2n6s300_joint_{i}"].get("type") == "continuous"
    for i, (lo, hi) in ((2, (47, 313)), (3, (19, 341))):
        j = joints[f"j2n6s300_joint_{i}"]
        assert j.get("type") == "revolute"
        limit = j.find("limit")
        assert math.degrees(float(limit.get("lower"))) == pytest.approx(lo)
        assert math.degrees(float(limit.get("upper"))) == pytest.approx(hi)
    for i in range(1, 7):
        vel = float(joints[f"j2n6s300_joint_{i}"].find("limit").get("velocity"))
        assert math.degrees(vel) == pytest.approx(36 if i <= 3 else 48)
    links = {link.get("name") for link in root.iter("link")}
    assert {kin.BASE_LINK, *kin.ARM_LINKS, kin.EE_LINK, "tray", "base_link"} <= links


def test_base_dimensions() -> None:
    root = ET.fromstring(shipped_urdf_path().read_text())
    chassis = next(link for link in root.iter("link") if link.get("name") == "chassis_link")
    size = [float(v) for v in chassis.find("visual/geometry/box").get("size").split()]
    assert size == pytest.approx([0.508, 0.430, 0.250])
    wheels = [link for link in root.iter("link") if "wheel" in link.get("name")]
    assert len(wheels) == 4
    for w in wheels:
        assert float(w.find("visual/geometry/cylinder").get("radius")) == pytest.approx(0.098)
    total = sum(float(link.find("inertial/mass").get("value"))
                for link in [chassis, *wheels])
    assert total == pytest.approx(17.0, abs=0.5)


def test_pybullet_link_poses_agree_with_pinocchio() -> None:
    model = default_model()
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(shipped_urdf_path()), useFixedBase=True, physicsClientId=client)
        index = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode(): i
                 for i in range(pb.getNumJoints(body, physicsClientId=client))}
        link_index = {pb.getJointInfo(body, i, physicsClientId=client)[12].decode(): i
                      for i in range(pb.getNumJoints(body, physicsClientId=client))}
        rng = np.random.default_rng(7)
        for _ in range(5):
            q = rng.uniform(0.5, 5.5, 6)
            for name, value in zip(kin.ARM_JOINTS, q, strict=True):
                pb.resetJointState(body, index[name], value, physicsClientId=client)
            poses = model.link_poses([0, 0, 0], q)
            for link in (*kin.ARM_LINKS, kin.EE_LINK, "tray"):
                state = pb.getLinkState(body, link_index[link], computeForwardKinematics=True,
                                        physicsClientId=client)
                pos, quat_xyzw = np.array(state[4]), state[5]
                R = np.array(pb.getMatrixFromQuaternion(quat_xyzw)).reshape(3, 3)
                assert np.allclose(pos, poses[link][:3, 3], atol=1e-6), link
                assert np.allclose(R, poses[link][:3, :3], atol=1e-6), link
    finally:
        pb.disconnect(client)


def test_yourdfpy_loads_the_robot() -> None:
    yourdfpy = pytest.importorskip("yourdfpy")
    urdf = yourdfpy.URDF.load(str(shipped_urdf_path()))
    cfg = {name: 0.0 for name in urdf.actuated_joint_names}
    cfg.update(dict(zip(kin.ARM_JOINTS, kin.HOME_Q, strict=True)))
    urdf.update_cfg(cfg)
    T = urdf.get_transform("tray", "base_link")
    p, _ = default_model().frame_pose([0, 0, 0], kin.HOME_Q, "tray")
    assert np.allclose(T[:3, 3], p, atol=1e-6)


def test_bad_robot_config_names_the_field(tmp_path) -> None:
    bad = tmp_path / "robot.yaml"
    bad.write_text("tray: {size: [0.2, 0.2, 0.01], mass: -1, xyz: [0, 0, 0], rpy: [0, 0, 0]}\n")
    with pytest.raises(ValueError, match="tray.mass"):
        load_robot_config(bad)
    cases = {
        "tray: {size: [0.2, -0.2, 0.01], mass: 1, xyz: [0, 0, 0], rpy: [0, 0, 0]}\n":
            r"robot.yaml: tray.size.1: Input should be greater than or equal to 0.001$",
        "base: [unclosed\n": r"robot.yaml: invalid YAML at line 2",
        "- a list\n": r"robot.yaml: \(top level\): ",
        "tray: {mass: 1, xyz: [0, 0, 0], rpy: [0, 0, 0]}\ncolour: red\n":
            r"robot.yaml: colour: unknown field$",
    }
    for text, message in cases.items():
        bad.write_text(text)
        with pytest.raises(ValueError, match=message) as err:
            load_robot_config(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="cannot read"):
        load_robot_config(tmp_path / "missing.yaml")
