"""The arm of each shipped robot as a URDF that pybullet, yourdfpy and pinocchio load although
its meshes are not vendored: the same kinematics, capsules where the geometry is missing."""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from sloshless.controller.robot_description import (
    ROBOTS_DIR,
    RobotFileWarning,
    load_robot_description,
)
from sloshless.controller.urdf_primitive import primitive_arm_urdf

SHIPPED = sorted(p.name for p in ROBOTS_DIR.glob("*.yaml"))


def _load(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return load_robot_description(ROBOTS_DIR / name)


@pytest.mark.parametrize("name", SHIPPED)
def test_pybullet_loads_the_arm_with_the_same_kinematics(name: str, tmp_path: Path) -> None:
    desc = _load(name)
    path = tmp_path / "arm.urdf"
    path.write_text(primitive_arm_urdf(desc))
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        infos = [pb.getJointInfo(body, i, physicsClientId=client)
                 for i in range(pb.getNumJoints(body, physicsClientId=client))]
        joint_index = {info[1].decode(): info[0] for info in infos}
        link_index = {info[12].decode(): info[0] for info in infos}
        assert set(link_index) == set(desc.links[1:])
        rng = np.random.default_rng(4)
        lo = np.where(np.isfinite(desc.lower), desc.lower, -math.pi)
        hi = np.where(np.isfinite(desc.upper), desc.upper, math.pi)
        T_root_base = np.linalg.inv(desc.T_base_root)
        for q in rng.uniform(lo, hi, (5, desc.n_arm)):
            for joint, value in zip(desc.joint_names, q, strict=True):
                pb.resetJointState(body, joint_index[joint], value, physicsClientId=client)
            for link in desc.links[1:]:
                state = pb.getLinkState(body, link_index[link], computeForwardKinematics=True,
                                        physicsClientId=client)
                R = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                T = T_root_base @ desc.fk(q, link)
                assert np.allclose(state[4], T[:3, 3], atol=1e-6), (name, link)
                assert np.allclose(R, T[:3, :3], atol=1e-6), (name, link)
    finally:
        pb.disconnect(client)


def test_missing_geometry_becomes_capsules_and_other_loaders_read_it(tmp_path: Path) -> None:
    desc = _load("jackal-gen3.yaml")
    text = primitive_arm_urdf(desc)
    root = ET.fromstring(text)
    assert "package://" not in text and root.find("link/collision/geometry/mesh") is None
    for link in root.findall("link"):
        shapes = [g.tag for g in link.iterfind("collision/geometry/*")]
        if link.get("name") in desc.arm_spheres.from_frames:
            assert shapes == ["sphere", "cylinder", "sphere"], link.get("name")
    assert root.find("link[@name='Shoulder_Link']/inertial/mass").get("value") == "1.3773"
    model = pin.buildModelFromXML(text)
    assert model.nq == 11 and model.nv == 7  # four continuous joints as (cos, sin)
    yourdfpy = pytest.importorskip("yourdfpy")
    path = tmp_path / "gen3.urdf"
    path.write_text(text)
    urdf = yourdfpy.URDF.load(str(path))
    urdf.update_cfg(dict(zip(desc.joint_names, desc.home, strict=True)))
    T = urdf.get_transform("EndEffector_Link", "base_link")
    assert np.allclose(desc.T_base_root @ T, desc.fk(desc.home, "EndEffector_Link"), atol=1e-9)
    # the UR's drake:acceleration attributes are left out; the j2n6s300's cylinders kept
    assert "acceleration" not in primitive_arm_urdf(_load("table-ur5e.yaml"))
    j2 = ET.fromstring(primitive_arm_urdf(_load("jackal-j2n6s300.yaml")))
    assert len(j2.findall("link/collision/geometry/cylinder")) == 7
