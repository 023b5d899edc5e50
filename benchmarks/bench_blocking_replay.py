"""How the planner's blocking rules would have treated the recorded actions of an evaluation run.

    .venv/bin/python benchmarks/bench_blocking_replay.py [--episodes eval/physics/episodes.jsonl]

Offline, no physics: it walks every episode's recorded steps, reads from the next step's belief notes
whether an action's stroke never happened (the estimator's "<action> was not executed: ..." or
"<action>: the hand's force trigger stopped the approach"), and keeps the blocks of two rules:

- old: the failed action's text only, all blocks cleared when any action was carried out;
- new: planning.planner_system.Block (the failed action's family on that object, kept until the
  object or a neighbour within NEIGHBOUR_CM moved by more than MOVED_CM in the recorded belief).

For every later action it counts whether each rule would have excluded it, and whether that action's
stroke then failed again in the run (an action the rule excludes but that worked is a cost of the rule).
Counterfactual only in that sense: after an excluded action the run's real continuation is unknown.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from diagrams.estimator_system import executed_note, force_stop_note, not_executed_note
from planning.planner_system import Block
from relaff_drake.actions import parse_action

ROOT = Path(__file__).resolve().parents[1]


class _Est:
    def __init__(self, x, y):
        self.mean = (x, y)


class _Belief:
    """What Block reads of a belief, from a recorded step's belief dict."""

    def __init__(self, d: dict):
        self.objects = {o["id"]: _Est(o["x"], o["y"]) for o in d["objects"]}


def never_happened(action: str, notes: list[str]) -> bool:
    return (any(n.startswith(not_executed_note(action, "")) for n in notes)
            or executed_note(action, force_stop_note("approach")) in notes)


def replay(episode: dict) -> list[dict]:
    """One row per executed step after the first: the action, whether it failed, and each rule's verdict."""
    steps = [s for s in episode["steps"]]
    old: set[str] = set()
    new: list[Block] = []
    rows = []
    for i, s in enumerate(steps[:-1]):
        a = s["action"]
        if a is None:
            break
        belief_now = _Belief(s["belief"])
        new = [b for b in new if not b.lifted(belief_now)]
        after = steps[i + 1]["belief"]
        failed = never_happened(a, after["notes"])
        rows.append({"episode": episode["name"], "step": i, "action": a, "failed": failed,
                     "old_blocks": a in old, "new_blocks": any(b.covers(parse_action(a)) for b in new)})
        if failed:
            old.add(a)
            new.append(Block.after(parse_action(a), _Belief(after)))
        else:
            old.clear()
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", default=str(ROOT / "eval" / "physics" / "episodes.jsonl"))
    args = ap.parse_args(argv)
    episodes = [json.loads(line) for line in Path(args.episodes).read_text().splitlines() if line.strip()]
    rows = [r for e in episodes for r in replay(e)]
    failed = sum(r["failed"] for r in rows)
    print(f"{args.episodes}: {len(episodes)} episodes, {len(rows)} actions, {failed} strokes never happened "
          f"({sum(e['success'] for e in episodes)} episodes succeeded)\n")
    print("| rule | actions it excludes | of them failed again | of them worked | episodes touched |")
    print("|---|---|---|---|---|")
    for rule in ("old", "new"):
        hit = [r for r in rows if r[f"{rule}_blocks"]]
        print(f"| {rule} | {len(hit)} | {sum(r['failed'] for r in hit)} | {sum(not r['failed'] for r in hit)} "
              f"| {len({r['episode'] for r in hit})} |")
    print("\nactions the new rule excludes (episode step action: outcome in the run):")
    for r in rows:
        if r["new_blocks"]:
            print(f"  {r['episode']} {r['step']} {r['action']}: {'failed again' if r['failed'] else 'worked'}"
                  f"{' (old rule too)' if r['old_blocks'] else ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
