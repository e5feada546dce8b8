"""A robot description file and its loader: what loads, what each bad file is told (one line
naming the field, a RobotFileError), limit overrides and continuous joints."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sloshless.controller.robot_description import (
    DEFAULT_ROBOT_FILE,
    ROBOTS_DIR,
    RobotFileError,
    load_robot_description,
    parse_robot_file,
)

J2N6 = ROBOTS_DIR / "j2n6s300" / "j2n6s300.urdf"
BASE = yaml.safe_load(DEFAULT_ROBOT_FILE.read_text())

PRISMATIC_URDF = """<robot name="slider">
  <link name="root"/><link name="carriage"/><link name="hand"/>
  <joint name="slide" type="prismatic"><parent link="root"/><child link="carriage"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1" velocity="0.5" effort="10"/></joint>
  <joint name="turn" type="revolute"><parent link="carriage"/><child link="hand"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="10"/></joint>
</robot>
"""


def _write(tmp_path: Path, changes: dict | None = None, drop: tuple[str, ...] = (),
           urdf: Path = J2N6) -> Path:
    """The default robot file with ``changes`` (dotted keys -> values) and ``drop`` (dotted
    keys removed), its URDF by absolute path."""
    data = copy.deepcopy(BASE)
    data["arm"]["urdf"] = str(urdf)
    if urdf != J2N6:  # the default file's spheres are the Jaco2's links
        data["arm"].pop("spheres", None)
    for key, value in (changes or {}).items():
        *parents, last = key.split(".")
        node = data
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    for key in drop:
        *parents, last = key.split(".")
        node = data
        for p in parents:
            node = node[p]
        del node[last]
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _error(path: Path) -> RobotFileError:
    with pytest.raises(RobotFileError) as err:
        load_robot_description(path)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith(f"{path}: ")
    return err.value


def test_a_copy_of_the_default_loads_the_same(tmp_path: Path) -> None:
    desc = load_robot_description(_write(tmp_path))
    default = load_robot_description()
    assert desc.joint_names == default.joint_names and desc.n_arm == 6
    assert np.array_equal(desc.home, default.home)
    assert np.allclose(desc.home_tray_pose(), default.home_tray_pose(), atol=0)


@pytest.mark.parametrize(("changes", "drop", "field", "reason"), [
    ({"arm.root_link": "j2n6s300_link_3", "arm.tip_link": "j2n6s300_link_1"}, (),
     "arm.tip_link", "is not below arm.root_link 'j2n6s300_link_3'"),
    ({"arm.root_link": "no_such_link"}, (), "arm.root_link", "no link 'no_such_link'"),
    ({"arm.home": [4.8, 2.9, 1.0, 4.2, 1.4]}, (), "arm.home",
     "5 values for the 6 moving joints"),
    ({"arm.home": [4.8, 0.1, 1.0, 4.2, 1.4, 1.3]}, (), "arm.home.1",
     "0.1 rad is outside the limits of joint 'j2n6s300_joint_2', [0.8203, 5.463] rad"),
    ({"arm.limits.joints": {"j2n6s300_joint_9": {"velocity": 1.0}}}, (),
     "arm.limits.joints.j2n6s300_joint_9", "no revolute or continuous joint"),
    ({"arm.continuous": ["j2n6s300_joint_end_effector"]}, (), "arm.continuous.0",
     "no revolute or continuous joint"),
    ({"arm.spheres": [{"link": "chassis_link", "radius": 0.1}]}, (), "arm.spheres.0.link",
     "no link 'chassis_link' between root_link and tip_link"),
    ({"base.kind": "legged"}, (), "base.kind", "Input should be 'diff_drive', 'omni' or 'fixed'"),
    ({"base.footprint": None}, (), "base.footprint", "a diff_drive base needs its footprint"),
    ({"base.height": 0.03}, (), "base.height", "must be above ground_clearance"),
    ({"base.kind": "fixed"}, (), "base.limits", "a fixed base does not move"),
    ({"tray.level_at_home": True}, (), "tray", "give either level_at_home: true or rpy"),
    ({"tray.mass": -1}, (), "tray.mass", "greater than 0"),
    ({"arm.colour": "red"}, (), "arm.colour", "unknown field"),
    ({"bridge.arm_command.type": "trajectory_msgs/JointTrajectory"}, (),
     "bridge.arm_command.type", "Input should be"),
    ({}, ("bridge.odometry",), "bridge.odometry", "a diff_drive base needs one"),
    ({}, ("arm.home",), "arm.home", "Field required"),
])
def test_bad_files_get_one_line_naming_the_field(tmp_path: Path, changes: dict, drop: tuple,
                                                 field: str, reason: str) -> None:
    err = _error(_write(tmp_path, changes, drop))
    assert err.field == field
    assert reason in err.reason


def test_a_missing_urdf(tmp_path: Path) -> None:
    err = _error(_write(tmp_path, urdf=tmp_path / "nowhere.urdf"))
    assert (err.field, err.reason) == ("arm.urdf", f"no URDF file at {tmp_path / 'nowhere.urdf'}")


def test_an_unreadable_urdf(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    err = _error(_write(tmp_path, urdf=bad))
    assert err.field == "arm.urdf" and "bad.urdf is not a readable URDF" in err.reason


def test_a_prismatic_joint_is_refused(tmp_path: Path) -> None:
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(PRISMATIC_URDF)
    path = _write(tmp_path, {"arm.root_link": "root", "arm.tip_link": "hand", "arm.home": [0.0]},
                  urdf=urdf)
    err = _error(path)
    assert err.field == "arm.urdf"
    assert err.reason == ("joint 'slide' between root_link and tip_link is prismatic: only "
                          "revolute, continuous and fixed joints are supported")
    # The revolute joint alone, below the carriage, loads.
    path = _write(tmp_path, {"arm.root_link": "carriage", "arm.tip_link": "hand",
                             "arm.home": [0.5]}, urdf=urdf)
    desc = load_robot_description(path)
    assert desc.joint_names == ("turn",) and desc.upper == pytest.approx([1.0])


@pytest.mark.parametrize(("text", "where"), [
    ("name: [unclosed\n", "invalid YAML at line 2"),
    ("- a list\n", "(top level): Input should be a valid dictionary"),
])
def test_unreadable_files(tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    assert where in str(_error(path))
    with pytest.raises(RobotFileError, match=r"missing.yaml: cannot read \("):
        parse_robot_file(tmp_path / "missing.yaml")


def test_limit_overrides_and_continuous_joints(tmp_path: Path) -> None:
    path = _write(tmp_path, {
        "arm.limits.acceleration": 2.0,
        "arm.limits.joints": {
            "j2n6s300_joint_2": {"velocity": 0.3, "lower": 1.0, "upper": 5.0, "jerk": 10.0},
            "j2n6s300_joint_6": {"lower": -3.0, "upper": 3.0},
        },
        "arm.continuous": ["j2n6s300_joint_3"],
    })
    desc = load_robot_description(path)
    j = {joint.name: joint for joint in desc.joints}
    assert (j["j2n6s300_joint_2"].lower, j["j2n6s300_joint_2"].upper) == (1.0, 5.0)
    assert j["j2n6s300_joint_2"].velocity == 0.3 and j["j2n6s300_joint_2"].jerk == 10.0
    assert j["j2n6s300_joint_1"].jerk == 30.0
    assert j["j2n6s300_joint_3"].continuous  # a revolute joint declared continuous
    assert (j["j2n6s300_joint_6"].lower, j["j2n6s300_joint_6"].upper) == (-3.0, 3.0)
    assert desc.acceleration_limits == pytest.approx([2.0] * 6)
    assert desc.continuous_joints == ("j2n6s300_joint_1", "j2n6s300_joint_3",
                                      "j2n6s300_joint_4", "j2n6s300_joint_5")
    assert j["j2n6s300_joint_4"].velocity == pytest.approx(math.radians(48))
    # the overridden bounds are what home is checked against
    path = _write(tmp_path, {"arm.limits.joints": {"j2n6s300_joint_6": {"lower": -1.0,
                                                                          "upper": 1.0}}})
    assert _error(path).field == "arm.home.5"


def test_a_tray_given_by_rpy(tmp_path: Path) -> None:
    path = _write(tmp_path, {"tray.rpy": [0.0, 0.0, 0.0], "tray.level_at_home": False})
    desc = load_robot_description(path)
    assert np.allclose(desc.T_tip_tray[:3, :3], np.eye(3))
    assert np.allclose(desc.home_tray_pose(), desc.fk(desc.home, desc.tip_link)
                       @ desc.T_tip_tray)


def test_given_spheres_replace_the_generated_ones(tmp_path: Path) -> None:
    spheres = [{"link": "j2n6s300_link_3", "radius": 0.08},
               {"link": "j2n6s300_link_5", "xyz": [0.0, 0.0, 0.01], "radius": 0.07}]
    desc = load_robot_description(_write(tmp_path, {"arm.spheres": spheres}))
    assert [(s.frame, s.offset, s.radius) for s in desc.arm_spheres.spheres] == [
        ("j2n6s300_link_3", (0.0, 0.0, 0.0), 0.08), ("j2n6s300_link_5", (0.0, 0.0, 0.01), 0.07)]
    assert desc.sphere_centres(desc.home).shape == (4, 3)  # two of the base, two of the arm


def test_bad_joint_vectors() -> None:
    desc = load_robot_description()
    with pytest.raises(ValueError, match="expected 6 arm joint angles, got 7"):
        desc.fk([0.0] * 7)
    with pytest.raises(ValueError, match="finite"):
        desc.fk([0, 0, 0, 0, 0, math.nan])
    with pytest.raises(ValueError, match="not a link of the chain"):
        desc.fk(desc.home, "chassis_link")


ISSUE_EXAMPLE = """name: jackal-gen3
base:
  kind: diff_drive        # diff_drive (v, omega) | omni (vx, vy, omega) | fixed
  # footprint, height, limits (speed, acceleration, jerk), with defaults per kind
