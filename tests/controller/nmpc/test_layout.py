"""The NMPC's generated layout (controller.nmpc.layout)."""

from __future__ import annotations

import ast
import pathlib

from sloshless.controller.nmpc import layout as lay
from sloshless.controller.payload import Payload

NMPC = pathlib.Path(lay.__file__).parent


def test_default_parameter_layout_is_contiguous_and_named():
    P = lay.PARAMS
    parts = []
    for name in ("ref", "yaw", "base", "qnom", "w_pos", "w_tilt", "w_yaw", "w_base", "w_posture",
                 "w_vel", "w_acc", "w_jerk", "w_slosh", "rho", "l2", "mu", "friction",
                 "obstacles", "dt", "nu_ref", "rho_obstacle"):
        v = getattr(P, name)
        parts.append((v, v + 1) if isinstance(v, int) else (v.start, v.stop))
    assert parts[0][0] == 0 and parts[-1][1] == P.np
    assert all(a[1] == b[0] for a, b in zip(parts, parts[1:], strict=False))
    assert P.obstacles.stop - P.obstacles.start == lay.OBSTACLE_STRIDE * P.n_obstacles


def test_layouts_follow_the_sizes_they_depend_on():
    s = lay.StateLayout(2, n_arm=7)
    assert (s.arm, s.nu, s.acc) == (slice(3, 10), slice(10, 19), slice(19, 28))
    assert s.nx == 28 + 8 and s.slosh(1) == slice(32, 36)
    p = lay.ParamLayout.for_state(s, n_objects=3, n_obstacles=1)
    assert p.qnom == slice(9, 16) and p.np == lay.PARAMS.np + 5 - 5 - 18
    assert lay.InputLayout(9).slack == slice(9, 13)


def test_nmpc_layout_of_a_robot_and_payload(robot, cup):
    L = lay.NmpcLayout.build(robot, Payload.from_cup(cup))
    assert L.state.n_arm == 6 and L.state.nx == 29 and L.inputs.nu == 12
    # 3 contact, 1 water, 7 arm, 4 obstacle, 1 the arm's clearance from the cup
    assert L.params == lay.PARAMS and L.rows.ng == 16
    assert L.horizon(5).n_w == 6 * 29 + 5 * 12


def test_no_import_cycle_in_nmpc():
    graph = {}
    for f in NMPC.glob("*.py"):
        mods = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                if node.module.startswith("sloshless.controller.nmpc."):
                    mods.add(node.module.rsplit(".", 1)[1])
                elif node.module == "sloshless.controller.nmpc":
                    mods.update(a.name for a in node.names)
        graph[f.stem] = {m for m in mods if (NMPC / f"{m}.py").exists()}
    done = set()

    def visit(n, path):
        assert n not in path, f"import cycle: {' -> '.join([*path, n])}"
        if n in done:
            return
        for m in graph.get(n, ()):
            visit(m, [*path, n])
        done.add(n)

    for n in graph:
        visit(n, [])
