"""A fast linear stand-in for the water's pendulum along a candidate timing (the retimer's inner
loop; check-trajectory's verdict stays the judge).

Linearised about the calm state, the first slosh mode of a liquid is a damped oscillator per
horizontal axis of its container, driven by the specific force's tilt ``f_xy / f_z`` (the
surface's static tangent):

``theta'' + 2 zeta omega_n theta' + omega_n^2 theta = omega_n^2 atan(f_xy / f_z)``

with ``theta`` the surface's tilt (the rod's deviation from the container axis, rad, per axis),
so the rise at the wall is ``R tan |theta|`` and the margin ``1 - R tan |theta| / freeboard``
(check-trajectory's ``spill_margin``). Linear, it under-predicts large swings (the verdict on
the violent dash's own timing: margin -0.18, the surrogate's about 0.1): the retimer asks it for
a margin to spare. The drive is the specific force where the pendulum's bob hangs when calm
(the container's base point raised by the bob's rest height: the tray's angular acceleration and
centrifugal terms at the bob, as the full pendulum has them), from the path's affine fields
(:func:`controller.retime.constraints.point_force`) at the grid's ``s'`` and ``s''``, linearly
interpolated in time and held at rest for ``settle_s`` after the end; the oscillator is
discretised (Tustin) at ``rate_hz`` and run by ``scipy.signal.lfilter`` (C speed: a few hundred
microseconds per liquid for seconds of motion). The Coriolis term and the large-swing
nonlinearity are left out: they are the verdict's business.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from sloshless.controller.payload import Payload
from sloshless.controller.retime.constraints import Affine, PathMotion, point_force
from sloshless.controller.slosh import SloshParams


@dataclass(frozen=True)
class _Liquid:
    name: str
    f: list[Affine]
    b: np.ndarray
    a: np.ndarray
    rise_per_tan: float  # R / freeboard
    period_s: float
    zi: np.ndarray  # lfilter's state after a unit input forever (unit DC gain): times the level


@dataclass(frozen=True)
class SurrogateVerdict:
    """Attributes:
    margins: each liquid's least margin (``1 - rise / freeboard``), payload order.
    first_below_s: each liquid's first time its margin fell below the target (None: never), s.
    """

    margins: list[float]
    first_below_s: list[float | None]


class WaterSurrogate:
    """The linear water of every liquid of ``payload`` along the path of ``motion``."""

    def __init__(self, motion: PathMotion, payload: Payload, rate_hz: float = 250.0,
                 settle_s: float = 2.0) -> None:
        self.dt = 1.0 / rate_hz
        self.settle_s = settle_s
        self.liquids: list[_Liquid] = []
        for lq in payload.liquids():
            par = SloshParams.from_cup(lq.cup)
            w, z = par.omega_n, par.damping_ratio
            b, a = _tustin(w, z, self.dt)
            bob = np.asarray(lq.base, float) + np.array([0.0, 0.0, par.bob_rest_height])
            self.liquids.append(_Liquid(lq.name, point_force(motion, bob), b, a,
                                        lq.cup.radius / lq.cup.freeboard, par.period_s,
                                        lfilter_zi(b, a)))

    def evaluate(self, times: np.ndarray, sd: np.ndarray, sdd_knot: np.ndarray,
                 targets: list[float] | float = 0.0) -> SurrogateVerdict:
        """The margins along the timing ``times`` (s) with ``s'`` = ``sd`` and ``s''`` =
        ``sdd_knot`` at the grid points; ``first_below_s`` against ``targets`` (one per
        liquid, or one for all)."""
        if np.ndim(targets) == 0:
            targets = [float(targets)] * len(self.liquids)
        x = sd * sd
        t = np.arange(times[0], times[-1] + self.settle_s, self.dt)
        margins, first = [], []
        for lq, target in zip(self.liquids, targets, strict=True):
            fx, fy, fz = (f.at(sdd_knot, x) for f in lq.f)
            # at rest after the end: the static force (u = x = 0)
            fz_t = np.interp(t, times, fz, right=lq.f[2].c[-1])
            tx = np.arctan(np.interp(t, times, fx, right=lq.f[0].c[-1]) / fz_t)
            ty = np.arctan(np.interp(t, times, fy, right=lq.f[1].c[-1]) / fz_t)
            # calm before the first point, at rest there (u = x = 0: the static force)
            c = [f.c[0] for f in lq.f]
            zi = (lq.zi * np.arctan(c[0] / c[2]), lq.zi * np.arctan(c[1] / c[2]))
            thx = lfilter(lq.b, lq.a, tx, zi=zi[0])[0]
            thy = lfilter(lq.b, lq.a, ty, zi=zi[1])[0]
            tilt = np.minimum(np.hypot(thx, thy), 1.5)
            margin = 1.0 - lq.rise_per_tan * np.tan(tilt)
            margins.append(float(margin.min()))
            below = np.flatnonzero(margin < target)
            first.append(float(t[below[0]]) if below.size else None)
        return SurrogateVerdict(margins=margins, first_below_s=first)


def _tustin(w: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of ``w^2 / (s^2 + 2 zeta w s + w^2)`` discretised by the bilinear transform
    (``s = (2 / dt) (1 - 1/z) / (1 + 1/z)``) at step ``dt`` (s); what
    ``scipy.signal.cont2discrete(..., method="bilinear")`` gives, without its state-space round
    trip (a millisecond per liquid)."""
    k = 2.0 / dt
    a = np.array([k * k + 2 * zeta * w * k + w * w, 2 * (w * w - k * k),
                  k * k - 2 * zeta * w * k + w * w])
    b = w * w * np.array([1.0, 2.0, 1.0])
    return b / a[0], a / a[0]


