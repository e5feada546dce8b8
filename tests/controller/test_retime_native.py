"""controller.retime.native_topp: the C TOPP-RA gives toppra's timing on the retimer's rows, and
keeps every row on the interpolation scheme (toppra 0.6's Seidel wrapper breaks some rows of
s_{i+1} by up to ~1.3, the C one none)."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import default_model
from sloshless.controller.payload import as_payload
from sloshless.controller.retime import native_topp
from sloshless.controller.retime.constraints import U_BOUND, build_rows, path_motion
from sloshless.controller.retime.path import TrajectoryPath, grid
from sloshless.controller.retime.random_paths import random_trajectory
from sloshless.controller.retime.retimer import RetimeOptions, _solve, timing
from sloshless.controller.trajectory_check import parse_request

pytestmark = pytest.mark.skipif(not native_topp.available(), reason="no C compiler")


@pytest.mark.parametrize(("seed", "with_base", "gamma"), [(1, False, 1.0), (2, True, 0.5)])
def test_c_topp_ra_matches_toppra(monkeypatch, seed, with_base, gamma) -> None:
    robot = default_model()
    rng = np.random.default_rng(seed)
    req = parse_request(random_trajectory(rng, 60, 4, with_base, robot=robot))
    jt = req.joint_trajectory
    path = TrajectoryPath(jt)
    s = grid(path, 100)
    o = RetimeOptions()
    rows = build_rows(
        path_motion(robot, path, s), as_payload(CupConfig()), mu_margin=o.mu_margin,
        tip_keep=o.tip_keep, water_keep=o.water_keep, fz_min=o.fz_min,
        rate_limits=np.asarray(kin.VELOCITY_LIMITS), acc_limits=np.full(6, 10.0),
        base_limits=(1.5, 2.0, 20.0, 25.0), joint_names=list(jt.joint_names),
        base_cols=tuple(jt.base_column(c) for c in range(3)))
    g = np.full((s.size, rows.groups), gamma)
    a, b, c = rows.coefficients(g)
    sd_c, code = native_topp.solve_c(s, a, b, c, rows.x_max, U_BOUND)
    assert code == 0
    monkeypatch.setenv(native_topp.ENV_BACKEND, "toppra")
    sd_t = _solve(path, s, rows, g)
    t_c, t_t = timing(s, sd_c, 0.0)[0][-1], timing(s, sd_t, 0.0)[0][-1]
    assert t_c == pytest.approx(t_t, rel=0.015)
    # the C timing keeps every row (to the LPs' tolerance) at every grid point
    u = np.diff(sd_c**2) / (2 * np.diff(s))
    x = sd_c**2
    for uu, idx in ((u, slice(0, -1)), (u, slice(1, None))):
        viol = a[idx] * uu[:, None] + b[idx] * x[idx, None] + c[idx]
        assert viol.max() <= 1e-6 * (1 + np.abs(c).max())
    assert np.all(x <= rows.x_max * (1 + 1e-9))
