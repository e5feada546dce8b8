"""Layouts generated from the payload: state entries and constraint rows per object and liquid,
the stacked contact's own rows, each container driven at its own base, the safe stop's budget
over every contact."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sloshless.controller import nonprehensile
from sloshless.controller.cup import GRAVITY
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import (
    N_SLACK,
    ConstraintLayout,
    PathConstraints,
    state_bounds,
)
from sloshless.controller.nmpc.dynamics import (
    ARM,
    NUV,
    POSE,
    ModelLayout,
    PredictionModel,
    initial_state,
)
from sloshless.controller.nmpc.safe_stop import SafeStop
from sloshless.controller.payload import Payload
from tests.controller.waiter import WAITER


@pytest.fixture(scope="module")
def waiter():
    return Payload.model_validate(WAITER)


@pytest.fixture(scope="module")
def waiter_model(robot, waiter):
    return PredictionModel(robot, waiter, substeps=4)


def _rows(pc, f, w=(0, 0, 0), a=(0, 0, 0), scale=1.0, x=None):
    """The constraint rows at a given tray drive (no slack), numerically."""
    if x is None:
        x = initial_state(np.zeros(3), np.zeros(6), n_liquids=pc.model_layout.n_liquids)
    motion = (ca.DM([0.5, 0.0, 0.8]), ca.DM.eye(3), ca.DM(f), ca.DM(w), ca.DM(a))
    g = pc.expression(ca.DM(x), ca.DM.zeros(N_SLACK), motion, scale)
    return np.asarray(ca.evalf(g)).ravel()


def test_one_cup_keeps_the_old_layout(robot, cup):
    layout = ConstraintLayout.from_payload(Payload.from_cup(cup))
    (c,) = layout.contacts
    assert (c.normal, c.slip, c.tips, layout.water) == (0, 1, slice(2, 3), (3,))
    assert (layout.ws_upper, layout.ws_lower, layout.manip, layout.obstacles) == (
        slice(4, 7), slice(7, 10), 10, slice(11, 15))
    assert (layout.payload, layout.ng) == (slice(15, 16), 16)  # the arm's clearance from it
    assert ModelLayout.from_payload(Payload.from_cup(cup)).nx == 29


def test_one_cup_rows_are_the_old_contact_rows(robot, cup):
    """Without rotation the rows equal the old ones: contact_margins of the centred cup."""
    cfg = NmpcConfig()
    pc = PathConstraints(robot, cup, cfg)
    m = cfg.margins
    keep = 1 - m.tip_margin
    for f in ([1.5, -0.7, 9.3], [0.0, 0.0, GRAVITY], [-3.0, 2.0, 10.5]):
        g = _rows(pc, f)
        old = nonprehensile.contact_margins(np.asarray(f), cup, mu_margin=m.friction_margin,
                                            com_height=cup.com_height / keep, smooth=True)
        assert g[0] == pytest.approx(old.normal)
        assert g[1] == pytest.approx(old.slip / (cup.friction * GRAVITY) ** 2)
        assert g[2] == pytest.approx(old.tip / (cup.radius * GRAVITY) ** 2)
    # at rest, normalised to about one: slip (1 - friction_margin)^2, tip 1
    assert _rows(pc, [0, 0, GRAVITY])[1:3] == pytest.approx([(1 - m.friction_margin) ** 2, 1.0])


def test_waiter_layout_has_every_object_liquid_and_contact(robot, waiter, waiter_model):
    assert waiter_model.nx == 25 + 4 * 2
    pc = PathConstraints(robot, waiter, NmpcConfig())
    L = pc.layout
    assert [c.name for c in L.contacts] == ["left", "bottle", "saucer", "espresso"]
    assert L.contact("espresso").support == "saucer"
    assert pc.ng == 4 * 3 + 2 + 7 + 4 + 4 == len(_rows(pc, [0, 0, GRAVITY]))
    lo, hi = pc.bounds()
    assert lo.shape == hi.shape == (pc.ng,)
    xlo, xhi = state_bounds(NmpcConfig(), waiter_model.layout)
    assert xlo.shape == (33,) and np.all(xhi[[25, 26, 29, 30]] == 1.2)
    # a box has two tip rows (one per half extent)
    box = Payload.model_validate([{"name": "b", "shape": "box", "size": [0.1, 0.06, 0.1],
                                   "mass": 0.2, "friction": 0.4}])
    assert ConstraintLayout.from_payload(box).contacts[0].tips == slice(2, 4)


def test_stacked_contact_has_its_own_slip_row(robot, waiter):
    """0.28 g of level acceleration is more than the espresso's friction allows on the saucer
    (0.35 x 0.75 = 0.26) but within the saucer's on the tray (0.4 x 0.75 = 0.3)."""
    pc = PathConstraints(robot, waiter, NmpcConfig())
    L = pc.layout
    g = _rows(pc, [0.28 * GRAVITY, 0.0, GRAVITY])
    assert g[L.contact("espresso").slip] < 0
    assert g[L.contact("saucer").slip] > 0 and g[L.contact("left").slip] > 0
    # the friction scale (stage parameter) acts on that contact too
    g = _rows(pc, [0.28 * GRAVITY, 0.0, GRAVITY], scale=1.2)
    assert g[L.contact("espresso").slip] > 0


