"""`relaff recognize-eval`: action recognition in multi-object settings (the paper's Tables 5-6)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from relaff_drake.errors import UserError


def physics_execute(scene, action) -> dict[str, tuple[float, float]]:
    """Executes an action in the Drake station (diagrams.run_action.simulate_action): the objects'
    true (x, y) cm afterwards. Module-level, so recognition's process pool can pickle it."""
    from diagrams.run_action import simulate_action

    out = simulate_action(scene, action)
    return {oid: (float(p[0]), float(p[1])) for oid, p in out.after.items()}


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


def add_arguments(parser) -> None:
    parser.add_argument("--model", required=True, help="the learned affordance program (.dc, from `relaff learn`)")
    parser.add_argument("--settings", type=int, default=200, help="number of random settings (default 200)")
    parser.add_argument("--objects", type=int, default=6, help="objects per setting (default 6)")
    parser.add_argument("--world", choices=("physics", "model"), default="physics",
                        help="execute in the Drake station, or sample the effect from the program itself")
    parser.add_argument("--samples", type=int, default=500, help="program samples per candidate action")
    parser.add_argument("--sigma", type=float, default=1.0,
                        help="perception noise assumed by the likelihood, cm (default 1)")
    parser.add_argument("--perception-noise", type=float, default=0.0,
                        help="Gaussian noise added to the observed after-coordinates, cm (default 0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="settings in parallel processes (default 1)")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--out", default=None, help="folder for recognition.json and recognition.md")


def run(args) -> int:
    from relaff_drake.evaluation.provenance import machine_info
    from relaff_drake.evaluation.recognition import (
        generate_setting, recognition_table, run_trials, summarize_recognition,
    )

    if args.settings < 1 or not 2 <= args.objects <= 18:
        raise UserError("--settings must be >= 1 and --objects between 2 and 18")
    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    if args.samples < 1 or not args.sigma > 0 or args.perception_noise < 0:
        raise UserError("--samples must be >= 1, --sigma > 0 and --perception-noise >= 0")
    if not Path(args.model).is_file():
        raise UserError(f"--model {args.model}: no such file")
    # refuses now, clearly, if the station is missing; the model world needs no executor
    execute = physics_executor() if args.world == "physics" else None
    settings = [generate_setting(i, args.objects, args.seed) for i in range(args.settings)]
    records = run_trials(settings, args.model, workers=args.workers, progress=not args.no_progress,
                         world=args.world, samples=args.samples, sigma_cm=args.sigma,
                         perception_noise_cm=args.perception_noise, seed=args.seed, execute=execute)
    summary = summarize_recognition(records)
    errors = [r["error"] for r in records if r.get("error")]
    if not summary["recognised"]:
        raise UserError(f"no setting could be evaluated; the first reason: {errors[0]}")
    if errors:
        print(f"relaff recognize-eval: {len(errors)} of {len(records)} settings skipped; the first: {errors[0]}",
              file=sys.stderr)
    table = recognition_table(summary)
    print(table)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        command = (f"relaff recognize-eval --model {args.model} --settings {args.settings} --objects {args.objects} "
                   f"--world {args.world} --samples {args.samples} --sigma {args.sigma:g} "
                   f"--perception-noise {args.perception_noise:g} --seed {args.seed} --workers {args.workers} "
                   f"--out {args.out}")
        (out / "recognition.json").write_text(json.dumps(
            {"command": command, "machine": machine_info(), "summary": summary, "trials": records}, indent=1) + "\n")
        (out / "recognition.md").write_text(
            f"# Action recognition, {args.objects}-object settings ({args.world} world)\n\n{table}\n"
            f"{summary['skipped']} settings skipped (no applicable action, or the action could not be executed); "
            f"{summary['candidates_mean']} candidate (action, object) pairs on average.\n\n    {command}\n")
        print(f"wrote {out}/recognition.json, recognition.md")
    return 0
