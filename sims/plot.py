"""A figure of one run: tray path (top view), speed, slosh angle and spill margin over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sloshless.sims.runner import RunResult, RunTrace


def plot_run(trace: RunTrace, result: RunResult, path: str | Path) -> Path:
    """Write a PNG of the run to ``path`` (matplotlib, Agg backend); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(trace.t)
    p_tray = np.asarray(trace.p_tray).reshape(-1, 3)
    p_base = np.asarray(trace.p_base).reshape(-1, 2)
    goals = np.asarray(trace.goals, dtype=float).reshape(-1, 3)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    spilled = "SPILLED" if result.spilled else "no spill"
    fig.suptitle(f"{result.scenario} - {result.controller}: "
                 f"{'all goals reached' if result.all_reached else 'goals missed'}, {spilled}, "
                 f"min spill margin {result.min_spill_margin:.2f}")

    ax = axes[0, 0]
    ax.plot(p_base[:, 0], p_base[:, 1], color="0.6", lw=1, label="base_link")
    ax.plot(p_tray[:, 0], p_tray[:, 1], color="C0", lw=2, label="tray")
    ax.plot(p_tray[:1, 0], p_tray[:1, 1], "o", color="C0", label="start")
    for i, g in enumerate(goals):
        ok = i < len(result.goals) and result.goals[i].reached
        ax.plot(g[0], g[1], "*", ms=14, color="C2" if ok else "C3")
        ax.annotate(f"goal {i} (z {g[2]:.2f} m)", g[:2], textcoords="offset points",
                    xytext=(6, 6))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("top view (world)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    def time_axes(ax, y, label, title, color):
        ax.plot(t, y, color=color)
        for tr in trace.reached_t:
            ax.axvline(tr, color="C2", ls=":", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(alpha=0.3)

    time_axes(axes[0, 1], trace.tray_speed, "m/s", "tray speed", "C0")
    time_axes(axes[1, 0], trace.slosh_deg, "deg", "slosh angle", "C1")
    ax = axes[1, 1]
    time_axes(ax, trace.spill_margin, "1 - rise / freeboard", "spill margin", "C4")
    ax.axhline(0.0, color="C3", lw=1)
    lowest = float(np.nanmin(np.clip(trace.spill_margin, -2.0, 1.0))) if trace.t else 0.0
    ax.set_ylim(min(-0.05, lowest - 0.05), 1.05)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
