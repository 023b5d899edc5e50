"""Summary statistics of an evaluation (results.json ``summary``), computed as the paper's Table 8.

The paper's unit is the (goal, number of objects) cell of 10 configurations. A row "N objects"
gives the mean over the goals of the cell means and their standard deviation (sample, ddof=1, over
the goal means); "All goals" does the same over every cell. (Check: the paper's two-object goal
successes 80, 70, 80, 60 % give 72.5 (9.57), its Table 8 entry.) Rates are fractions in [0, 1].

An episode that raised or timed out is a goal failure with its actions counted as recorded; its
motor and perceptual criteria are unknown (None) and left out of those means.
"""

from __future__ import annotations

import statistics
from collections import defaultdict

CRITERIA = ("goal_success", "actions", "motor_success", "perception_success")


def _mean(values) -> float | None:
    values = [float(v) for v in values if v is not None]
    return statistics.fmean(values) if values else None


def _mean_std(values) -> dict:
    """{"mean", "std", "n"} over the non-None values; std (ddof=1) is None below two values."""
    values = [float(v) for v in values if v is not None]
    return {"mean": statistics.fmean(values) if values else None,
            "std": statistics.stdev(values) if len(values) >= 2 else None,
            "n": len(values)}


def cell_stats(records: list[dict]) -> dict:
    """The four criteria of one group of episodes (means over its episodes)."""
    return {
        "episodes": len(records),
        "goal_success": _mean(bool(r["success"]) for r in records),
        "actions": _mean(len(r["actions"]) for r in records),
        "motor_success": _mean(None if r.get("motor_ok") is None else bool(r["motor_ok"]) for r in records),
        "perception_success": _mean(None if r.get("perception_ok") is None else bool(r["perception_ok"])
                                    for r in records),
        "errors": sum(r.get("status") == "error" for r in records),
        "timeouts": sum(r.get("status") == "timeout" for r in records),
    }


def _over_cells(cells: list[dict]) -> dict:
    return {c: _mean_std(cell[c] for cell in cells) for c in CRITERIA}


def _steps(records: list[dict], key: str) -> dict:
    flags = [bool(v) for r in records for v in (r.get(key) or [])]
    return {"success": _mean(flags), "count": len(flags)}


def _seconds(values: list[float]) -> dict:
    if not values:
        return {"count": 0, "mean": None, "median": None, "max": None}
    return {"count": len(values), "mean": statistics.fmean(values), "median": statistics.median(values),
            "max": max(values)}


def _stop_reasons(records: list[dict]) -> dict[str, int]:
    """How episodes ended: the loop's ``stop_reason`` ("goal", "budget", "no applicable action", ...),
    or the harness's status for those that raised or timed out; most frequent first."""
    counts: dict[str, int] = defaultdict(int)
    for r in records:
        if r.get("status", "ok") == "ok":
            counts[r.get("stop_reason") or "not given"] += 1
        else:
            counts[r["status"]] += 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def summarize(records: list[dict]) -> dict:
    """The ``summary`` of results.json from a run's episode records.

    Returns:
        episodes / errors / timeouts counts; ``cells``: per (goal, objects) criteria;
        ``by_objects``: per number of objects, each criterion's mean and std over the goal means;
        ``all_goals``: the same over every cell; ``per_action``: motor and perceptual success per
        action execution (from ``motor_ok_steps`` / ``perception_ok_steps``); planning and episode
        wall times.
    """
    groups: dict[tuple[int, int], list[dict]] = defaultdict(list)
    for r in records:
        groups[(int(r["goal"]), int(r["objects"]))].append(r)
    cells = [{"goal": g, "objects": n, **cell_stats(rs)} for (g, n), rs in sorted(groups.items())]
    by_objects = {}
    for n in sorted({c["objects"] for c in cells}):
        row = [c for c in cells if c["objects"] == n]
        by_objects[str(n)] = {"goals": len(row), "episodes": sum(c["episodes"] for c in row), **_over_cells(row)}
    plan = [float(t) for r in records for t in r.get("plan_seconds", [])]
    plan_by_objects = {str(n): _seconds([float(t) for r in records if int(r["objects"]) == n
                                         for t in r.get("plan_seconds", [])])
                       for n in sorted({int(r["objects"]) for r in records})}
    return {
        "episodes": len(records),
        "errors": sum(r.get("status") == "error" for r in records),
        "timeouts": sum(r.get("status") == "timeout" for r in records),
        "cells": cells,
        "by_objects": by_objects,
        "all_goals": {"cells": len(cells), **_over_cells(cells)},
        "stop_reasons": _stop_reasons(records),
        "per_action": {"motor_success": _steps(records, "motor_ok_steps"),
                       "perception_success": _steps(records, "perception_ok_steps")},
        "plan_seconds": {"all": _seconds(plan), "by_objects": plan_by_objects},
        "episode_seconds": {**_seconds([float(r.get("episode_seconds", 0.0)) for r in records]),
                            "total": sum(float(r.get("episode_seconds", 0.0)) for r in records)},
    }