def test_slosh_bob_shifts_the_com_of_the_assembly_that_holds_it(robot, waiter):
    pc = PathConstraints(robot, waiter, NmpcConfig())
    L = pc.layout
    x = initial_state(np.zeros(3), np.zeros(6), slosh_state=np.zeros(8))
    x_tilted = x.copy()
    x_tilted[29] = -0.5  # the espresso's water swings towards -x, away from the acceleration
    f = [1.5, 0.0, GRAVITY]
    g0, g1 = _rows(pc, f, x=x), _rows(pc, f, x=x_tilted)
    for name in ("espresso", "saucer"):  # the espresso and the saucer carrying it tip sooner
        assert g1[L.contact(name).tips][0] < g0[L.contact(name).tips][0]
    for name in ("left", "bottle"):
        assert g1[L.contact(name).tips][0] == g0[L.contact(name).tips][0]
    assert g1[L.water[1]] != g0[L.water[1]] and g1[L.water[0]] == g0[L.water[0]]


def test_each_container_is_driven_at_its_own_base(robot, waiter, waiter_model, home_q):
    """A container off the tray origin feels the centripetal and tangential terms: its specific
    force equals R^T (p'' - g) of its base point by finite differences, not the origin's."""
    rng = np.random.default_rng(4)
    nu = np.r_[0.3, 1.2, rng.uniform(-0.6, 0.6, 6)]
    acc = np.r_[0.5, 2.0, rng.uniform(-1.5, 1.5, 6)]
    x0 = initial_state(np.array([0.3, -0.2, 0.7]), home_q, nu, acc, n_liquids=2)
    r_left = waiter.liquids()[0].base
    assert np.linalg.norm(r_left) > 0.1

    def base_point(t):
        q = home_q + nu[2:] * t + acc[2:] * t**2 / 2
        sol = solve_ivp(lambda s, y: [(nu[0] + acc[0] * s) * np.cos(y[2]),
                                      (nu[0] + acc[0] * s) * np.sin(y[2]), nu[1] + acc[1] * s],
                        (0, max(t, 1e-12)), x0[POSE], rtol=1e-12, atol=1e-12)
        p, R = robot.frame_pose(sol.y[:, -1] if t > 0 else x0[POSE], q)
        return p + R @ r_left, R

    h = 1e-3
    ps = [base_point(t)[0] for t in (0.0, h, 2 * h)]
    _, R = base_point(h)
    f_fd = R.T @ ((ps[2] - 2 * ps[1] + ps[0]) / h**2 + [0, 0, GRAVITY])
    q_h = home_q + nu[2:] * h + acc[2:] * h**2 / 2
    D = np.asarray(waiter_model.liquid_drives_function()(q_h, nu + acc * h, acc))
    assert np.allclose(D[0:3, 0], f_fd, atol=2e-3)
    f_origin = np.asarray(waiter_model.motion(q_h, nu + acc * h, acc)[2]).ravel()
    assert np.linalg.norm(f_origin - f_fd) > 0.05  # the origin's drive would be wrong here


