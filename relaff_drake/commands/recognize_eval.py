"""`relaff recognize-eval`: action recognition in multi-object settings (the paper's Tables 5-7)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from relaff_drake.errors import UserError


def physics_execute(scene, action):
    """Executes an action in the Drake station (diagrams.run_action.simulate_action).

    Returns:
        recognition.Executed: the objects' true (x, y) cm afterwards; not performed when the force
        trigger stopped the hand on its approach (the stroke never happened, as the robot knows).
    Module-level, so recognition's process pool can pickle it.
    """
    from diagrams.run_action import simulate_action
    from relaff_drake.evaluation.recognition import Executed

    out = simulate_action(scene, action)
    after = {oid: (float(p[0]), float(p[1])) for oid, p in out.after.items()}
    if out.status.stopped_by_force == "approach":
        return Executed(after, performed=False, note="the force trigger stopped the hand on its approach")
    return Executed(after)


def physics_executor():
    """`physics_execute`, after checking that the station can be imported.

    Raises:
        UserError: diagrams.run_action is missing (nothing was run).
    """
    try:
        from diagrams.run_action import simulate_action  # noqa: F401
    except ModuleNotFoundError as e:
        raise UserError(f"cannot run --world physics: diagrams.run_action.simulate_action is missing "
                        f"({e}); nothing was run") from None
    return physics_execute


def domain_registry():
    """The planner's built-ins (reachable/6 and /4 on the shipped IK maps). Module-level for pickling."""
    from planning.domain import planning_registry

    return planning_registry()


def robot_domain():
    """The robot's applicability: planning/applicability.dc (action spaces, occlusion) with its
    built-ins, as a recognition.Domain."""
    from planning.domain import APPLICABILITY_DC, action_spaces
    from relaff_drake.evaluation.recognition import Domain

    action_spaces()  # refuses now, clearly, if the IK maps are missing
    return Domain(str(APPLICABILITY_DC), domain_registry)


def add_arguments(parser) -> None:
    parser.add_argument("--model", default=None,
                        help="the learned affordance program (.dc, from `relaff learn`; default models/affordances/default.dc)")
    parser.add_argument("--settings", type=int, default=200, help="number of random settings (default 200)")
    parser.add_argument("--objects", type=int, default=6, help="objects per setting (default 6)")
    parser.add_argument("--world", choices=("physics", "model"), default="physics",
                        help="execute in the Drake station, or sample the effect from the program itself")
    parser.add_argument("--candidates", choices=("applicable", "all"), default="applicable",
                        help="the candidate (action, object) pairs: those the robot's applicability clauses "
                             "(planning/applicability.dc: action spaces, occlusion) allow in the before-state "
                             "(default), or the paper's 10 actions on every object")
    parser.add_argument("--samples", type=int, default=1000, help="program samples per candidate action (default 1000)")
    parser.add_argument("--sigma", type=float, default=None,
                        help="perception noise the likelihood assumes, cm (default 0.5, widened by "
                             "--perception-noise when that is given)")
    parser.add_argument("--outlier-p", type=float, default=0.02,
                        help="probability that an object moved for a reason the model does not describe (default 0.02)")
    parser.add_argument("--outlier-sd", type=float, default=15.0,
                        help="sd of such a move around where the object stood, cm (default 15)")
    parser.add_argument("--perception-noise", type=float, default=0.0,
                        help="Gaussian noise added to the observed after-coordinates, cm (default 0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="settings in parallel processes (default 1)")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--out", default=None, help="folder for recognition.json and recognition.md")


def run(args) -> int:
    from relaff_drake.evaluation.provenance import git_commit, machine_info
    from relaff_drake.evaluation.recognition import (
        NoiseModel, confusion_table, generate_setting, recognition_table, run_trials, summarize_recognition,
    )

    if args.settings < 1 or not 2 <= args.objects <= 18:
        raise UserError("--settings must be >= 1 and --objects between 2 and 18")
    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    if args.samples < 2 or args.perception_noise < 0:
        raise UserError("--samples must be >= 2 and --perception-noise >= 0")
    if args.sigma is not None and not args.sigma > 0:
        raise UserError("--sigma must be > 0")
    if not 0 <= args.outlier_p < 1 or not args.outlier_sd > 0:
        raise UserError("--outlier-p must be in [0, 1) and --outlier-sd > 0")
    from planning.domain import DEFAULT_MODEL, ROOT, model_path

    model = str(model_path(args.model))  # the default, or a clear error for a missing file
    model_text = args.model or str(DEFAULT_MODEL.relative_to(ROOT))
    # the assumed noise: the world's own (0.5 cm) and the noise added to the observation
    sigma = args.sigma if args.sigma is not None else (0.5 ** 2 + args.perception_noise ** 2) ** 0.5
    noise = NoiseModel(sigma, args.outlier_p, args.outlier_sd)
    # refuses now, clearly, if the station or the maps are missing; the model world needs no executor
    execute = physics_executor() if args.world == "physics" else None
    domain = robot_domain() if args.candidates == "applicable" else None
    settings = [generate_setting(i, args.objects, args.seed) for i in range(args.settings)]
    records = run_trials(settings, model, workers=args.workers, progress=not args.no_progress,
                         world=args.world, samples=args.samples, noise=noise, domain=domain,
                         perception_noise_cm=args.perception_noise, seed=args.seed, execute=execute)
    summary = summarize_recognition(records)
    errors = [r["error"] for r in records if r.get("error")]
    if not summary["recognised"]:
        raise UserError(f"no setting could be evaluated; the first reason: {errors[0]}")
    if errors:
        print(f"relaff recognize-eval: {len(errors)} of {len(records)} settings skipped; the first: {errors[0]}",
              file=sys.stderr)
    table, confusion = recognition_table(summary), confusion_table(summary)
    print(table + "\n" + confusion)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        command = (f"relaff recognize-eval --model {model_text} --settings {args.settings} --objects {args.objects} "
                   f"--world {args.world} --candidates {args.candidates} --samples {args.samples} "
                   f"--sigma {sigma:g} --outlier-p {args.outlier_p:g} --outlier-sd {args.outlier_sd:g} "
                   f"--perception-noise {args.perception_noise:g} --seed {args.seed} --workers {args.workers} "
                   f"--out {args.out}")
        (out / "recognition.json").write_text(json.dumps(
            {"command": command, "git": git_commit(), "machine": machine_info(), "summary": summary,
             "trials": records}, indent=1) + "\n")
        errs = summary["object_errors"]
        (out / "recognition.md").write_text(
            f"# Action recognition, {args.objects}-object settings ({args.world} world)\n\n"
            f"Table 5 (with Table 6's confidence of the successes). The paper's A is an action without an "
            f"arm; ours are also told by their arm, judged with it and alone (Table 7's split):\n\n{table}\n"
            f"Confusion of actions (executed rows, predicted columns; p = push, t = tap, L/R/B = left, "
            f"right, both arms):\n\n{confusion}\n"
            f"Wrong objects: {errs['neighbour_moved']} predicted a neighbour that moved, {errs['unmoved']} one "
            f"that did not.\n\n"
            f"{summary['skipped']} settings skipped (no applicable action, or none could be executed); "
            f"{summary['candidates_mean']:.1f} candidate (action, object) pairs on average; "
            f"{summary['aborted_attempts']} attempts whose stroke never happened (force stop on the approach) "
            f"were followed by another applicable action.\n\n    {command}\n")
        print(f"wrote {out}/recognition.json, recognition.md")
    return 0
