"""Collision spheres generated from a URDF: every point of each collision shape (cylinder, box,
sphere, capsule, mesh by its bounding box) is inside a sphere of its link; links whose meshes are
missing are covered along their frames; the base's body is covered."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from sloshless.controller.collision_spheres import body_spheres, resolve_mesh
from sloshless.controller.robot_description import (
    ROBOTS_DIR,
    RobotFileWarning,
    default_robot_description,
    load_robot_description,
)
from sloshless.controller.urdf_chain import rpy_matrix

SHAPES_URDF = """<robot name="shapes">
  <link name="root"><collision><origin xyz="0 0 0.1" rpy="0.3 0 0"/>
    <geometry><cylinder radius="0.05" length="0.3"/></geometry></collision></link>
  <link name="box_link"><collision><origin xyz="0.1 0 0" rpy="0 0.4 0.2"/>
    <geometry><box size="0.4 0.1 0.06"/></geometry></collision></link>
  <link name="cap_link"><collision><origin xyz="0 0.05 0"/>
    <geometry><capsule radius="0.03" length="0.25"/></geometry></collision></link>
  <link name="mesh_link"><collision><origin xyz="0 0 0.02" rpy="0 0 0.5"/>
    <geometry><mesh filename="package://testpkg/meshes/part.stl" scale="0.5 1 2"/></geometry>
    </collision></link>
  <link name="ball_link"><collision><origin xyz="0.01 0.02 0.03"/>
    <geometry><sphere radius="0.04"/></geometry></collision></link>
  <link name="lost_link"><collision>
    <geometry><mesh filename="package://testpkg/meshes/gone.stl"/></geometry></collision></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="root"/><child link="box_link"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="box_link"/><child link="cap_link"/>
    <origin xyz="0.3 0 0"/><axis xyz="1 0 0"/><limit velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="cap_link"/><child link="mesh_link"/>
    <origin xyz="0 0 0.25"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="mesh_link"/><child link="ball_link"/>
    <origin xyz="0 0.2 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="1"/></joint>
  <joint name="j5" type="revolute"><parent link="ball_link"/><child link="lost_link"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="1"/></joint>
  <joint name="j6" type="fixed"><parent link="lost_link"/><child link="tip"/>
    <origin xyz="0 0 0.22"/></joint>
</robot>
"""

ROBOT_YAML = """name: shapes
base: {kind: fixed}
arm:
  urdf: urdf/shapes.urdf
  root_link: root
  tip_link: tip
  mount: {xyz: [0, 0, 0]}
  home: [0, 0, 0, 0, 0]
  sphere_radius: 0.05
