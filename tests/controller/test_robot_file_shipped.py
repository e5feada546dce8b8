"""The shipped robot files: each loads, its kinematics equal pinocchio's on the same URDF, and the
default file is today's robot (joints, limits, home, mount, tray, base)."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import RobotModel, shipped_urdf_path
from sloshless.controller.nmpc.config import LimitsConfig
from sloshless.controller.robot_config import default_robot_config
from sloshless.controller.robot_description import (
    DEFAULT_ROBOT_FILE,
    ROBOTS_DIR,
    RobotFileWarning,
    default_robot_description,
    load_robot_description,
)
from sloshless.controller.urdf_chain import parse_joints, rpy_matrix

SHIPPED = sorted(p.name for p in ROBOTS_DIR.glob("*.yaml"))


def _load(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return load_robot_description(ROBOTS_DIR / name)


def _random_postures(desc, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(desc.lower), desc.lower, -math.pi)
    hi = np.where(np.isfinite(desc.upper), desc.upper, math.pi)
    return rng.uniform(lo, hi, size=(n, desc.n_arm))


def _pinocchio_fk(desc):
    """``q -> {link: T_base_link}`` of the chain links by pinocchio on the file's URDF, joints
    mapped by name (a continuous joint is (cos, sin) there), mount and tray composed."""
    model = pin.buildModelFromXML(desc.urdf)
    data = model.createData()

    def fk(q):
        qv = pin.neutral(model)
        for name, value in zip(desc.joint_names, q, strict=True):
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 2:
                qv[joint.idx_q:joint.idx_q + 2] = (math.cos(value), math.sin(value))
            else:
                qv[joint.idx_q] = value
        pin.framesForwardKinematics(model, data, qv)
        T_world_root = data.oMf[model.getFrameId(desc.root_link)].homogeneous
        out = {}
        for link in desc.links:
            T_world_link = data.oMf[model.getFrameId(link)].homogeneous
            out[link] = desc.T_base_root @ np.linalg.solve(T_world_root, T_world_link)
        out["tray"] = out[desc.tip_link] @ desc.T_tip_tray
        return out

    return fk


@pytest.mark.parametrize("name", ["jackal-j2n6s300.yaml", "ridgeback-ur5e.yaml"])
def test_world_fk_places_the_base(name: str) -> None:
    desc = _load(name)
    world = desc.casadi_world_fk("tray")
    rng = np.random.default_rng(1)
    for q in _random_postures(desc, 5, seed=2):
        x, y, yaw = rng.uniform(-3, 3, 3)
        T_world_base = np.eye(4)
        T_world_base[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T_world_base[:2, 3] = (x, y)
        assert np.allclose(np.array(world([x, y, yaw], q)), T_world_base @ desc.fk(q),
                           atol=1e-12)


def test_the_shipped_robots_are_there() -> None:
    assert SHIPPED == ["jackal-gen3.yaml", "jackal-j2n6s300.yaml", "ridgeback-ur5e.yaml",
                       "table-ur5e.yaml"]
    readme = (ROBOTS_DIR / "README.md").read_text()
    for name in SHIPPED:
        assert f"`{name}`" in readme  # each with where its URDF came from and its licence


@pytest.mark.parametrize("name", SHIPPED)
def test_chain_fk_equals_pinocchio(name: str) -> None:
    desc = _load(name)
    fk = _pinocchio_fk(desc)
    casadi_tray = desc.casadi_fk("tray")
    for q in _random_postures(desc, 20, seed=28):
        expected = fk(q)
        poses = desc.link_poses(q)
        for link, T in expected.items():
            assert np.allclose(poses[link], T, atol=1e-9), (name, link)
        assert np.allclose(np.array(casadi_tray(q)), expected["tray"], atol=1e-9)


@pytest.mark.parametrize("name", SHIPPED)
def test_home_is_within_limits_and_the_tray_level(name: str) -> None:
    desc = _load(name)
    assert np.all(desc.lower <= desc.home) and np.all(desc.home <= desc.upper)
    T = desc.home_tray_pose()
    tilt_deg = math.degrees(math.atan2(float(np.linalg.norm(T[:2, 2])), T[2, 2]))
    # level_at_home: base_link's axes; the default file gives robot.yaml's rpy (6 decimals)
    exact = desc.spec.tray.level_at_home
    assert tilt_deg < (1e-6 if exact else 1e-4)
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-9 if exact else 1e-6)
    assert T[2, 3] > 0.3  # above the base (or the table)
    if desc.spec.arm.spheres is None:  # generated: at least one a link
        assert len(desc.arm_spheres.spheres) >= desc.n_arm


def test_seven_dof_and_omni_files() -> None:
    gen3 = _load("jackal-gen3.yaml")
    assert (gen3.n_arm, gen3.base_kind) == (7, "diff_drive")
    assert gen3.joint_names == tuple(f"Actuator{i}" for i in range(1, 8))
    assert gen3.continuous_joints == ("Actuator1", "Actuator3", "Actuator5", "Actuator7")
    assert gen3.upper[[1, 3, 5]] == pytest.approx([2.41, 2.66, 2.23])
    assert gen3.velocity_limits == pytest.approx([0.8727] * 7)
    omni = _load("ridgeback-ur5e.yaml")
    assert (omni.n_arm, omni.base_kind) == (6, "omni")
    assert omni.base_limits.speed.linear == 1.0
    assert omni.spec.bridge.arm_command.type == "std_msgs/Float64MultiArray"
    fixed = _load("table-ur5e.yaml")
    assert fixed.base_kind == "fixed" and fixed.base_limits is None and fixed.base_spheres == ()
    assert fixed.spec.bridge.base_command is None


def test_meshes_not_vendored_load_with_a_warning() -> None:
    with pytest.warns(RobotFileWarning, match=r"arm.urdf: 8 mesh file\(s\) not found .*"
                      r"Shoulder_Link.*covered along their frames"):
        desc = load_robot_description(ROBOTS_DIR / "jackal-gen3.yaml")
    assert desc.arm_spheres.from_geometry == ()
    assert len(desc.warnings) == 1


def test_default_file_is_todays_robot() -> None:
    desc = default_robot_description()
    assert desc.source == str(DEFAULT_ROBOT_FILE) and desc.warnings == ()
    assert desc.joint_names == kin.ARM_JOINTS
    assert desc.home == pytest.approx(kin.HOME_Q, abs=0)
    assert desc.velocity_limits == pytest.approx(kin.VELOCITY_LIMITS, rel=1e-9)
    for joint, chain_joint in zip(desc.joints, (j for j in kin.ARM_CHAIN if j.kind != "fixed"),
                                  strict=True):
        assert joint.kind == chain_joint.kind
        assert joint.continuous == (chain_joint.kind == "continuous")
        if not joint.continuous:
            assert joint.lower == pytest.approx(chain_joint.lower, rel=1e-9)
            assert joint.upper == pytest.approx(chain_joint.upper, rel=1e-9)
    limits = LimitsConfig()
    assert desc.acceleration_limits == pytest.approx(limits.acceleration[2:])
    assert desc.jerk_limits == pytest.approx(limits.jerk[2:])
    base = desc.base_limits
    assert (base.speed.linear, base.speed.angular) == limits.velocity[:2]
    assert (base.acceleration.linear, base.acceleration.angular) == limits.acceleration[:2]
    assert (base.jerk.linear, base.jerk.angular) == limits.jerk[:2]
    config = default_robot_config()
    chassis = config.base.chassis_size
    assert desc.spec.base.footprint == pytest.approx(chassis[:2])
    assert desc.spec.base.height == pytest.approx(config.base.chassis_bottom_z + chassis[2])
    assert desc.spec.base.ground_clearance == pytest.approx(config.base.chassis_bottom_z)
    assert desc.spec.arm.mount.xyz == pytest.approx(config.arm_mount.xyz)
    assert desc.spec.arm.mount.rpy == pytest.approx((0.0, 0.0, config.arm_mount.yaw))
    assert desc.spec.tray.xyz == pytest.approx(config.tray.xyz)
    assert desc.spec.tray.size == pytest.approx(config.tray.size)
    # The tray is robot.yaml's, to the last digit.
    assert not desc.spec.tray.level_at_home and desc.spec.tray.rpy == config.tray.rpy
    assert np.array_equal(desc.T_tip_tray[:3, :3], rpy_matrix(config.tray.rpy))


def test_default_file_kinematics_equal_todays_model() -> None:
    desc, model = default_robot_description(), RobotModel()
    for q in _random_postures(desc, 10, seed=6):
        poses = model.link_poses([0.0, 0.0, 0.0], q)
        mine = desc.link_poses(q)
        for link in [*desc.links, "tray"]:
            assert np.allclose(mine[link], poses[link], atol=1e-9), link


def test_the_default_robot_is_its_config_to_the_last_digit() -> None:
    """``RobotModel()`` (the runner, ``prepare``, ``serve``) and
    ``RobotModel(default_robot_config())`` (a :class:`~app.runtime.Runtime` made without a
    robot) are one robot to the last bit: any
    difference (the chassis height was 0.24999999999999997 against 0.250) makes their NMPC
    another compiled variant, tens of seconds of gcc on a new machine."""
    config = RobotModel().config
    assert config.model_copy(update={"robot_file": None}) == default_robot_config()


def test_vendored_arm_urdf_is_the_shipped_urdfs_arm() -> None:
    desc = default_robot_description()
    shipped_text = shipped_urdf_path().read_text()
    shipped = parse_joints(shipped_text)
    mine = parse_joints(desc.urdf)
    for link in desc.links[1:]:
        assert mine[link] == shipped[link]
    def limits(text):
        return {j.get("name"): j.find("limit").attrib for j in ET.fromstring(text).findall("joint")
                if j.find("limit") is not None}
    assert limits(desc.urdf) == {k: v for k, v in limits(shipped_text).items()
                                 if k in desc.joint_names}
    def collisions(text):
        return {link.get("name"): ET.tostring(link.find("collision"))
                for link in ET.fromstring(text).findall("link")
                if link.get("name") in desc.links and link.find("collision") is not None}
    assert collisions(desc.urdf) == collisions(shipped_text)


@pytest.mark.parametrize("name", SHIPPED)
def test_robot_model_of_each_file(name: str) -> None:
    """RobotModel builds each shipped robot (no meshes needed): its limits are the file's and its
    links and tray are the description's, the base placed in the world."""
    desc = _load(name)
    model = RobotModel(desc)
    assert model.n_arm == desc.n_arm and model.joint_names == desc.joint_names
    assert model.base_kind == desc.base_kind
    assert np.array_equal(model.home, desc.home)
    assert np.array_equal(model.velocity_limits, desc.velocity_limits)
    assert "<mesh" not in model.urdf
    assert model.config.robot_file == desc.source
    assert RobotModel(model.config).urdf == model.urdf  # the config rebuilds the same robot
    names = {link: model.arm_base_frame if link == desc.root_link else link
             for link in desc.links}
    base = np.array([0.4, -0.3, 0.7])
    T_world_base = np.eye(4)
    T_world_base[:2, :2] = [[math.cos(base[2]), -math.sin(base[2])],
                            [math.sin(base[2]), math.cos(base[2])]]
    T_world_base[:2, 3] = base[:2]
    for q in _random_postures(desc, 5, seed=3):
        poses = model.link_poses(base, q)
        mine = desc.link_poses(q)
        for link in [*desc.links, "tray"]:
            assert np.allclose(poses[names.get(link, link)], T_world_base @ mine[link],
                               atol=1e-12), link
        J = model.whole_body_jacobian(base, q)
        assert J.shape == (6, model.n_base_inputs + desc.n_arm)
        assert model.arm_jacobian(q).shape == (6, desc.n_arm)
