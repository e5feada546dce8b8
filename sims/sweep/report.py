"""What a sweep found: the summary JSON and the plots, from its rows.

Rates are fractions of the runs that finished (rows without ``error``); a run that *spilled*
lost water from any container, one that *fell* had an object fall over or off, one that
*slid* had an object slide more than :data:`SLIP_M` on its support, one that *reached* reached
every goal. ``by_factor`` bins each drawn factor into :data:`BINS` equal
intervals of its range (a ``choice`` factor: one bin per value) and gives each controller's rates
per bin; ``by_controller`` the rates of each controller over all runs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sloshless.sims.sweep.spec import SweepSpec

BINS = 4
SLIP_M = 0.005  # m: the fault bench's "safe" bound on a slide


def _rates(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    times = [r["reach_time_s"] for r in rows
             if r["reached"] and r["reach_time_s"] is not None and math.isfinite(r["reach_time_s"])]
    margins = [r["min_spill_margin"] for r in rows if math.isfinite(r["min_spill_margin"])]

    def rate(key: str) -> float | None:
        return round(sum(bool(r[key]) for r in rows) / n, 4) if n else None

    slid = sum(1 for r in rows if math.isfinite(r["max_cup_slip_m"])
               and r["max_cup_slip_m"] > SLIP_M)
    return {"n": n, "spill_rate": rate("spilled"), "fall_rate": rate("fell"),
            "slip_rate": round(slid / n, 4) if n else None, "reached_rate": rate("reached"),
            "reach_time_s_median": round(float(np.median(times)), 3) if times else None,
            "min_spill_margin_p10": round(float(np.percentile(margins, 10)), 4)
            if margins else None}


def _edges(spec: SweepSpec, factor: str) -> list[float]:
    dist = spec.factors[factor]
    if dist.choice is not None:
        return sorted(set(dist.choice))
    lo, hi = dist.bounds
    return [float(x) for x in np.linspace(lo, hi, BINS + 1)]


def _bin_of(spec: SweepSpec, factor: str, value: float) -> int:
    dist, edges = spec.factors[factor], _edges(spec, factor)
    if dist.choice is not None:
        return edges.index(value)
    i = int(np.searchsorted(edges, value, side="right")) - 1
    return min(max(i, 0), BINS - 1)


def summarize(spec: SweepSpec, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary: ``{"n", "spill_rate", "fall_rate", "reached_rate", "errors",
    "by_controller", "by_factor"}`` (module docstring)."""
    tags = [c.tag for c in spec.controllers]
    rows = [r for r in rows if r["controller"] in tags and r["sample"] < spec.samples]
    ok = [r for r in rows if not r["error"]]
    out: dict[str, Any] = {"name": spec.name, **_rates(ok),
                           "errors": len(rows) - len(ok),
                           "expected": spec.samples * len(spec.scenarios)
                           * len(spec.controllers)}
    out["by_controller"] = {t: _rates([r for r in ok if r["controller"] == t]) for t in tags}
    by_factor: dict[str, Any] = {}
    for f in spec.factors:
        edges = _edges(spec, f)
        choice = spec.factors[f].choice is not None
        nb = len(edges) if choice else BINS
        entry: dict[str, Any] = {
            "bins": [[e, e] for e in edges] if choice
            else [[round(edges[i], 6), round(edges[i + 1], 6)] for i in range(BINS)]}
        for t in tags:
            per = [[] for _ in range(nb)]
            for r in ok:
                if r["controller"] == t:
                    per[_bin_of(spec, f, r[f])].append(r)
            rates = [_rates(b) for b in per]
            entry[t] = {k: [x[k] for x in rates]
                        for k in ("n", "spill_rate", "fall_rate", "slip_rate", "reached_rate",
                                  "reach_time_s_median")}
        by_factor[f] = entry
    out["by_factor"] = by_factor
    return out