arm:
  urdf: gen3.urdf         # path relative to this file; any serial chain of revolute/\
continuous joints
  root_link: base_link
  tip_link: EndEffector_Link
  mount: {xyz: [0.10, 0.0, 0.29], rpy: [0.0, 0.0, 0.0]}   # arm root in the base frame
  home: [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]          # rad, one per joint, root to tip
  # optional: velocity/acceleration/jerk limits overriding the URDF's, continuous joints, spheres
tray:
  xyz: [0.0, 0.0, 0.05]   # tray centre in tip_link
  level_at_home: true     # derive the tray's orientation so that it is level at home (or give rpy)
  size: [0.28, 0.22, 0.008]
  mass: 0.25
"""


def test_a_user_file_as_the_issue_writes_it(tmp_path: Path) -> None:
    """A robot that is not shipped: a URDF and the YAML of issue 28, word for word (7-DOF)."""
    (tmp_path / "gen3.urdf").write_text((ROBOTS_DIR / "gen3" / "GEN3_URDF_V12.urdf").read_text())
    (tmp_path / "robot.yaml").write_text(ISSUE_EXAMPLE)
    with pytest.warns(UserWarning, match="mesh file"):
        desc = load_robot_description(tmp_path / "robot.yaml")
    assert (desc.name, desc.n_arm, desc.base_kind) == ("jackal-gen3", 7, "diff_drive")
    base = desc.spec.base  # the kind's defaults: the Jackal's body and planning limits
    assert (base.footprint, base.height) == ((0.508, 0.430), 0.290)
    assert desc.base_limits.speed.linear == 1.9
    assert len(desc.base_spheres) == 2
    T = desc.home_tray_pose()
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-12)


def test_a_user_omni_file_with_defaults(tmp_path: Path) -> None:
    text = ISSUE_EXAMPLE.replace("kind: diff_drive", "kind: omni").replace(
        "urdf: gen3.urdf", f"urdf: {ROBOTS_DIR / 'ur5e' / 'ur5e.urdf'}").replace(
        "tip_link: EndEffector_Link", "tip_link: tool0").replace(
        "home: [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]", "home: [0.0, -1.6, 1.9, -0.3, 1.57, 0]")
    (tmp_path / "robot.yaml").write_text(text)
    with pytest.warns(UserWarning, match="mesh file"):
        desc = load_robot_description(tmp_path / "robot.yaml")
    assert desc.base_kind == "omni" and desc.n_arm == 6
    assert desc.spec.base.footprint == (0.960, 0.793)
    assert desc.base_limits.speed.linear == 1.0 and desc.spec.bridge is None
    # the UR's +-2 pi joints are revolute, with the URDF's limits and velocity (pi rad/s)
    assert desc.continuous_joints == ()
    assert desc.upper[2] == pytest.approx(math.pi) and desc.velocity_limits == pytest.approx(
        [math.pi] * 6)


def test_the_whole_robot_urdf_carries_the_files_limits(tmp_path: Path) -> None:
    """A joint the file declares continuous is one in the model's URDF, an overridden velocity
    limit is the file's, and the model's kinematics stay the description's."""
    import xml.etree.ElementTree as ET

    from sloshless.controller.kinematics import RobotModel

    path = _write(tmp_path, {"arm.continuous": ["j2n6s300_joint_2"],
                             "arm.limits.joints": {"j2n6s300_joint_1": {"velocity": 0.5}}})
    desc = load_robot_description(path)
    model = RobotModel(desc)
    joints = {j.get("name"): j for j in ET.fromstring(model.urdf).findall("joint")}
    assert joints["j2n6s300_joint_2"].get("type") == "continuous"
    assert "lower" not in joints["j2n6s300_joint_2"].find("limit").attrib
    assert float(joints["j2n6s300_joint_1"].find("limit").get("velocity")) == 0.5
    assert model.continuous_joints == desc.continuous_joints
    q = desc.home + 0.2
    assert np.allclose(model.link_poses([0.0, 0.0, 0.0], q)["tray"], desc.fk(q), atol=1e-12)
