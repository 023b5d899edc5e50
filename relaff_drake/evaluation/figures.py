"""Figures of the evaluation: the paper's Figure 13 (criteria by goal and number of objects) and
goal success under faults beside the clean run. PNG through matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402

PANELS = (("goal_success", "Goal success (%)", 100.0), ("motor_success", "Motor skills success (%)", 100.0),
          ("perception_success", "Perceptual skills success (%)", 100.0),
          ("actions", "Average # of actions", 1.0))


def goal_success(summary: dict, counts: list[int]) -> list[float | None]:
    """A summary's goal success (fraction; None where it has no episodes) for each number of
    objects in ``counts``, then over all goals."""
    return ([summary["by_objects"].get(str(n), {}).get("goal_success", {}).get("mean") for n in counts]
            + [summary["all_goals"]["goal_success"]["mean"]])


def _grouped_bars(ax, groups: list[str], series: dict[str, list[float | None]], ylim=None, fmt="%.0f"):
    width = 0.8 / max(1, len(series))
    x = np.arange(len(groups))
    for k, (label, values) in enumerate(series.items()):
        heights = [np.nan if v is None else v for v in values]
        bars = ax.bar(x + (k - (len(series) - 1) / 2) * width, heights, width, label=label)
        ax.bar_label(bars, labels=["" if v is None else fmt % v for v in values], fontsize=7, padding=1)
        for b, v in zip(bars, values):
            if v is None:  # no data: say so instead of drawing nothing
                ax.text(b.get_x() + b.get_width() / 2, 0, "n/a", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, groups)
    if ylim:
        ax.set_ylim(*ylim)
    ax.grid(axis="y", alpha=0.3)


def figure13(summary: dict, path: str | Path, title: str = "") -> Path:
    """Four panels (goal, motor, perceptual success; average actions), bars by goal, one colour per
    number of objects, as the paper's Figure 13."""
    cells = summary["cells"]
    goals = sorted({c["goal"] for c in cells})
    counts = sorted({c["objects"] for c in cells})
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for ax, (key, label, scale) in zip(axes.flat, PANELS):
        series = {}
        for n in counts:
            by_goal = {c["goal"]: c[key] for c in cells if c["objects"] == n}
            series[f"{n} objects"] = [None if by_goal.get(g) is None else by_goal[g] * scale for g in goals]
        top = 110 if scale == 100.0 else max([v for s in series.values() for v in s if v is not None] + [1]) * 1.15
        _grouped_bars(ax, [f"Goal {g}" for g in goals], series, (0, top), "%.0f" if scale == 100.0 else "%.1f")
        ax.set_ylabel(label)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(counts), fontsize=9)
    fig.suptitle(title or f"Performance over goals by number of objects ({summary['episodes']} episodes)")
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def faults_figure(rows: list[tuple[str, dict]], path: str | Path) -> Path:
    """Goal success by number of objects and overall, one bar group per run (clean and faults)."""
    counts = sorted({int(n) for _, s in rows for n in s["by_objects"]})
    groups = [f"{n} objects" for n in counts] + ["All goals"]
    series = {}
    for label, s in rows:
        series[label] = [None if v is None else 100 * v for v in goal_success(s, counts)]
    fig, ax = plt.subplots(figsize=(11, 4.5), constrained_layout=True)
    _grouped_bars(ax, groups, series, (0, 110))
    ax.set_ylabel("Goal success (%)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Goal success, clean and under faults")
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# the x axis of each fault's panel in fault_sizes_figure
FAULT_AXES = {"perception-noise": "perception noise sigma (cm)", "friction": "friction range ±R",
              "missed-detection": "missed-detection probability", "action-noise": "stroke noise sigma (cm)"}


def fault_sizes_figure(series: dict[str, list[tuple[float, dict]]], path: str | Path) -> Path:
    """Goal success against a fault's size, one panel per fault: a line per number of objects and
    one for all goals. series: fault key -> [(size, summary)], size 0 being the clean run."""
    fig, axes = plt.subplots(1, len(series), figsize=(3.6 * len(series) + 1, 3.8), squeeze=False,
                             constrained_layout=True)
    for ax, (key, points) in zip(axes[0], series.items()):
        points = sorted(points, key=lambda p: p[0])
        sizes = [p[0] for p in points]
        counts = sorted({int(n) for _, s in points for n in s["by_objects"]})
        rows = np.array([[np.nan if v is None else 100 * v for v in goal_success(s, counts)] for _, s in points])
        for j, n in enumerate(counts):
            ax.plot(sizes, rows[:, j], "o-", label=f"{n} objects", alpha=0.8)
        ax.plot(sizes, rows[:, -1], "ks-", lw=2, label="all goals")
        ax.set_xlabel(FAULT_AXES.get(key.split(" (")[0], key))
        ax.set_ylim(0, 105)
        ax.set_xticks(sizes)
        ax.grid(alpha=0.3)
        ax.set_title(key)
    axes[0][0].set_ylabel("Goal success (%)")
    axes[0][-1].legend(fontsize=8, loc="lower left")
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