def plot(spec: SweepSpec, rows: list[dict[str, Any]], summary: dict[str, Any],
         out_dir: str | Path) -> list[Path]:
    """``spill_vs_factors.png`` (spill rate, solid, and slide rate, dashed, per bin of each
    factor, per controller) and ``reach_time_vs_latency.png`` (each run's time to reach its
    goals against its round-trip latency, per controller; only if latency is a factor).

    Raises:
        OSError: the folder cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sloshless.sims.sweep.spec import total_latency

    out_dir = Path(out_dir)
    rows = [r for r in rows if r["sample"] < spec.samples]
    paths: list[Path] = []
    factors = list(spec.factors)
    tags = [c.tag for c in spec.controllers]
    colors = {t: f"C{i}" for i, t in enumerate(tags)}
    if factors:
        cols = min(3, len(factors))
        nrows = math.ceil(len(factors) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.3 * nrows), squeeze=False)
        for ax, f in zip(axes.flat, factors, strict=False):
            entry = summary["by_factor"][f]
            scale = _scale(f)
            x = [0.5 * (a + b) * scale for a, b in entry["bins"]]
            for t in tags:
                sr = [np.nan if v is None else v for v in entry[t]["spill_rate"]]
                fr = [np.nan if v is None else v for v in entry[t]["slip_rate"]]
                ax.plot(x, sr, "o-", color=colors[t], label=f"{t} spilled")
                ax.plot(x, fr, "x--", color=colors[t], alpha=0.7,
                        label=f"{t} slid > {1e3 * SLIP_M:g} mm")
            ax.set_xlabel(_label(f))
            ax.set_ylabel("rate")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(factors):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7, loc="best")
        fig.suptitle(f"{spec.name}: spill / slide rate per factor bin "
                     f"({summary['n']} runs)", fontsize=10)
        fig.tight_layout()
        p = out_dir / "spill_vs_factors.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    lat_factors = {"latency_s", "state_latency_s", "command_latency_s"} & set(spec.factors)
    if lat_factors:
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        scenarios = sorted({r["scenario"] for r in rows})
        markers = dict(zip(scenarios, "o^sDv<>px*", strict=False))
        top = 1.05 * max([r["reach_time_s"] for r in rows if r["reach_time_s"] is not None
                          and math.isfinite(r["reach_time_s"])], default=1.0)
        for t in tags:
            for sc in scenarios:
                pts = [(1e3 * total_latency({k: r[k] for k in lat_factors | set(spec.fixed)
                                             if k in r}), r["reach_time_s"])
                       for r in rows if r["controller"] == t and r["scenario"] == sc
                       and not r["error"]]
                reached = [(a, b) for a, b in pts if b is not None and math.isfinite(b)]
                missed = [a for a, b in pts if b is None or not math.isfinite(b)]
                if reached:
                    ax.scatter(*zip(*reached, strict=True), s=14, color=colors[t],
                               marker=markers[sc], label=f"{t}, {sc}")
                if missed:
                    ax.scatter(missed, [top] * len(missed), marker="x", s=18, color=colors[t],
                               alpha=0.7, label=f"{t}, {sc}: not reached")
        ax.set_xlabel("round-trip latency, ms")
        ax.set_ylabel("time to reach the goal(s), s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"{spec.name}: reach time vs latency", fontsize=10)
        fig.tight_layout()
        p = out_dir / "reach_time_vs_latency.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


_LABELS = {
    "latency_s": "round-trip latency, ms", "friction_scale": "true friction / model friction",
    "fill_offset_m": "true fill - model fill, mm", "mass_scale": "true mass / model mass",
    "damping_scale": "true damping / model damping", "offset_x_m": "object x offset, mm",
    "offset_y_m": "object y offset, mm",
}
_UNITS = {"s": "ms", "m": "mm", "rad": "mrad"}  # plotted in thousandths


def _scale(factor: str) -> float:
    """Plot factor: seconds, metres and radians in thousandths."""
    return 1e3 if factor.rsplit("_", 1)[-1] in _UNITS else 1.0


def _label(factor: str) -> str:
    if factor in _LABELS:
        return _LABELS[factor]
    stem, _, unit = factor.rpartition("_")
    return f"{stem}, {_UNITS.get(unit, unit)}" if stem else factor