def test_two_pendulums_each_with_its_own_water(waiter_model, home_q):
    """One step: both liquids' pendulums move, differently (own frequency, own drive)."""
    x = initial_state(np.zeros(3), home_q, nu=np.r_[0.5, 0.8, np.zeros(6)], n_liquids=2)
    u = np.r_[4.0, 3.0, np.zeros(6)]
    xn = np.asarray(waiter_model.step(x, u, 0.1)).ravel()
    a, b = xn[waiter_model.layout.slosh(0)], xn[waiter_model.layout.slosh(1)]
    assert np.abs(a).max() > 1e-3 and np.abs(b).max() > 1e-3
    assert np.abs(a - b).max() > 1e-4
    assert np.allclose(xn[NUV], x[NUV] + u * 0.1**2 / 2) and xn[ARM].shape == (6,)


def test_safe_stop_budget_is_the_least_over_every_contact(robot, cup, waiter):
    cfg = NmpcConfig()
    m = cfg.margins
    ss = SafeStop(robot, waiter, cfg)
    bottle = waiter.contacts()[waiter.index("bottle")]
    tip_bottle = (1 - m.tip_margin) * 0.035 / (bottle.com[2] - bottle.base[2])
    assert ss.limit_ratio == pytest.approx(min(tip_bottle, 0.26 * (1 - m.friction_margin)))
    assert ss.limit_ratio < SafeStop(robot, cup, cfg).limit_ratio
    one = SafeStop(robot, cup, cfg)
    assert one.limit_ratio == pytest.approx(min(cup.friction * (1 - m.friction_margin),
                                                (1 - m.tip_margin) * cup.radius / cup.com_height))


def test_a_payload_without_water_has_no_slosh_state_and_solves(robot, home_q):
    """A bottle and a box: 25 states, no water rows; the (uncompiled) RTI step solves."""
    from sloshless.controller.nmpc.costs import horizon_params
    from sloshless.controller.nmpc.solver import NU, RtiSolver

    dry = Payload.model_validate([
        {"name": "bottle", "radius": 0.035, "height": 0.255, "mass": 0.827, "friction": 0.26,
         "position": [-0.09, 0.0]},
        {"name": "box", "shape": "box", "size": [0.08, 0.06, 0.05], "mass": 0.3,
         "friction": 0.4, "position": [0.06, 0.0]},
    ])
    cfg = NmpcConfig(horizon_s=0.4, solver={"codegen": False, "hpipm_backend": "casadi"})
    model = PredictionModel(robot, dry)
    pc = PathConstraints(robot, dry, cfg)
    assert model.nx == 25 and pc.layout.water == () and pc.ng == 3 + 4 + 7 + 4 + 2
    solver = RtiSolver(model, pc, cfg)
    n = solver.N + 1
    x0 = initial_state(np.zeros(3), home_q, nu=np.r_[0.3, 0.0, np.zeros(6)], n_liquids=0)
    p_tray, _ = robot.frame_pose([0, 0, 0], home_q)
    P = horizon_params(cfg, np.tile(p_tray + [0.1, 0, 0], (n, 1)), np.zeros(n),
                       np.tile([0.1, 0.0, 0.0], (n, 1)), home_q, np.zeros(n),
                       frictions=[c.friction for c in dry.contacts()])
    w = solver.layout.join(np.tile(x0, (n, 1)), np.zeros((solver.N, NU)))
    w_new, st = solver.solve(w, x0, P)
    assert st.status in ("ok", "max_iter") and np.all(np.isfinite(w_new))


@pytest.mark.slow
def test_friction_is_a_parameter_not_compiled_in(robot):
    """Another friction (PUT /api/cup, a slippery tray) reuses the compiled stage function."""
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.nmpc.solver import build_stage_functions

    cfg = NmpcConfig(horizon_s=0.4)
    fns = []
    for mu in (0.5, 0.15):
        payload = Payload.from_cup(CupConfig(friction=mu))
        fns.append(build_stage_functions(PredictionModel(robot, payload),
                                         PathConstraints(robot, payload, cfg),
                                         cfg.control_period_s))
    assert fns[0].qp_stage.serialize() == fns[1].qp_stage.serialize()
