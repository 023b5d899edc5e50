"""The paper's Table 8 as markdown, from a `summarize` summary (and optionally a model-world one)."""

from __future__ import annotations

NUMBER_WORDS = {1: "One", 2: "Two", 3: "Three", 4: "Four", 5: "Five", 6: "Six", 7: "Seven", 8: "Eight",
                9: "Nine", 10: "Ten"}
HEADER = ("", "Goal success (%) (± std. dev.)", "Average # of actions (± std. dev.)",
          "Motor skills success (%) (± std. dev.)", "Perceptual skills success (%) (± std. dev.)")


def _fmt(stat: dict | None, percent: bool) -> str:
    """``72.5 (9.57)``; ``-`` when unknown; the std left out when undefined (one value)."""
    if not stat or stat.get("mean") is None:
        return "-"
    scale = 100.0 if percent else 1.0
    text = f"{stat['mean'] * scale:.2f}"
    if stat.get("std") is not None:
        text += f" ({stat['std'] * scale:.2f})"
    return text


def _row(label: str, stats: dict) -> list[str]:
    return [label, _fmt(stats["goal_success"], True), _fmt(stats["actions"], False),
            _fmt(stats["motor_success"], True), _fmt(stats["perception_success"], True)]


def _markdown(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def objects_label(n: int) -> str:
    return f"{NUMBER_WORDS.get(n, str(n))} {'object' if n == 1 else 'objects'}"


def table8(summary: dict, perfect_world: dict | None = None) -> str:
    """Table 8: a row per number of objects, "All goals", "Perfect world" (when ``perfect_world``,
    a model-world summary, is given) and "Per action exec."; then the episode counts."""
    rows = [_row(objects_label(int(n)), s) for n, s in summary["by_objects"].items()]
    rows.append(_row("All goals", summary["all_goals"]))
    if perfect_world is not None:
        rows.append(_row("Perfect world", perfect_world["all_goals"]))
    per = summary["per_action"]
    pm, pp = per["motor_success"], per["perception_success"]
    rows.append(["Per action exec.", "-", "-",
                 "-" if pm["success"] is None else f"{100 * pm['success']:.2f}",
                 "-" if pp["success"] is None else f"{100 * pp['success']:.2f}"])
    text = _markdown(rows)
    text += (f"\n{summary['episodes']} episodes ({summary['errors']} raised, {summary['timeouts']} timed out); "
             "standard deviations over the goal means (rows per number of objects) or over the "
             "(goal, objects) cells (All goals).")
    if perfect_world is not None:
        text += f" Perfect world: {perfect_world['episodes']} episodes in the model world."
    stops = summary.get("stop_reasons") or {}
    if stops:
        text += " Stops: " + ", ".join(f"{k} {v}" for k, v in stops.items()) + "."
    if pm["count"] or pp["count"]:
        text += f" Per action: {pm['count']} actions, {pp['count']} perception snapshots."
    return text + "\n"


def cells_table(summary: dict) -> str:
    """Every (goal, objects) cell: episodes and the four criteria (the data of Figure 13)."""
    head = ("Goal", "Objects", "Episodes", "Goal success (%)", "Avg # actions", "Motor (%)", "Perceptual (%)",
            "Raised / timed out")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def pct(v):
        return "-" if v is None else f"{100 * v:.3g}"

    for c in summary["cells"]:
        lines.append("| " + " | ".join([
            str(c["goal"]), str(c["objects"]), str(c["episodes"]), pct(c["goal_success"]),
            "-" if c["actions"] is None else f"{c['actions']:.3g}", pct(c["motor_success"]),
            pct(c["perception_success"]), f"{c['errors']} / {c['timeouts']}"]) + " |")
    return "\n".join(lines) + "\n"