tray: {xyz: [0, 0, 0.05], level_at_home: true, size: [0.2, 0.2, 0.01], mass: 0.2}
"""


def _in_cylinder(rng, radius, length, n):
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * math.pi, n)
    return np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(-length / 2, length / 2, n)]


def _in_ball(rng, radius, n):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * radius * np.cbrt(rng.uniform(0, 1, (n, 1)))


def _in_box(rng, size, n):
    return rng.uniform(-0.5, 0.5, (n, 3)) * np.asarray(size)


def _uncovered(points, spheres) -> float:
    """The largest distance (m) by which a point lies outside every sphere (<= 0: covered)."""
    centres = np.array([s.offset for s in spheres])
    radii = np.array([s.radius for s in spheres])
    gaps = np.linalg.norm(points[:, None, :] - centres[None], axis=2) - radii[None]
    return float(gaps.min(axis=1).max())


def _placed(points, xyz, rpy=(0, 0, 0)):
    return points @ rpy_matrix(rpy).T + np.asarray(xyz)


@pytest.fixture
def shapes(tmp_path: Path):
    pkg = tmp_path / "testpkg"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    part = trimesh.creation.box(extents=(0.1, 0.2, 0.05))
    part.apply_translation((0.02, -0.01, 0.03))
    part.export(pkg / "meshes" / "part.stl")
    (pkg / "urdf" / "shapes.urdf").write_text(SHAPES_URDF)
    (pkg / "robot.yaml").write_text(ROBOT_YAML)
    with pytest.warns(RobotFileWarning, match=r"1 mesh file\(s\) not found or not readable "
                      r"\(first: package://testpkg/meshes/gone.stl\); links lost_link covered"):
        return load_robot_description(pkg / "robot.yaml")


def test_every_collision_shape_is_covered(shapes) -> None:
    rng = np.random.default_rng(11)
    by_link = {}
    for s in shapes.arm_spheres.spheres:
        by_link.setdefault(s.frame, []).append(s)
    n = 4000
    cases = {
        "root": _placed(_in_cylinder(rng, 0.05, 0.3, n), (0, 0, 0.1), (0.3, 0, 0)),
        "box_link": _placed(_in_box(rng, (0.4, 0.1, 0.06), n), (0.1, 0, 0), (0, 0.4, 0.2)),
        "cap_link": _placed(np.r_[_in_cylinder(rng, 0.03, 0.25, n),
                                  _in_ball(rng, 0.03, n) + (0, 0, 0.125),
                                  _in_ball(rng, 0.03, n) - (0, 0, 0.125)], (0, 0.05, 0)),
        "mesh_link": _placed((_in_box(rng, (0.1, 0.2, 0.05), n) + (0.02, -0.01, 0.03))
                             * (0.5, 1, 2), (0, 0, 0.02), (0, 0, 0.5)),
        "ball_link": _in_ball(rng, 0.04, n) + (0.01, 0.02, 0.03),
    }
    for link, points in cases.items():
        assert _uncovered(points, by_link[link]) <= 1e-12, link
    assert shapes.arm_spheres.from_geometry == ("root", "box_link", "cap_link", "mesh_link",
                                                "ball_link")
    # The box is cut along its longest side: 0.4 / 0.1 -> 4 pieces.
    assert len(by_link["box_link"]) == 4
    # The missing mesh: spheres of sphere_radius from lost_link's origin to the tip's, 0.05 apart.
    lost = by_link["lost_link"]
    assert {s.radius for s in lost} == {0.05}
    assert [s.offset[2] for s in lost] == pytest.approx(np.linspace(0, 0.22, 6))
    assert "tip" not in by_link  # a bare frame


def test_links_with_missing_meshes_are_covered_along_their_frames() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        gen3 = load_robot_description(ROBOTS_DIR / "jackal-gen3.yaml")
    r = gen3.spec.arm.sphere_radius
    rng = np.random.default_rng(3)
    lo = np.where(np.isfinite(gen3.lower), gen3.lower, -math.pi)
    hi = np.where(np.isfinite(gen3.upper), gen3.upper, math.pi)
    arm = gen3.arm_spheres.spheres  # its root link is called base_link too
    for q in rng.uniform(lo, hi, (10, gen3.n_arm)):
        poses = gen3.link_poses(q)
        centres = gen3.sphere_centres(q)[len(gen3.base_spheres):]
        for a, b in zip(gen3.links[:-1], gen3.links[1:], strict=True):
            t = np.linspace(0, 1, 50)[:, None]
            points = poses[a][:3, 3] * (1 - t) + poses[b][:3, 3] * t
            gaps = np.linalg.norm(points[:, None] - centres[None], axis=2) - np.array(
                [s.radius for s in arm])[None]
            # every point of the link's segment at least 0.4 r inside a sphere
            assert gaps.min(axis=1).max() <= -0.4 * r, (a, b)


def _generated_j2n6s300(tmp_path):
    """The default robot with the spheres generated from its URDF (its file without the
    ``arm.spheres`` it lists)."""
    import yaml

    from sloshless.controller.robot_description import DEFAULT_ROBOT_FILE, load_robot_description

    spec = yaml.safe_load(DEFAULT_ROBOT_FILE.read_text())
    del spec["arm"]["spheres"]
    spec["arm"]["urdf"] = str(DEFAULT_ROBOT_FILE.parent / spec["arm"]["urdf"])
    path = tmp_path / "generated.yaml"
    path.write_text(yaml.safe_dump(spec))
    return load_robot_description(path)


def test_the_default_robot_uses_the_spheres_its_file_lists() -> None:
    """The Jaco2's three spheres tuned with its NMPC, named as the clearances name them, at
    their links; what its URDF's geometry covers stays the URDF's."""
    desc = default_robot_description()
    assert [(s.name, s.frame, s.radius) for s in desc.arm_spheres.spheres] == [
        ("upper_arm", "j2n6s300_link_2", 0.09), ("elbow", "j2n6s300_link_3", 0.08),
        ("wrist", "j2n6s300_link_5", 0.08)]
    # upper_arm midway between shoulder and elbow at home
    poses = desc.link_poses(desc.home)
    mid = 0.5 * (poses["j2n6s300_link_2"][:3, 3] + poses["j2n6s300_link_3"][:3, 3])
    np.testing.assert_allclose(desc.sphere_centres(desc.home)[len(desc.base_spheres)], mid,
                               atol=1e-12)
    assert desc.arm_spheres.from_geometry == desc.links[:-1]


def test_the_j2n6s300_spheres_cover_its_collision_cylinders(tmp_path) -> None:
    desc = _generated_j2n6s300(tmp_path)
    assert desc.arm_spheres.from_geometry == desc.links[:-1]  # the end effector is a bare frame
    assert desc.arm_spheres.missing_meshes == ()
    import xml.etree.ElementTree as ET

    root = ET.fromstring(desc.urdf)
    rng = np.random.default_rng(5)
    for link in root.findall("link"):
        collision = link.find("collision")
        if collision is None:
            continue
        cyl = collision.find("geometry/cylinder")
        origin = collision.find("origin")
        points = _placed(_in_cylinder(rng, float(cyl.get("radius")), float(cyl.get("length")),
                                      3000),
                         [float(v) for v in origin.get("xyz").split()],
                         [float(v) for v in origin.get("rpy").split()])
        mine = [s for s in desc.arm_spheres.spheres if s.frame == link.get("name")]
        assert _uncovered(points, mine) <= 1e-12, link.get("name")


def test_the_base_body_is_covered() -> None:
    desc = default_robot_description()
    rng = np.random.default_rng(2)
    base = desc.spec.base
    size = (*base.footprint, base.height - base.ground_clearance)
    points = _in_box(rng, size, 5000) + (0, 0, (base.height + base.ground_clearance) / 2)
    assert _uncovered(points, desc.base_spheres) <= 1e-12
    # today's hand-written chassis spheres: two of radius sqrt((L/4)^2 + (W/2)^2 + (H/2)^2)
    assert [s.radius for s in desc.base_spheres] == pytest.approx(
        [math.sqrt(0.127**2 + 0.215**2 + 0.125**2)] * 2)
    assert body_spheres((0.2, 0.2), 0.3, 0.1)[0].offset == pytest.approx((0, 0, 0.2))


def test_mesh_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "a" / "pkg" / "m").mkdir(parents=True)
    mesh = tmp_path / "a" / "pkg" / "m" / "x.stl"
    mesh.write_text("solid x\nendsolid x\n")
    urdf_dir = tmp_path / "a" / "pkg" / "urdf"
    urdf_dir.mkdir()
    assert resolve_mesh("package://pkg/m/x.stl", urdf_dir) == mesh
    assert resolve_mesh("file://../m/x.stl", urdf_dir) == urdf_dir / "../m/x.stl"
    assert resolve_mesh(f"file://{mesh}", tmp_path) == mesh
    assert resolve_mesh("../m/x.stl", urdf_dir) == urdf_dir / "../m/x.stl"
    assert resolve_mesh("package://other/m/x.stl", urdf_dir) is None
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "a"))
    assert resolve_mesh("package://pkg/m/x.stl", tmp_path) == mesh
