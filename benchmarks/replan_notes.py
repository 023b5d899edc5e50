"""Which recorded taps and pushes the motor skills at this commit would plan differently.

    .venv/bin/python benchmarks/replan_notes.py eval/physics_idealised_belief eval/physics ... [--workers 2]

A change to planning/motor_skills.py can change only the actions whose plan it changes. For every
action step of the `relaff eval` folders given, this plans the action again as the executor would
(MotorSkills.plan from home, the arm's position before every action; the step's recorded belief of
each object: its mean and standard deviations and the yaw the executor acted on, the record's
last_seen_yaw_deg where it has one; else the true yaw the record holds, 0 where it predates those
too) and compares the plan's notes (and whether it was refused) with the ones the run
recorded for that action. It lists each step whose notes differ, with the episode's outcome, and
counts per folder. The executor's own notes (force stops, action noise) are not the plan's and are
left out; action-noise runs are skipped (their strokes are perturbed, and the plan makes them as
given).

Where the perceived yaw is not recorded the replay can differ from the run (in g2_n3_c07 of
eval/physics_idealised_belief the occluded o2 was perceived 5 degrees from its true yaw, which took
the paddle clear of it in the belief), and the executor's IK starts from the arm's measured angles,
not exactly home: this names the runs to run again, it does not replace running them.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from pathlib import Path

# Notes the executor adds to the plan's (planning/action_executor.py), not the plan's own.
EXECUTOR_NOTES = ("the hand's force trigger stopped", "action noise ", "is outside the")
UNREACHABLE = "refused: no IK solution for its pre-action pose"


def _recorded_notes(action: str, after: dict) -> list[str]:
    prefix = f"{action}: "
    return [n[len(prefix):] for n in after["belief"]["notes"]
            if n.startswith(prefix) and not any(e in n for e in EXECUTOR_NOTES)]


def _yaw(o: dict, true_yaws: dict) -> float:
    """The yaw the executor acted on where the record has it, else the true one, else 0."""
    if o.get("last_seen_yaw_deg") is not None:
        return float(o["last_seen_yaw_deg"])
    return float(true_yaws.get(o["id"], 0.0))


def folder_changes(folder: str, ignore: tuple[str, ...] = ()) -> tuple[str, int, list[tuple]]:
    """(folder, actions planned, [(episode, step, action, success, recorded notes, notes now)]),
    leaving the notes in ``ignore`` out of both."""
    from diagrams.run_action import motor_skills
    from planning.motor_skills import ActionUnreachable, ObjectBelief
    from relaff_drake.actions import parse_action
    from relaff_drake.catalogue import CATALOGUE
    from relaff_drake.evaluation.records import read_records

    path = Path(folder)
    scenes = {s["name"]: s for s in json.loads((path / "scenes.json").read_text())}
    skills = motor_skills(0)
    planned, changes = 0, []
    for rec in read_records(path / "episodes.jsonl"):
        models = {o["id"]: o["model"] for o in scenes[rec["name"]]["objects"]}
        steps = rec["steps"]
        for k, (step, after) in enumerate(zip(steps, steps[1:])):
            if not step.get("action"):
                continue
            true_yaws = step.get("truth_yaw_deg") or {}
            beliefs = {o["id"]: ObjectBelief(o["x"], o["y"], _yaw(o, true_yaws),
                                             CATALOGUE[models[o["id"]]].size_cm, (o["std_x"], o["std_y"]))
                       for o in step["belief"]["objects"]}
            action = parse_action(step["action"])
            others = [b for o, b in beliefs.items() if o != action.obj]
            try:
                now = skills.plan(action, beliefs[action.obj], skills.q_home, neighbours=others).notes
            except ActionUnreachable:
                now = [UNREACHABLE]
            planned += 1
            then = _recorded_notes(step["action"], after)
            if any(n.startswith(step["action"]) and "is outside the" in n for n in after["belief"]["notes"]):
                then.append(UNREACHABLE)
            now, then = ([n for n in notes if n not in ignore] for notes in (now, then))
            if sorted(now) != sorted(then):
                changes.append((rec["name"], k, step["action"], rec["success"], then, now))
    return folder, planned, changes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="relaff eval result folders")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ignore", action="append", default=[], metavar="NOTE",
                    help="a plan note to leave out of the comparison (one that does not change what the "
                         "hand does, e.g. a note new at this commit); repeatable")
    args = ap.parse_args(argv)
    folders = []
    for f in args.folders:
        config = json.loads((Path(f) / "run.json").read_text())["config"]
        if config["faults"].get("action_noise_cm"):
            print(f"{f}: skipped (action noise: the plan makes the perturbed strokes as given)")
        else:
            folders.append(f)
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.starmap(folder_changes, [(f, tuple(args.ignore)) for f in folders])
    print("\n| folder | actions planned | planned differently | of them in failed episodes |")
    print("|---|---|---|---|")
    for folder, planned, changes in results:
        print(f"| {folder} | {planned} | {len(changes)} | {sum(not c[3] for c in changes)} |")
    for folder, _planned, changes in results:
        for name, k, action, success, then, now in changes:
            print(f"\n{folder} {name} step {k} {action} ({'success' if success else 'failed'})\n"
                  f"  recorded: {then}\n  now:      {now}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
