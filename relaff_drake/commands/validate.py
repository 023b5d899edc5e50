"""`relaff validate MODEL.dc HELDOUT.csv [--png DIR] [--json]`: how well an affordance program predicts
held-out exploration effects (RMSE, log-likelihood, 95% coverage, interaction-region accuracy)."""

from __future__ import annotations

import json
import sys

from relaff_drake.errors import UserError

_COLUMNS = (
    ("n", "n", "{:d}"), ("main_rmse", "main RMSE", "{:.2f}"), ("main_loglik", "main LL", "{:.2f}"),
    ("main_coverage95", "main cov95", "{:.0%}"), ("sec_rmse", "sec RMSE", "{:.2f}"),
    ("sec_moving_rmse", "sec RMSE (moving)", "{:.2f}"), ("sec_moving_loglik", "sec LL (moving)", "{:.2f}"),
    ("sec_moving_coverage95", "sec cov95 (moving)", "{:.0%}"), ("region_accuracy", "region acc", "{:.0%}"),
    ("sec_moved_share", "moved", "{:.0%}"),
)


def add_arguments(parser) -> None:
    parser.add_argument("model", help="the DC program (e.g. models/affordances/default.dc)")
    parser.add_argument("heldout", help="held-out exploration CSV")
    parser.add_argument("--png", metavar="DIR", help="write predicted-against-simulated plots here")
    parser.add_argument("--samples", type=int, default=200, help="predictive samples per row (default 200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--truth", action="store_true", help="compare with the true, not the perceived, effects")
    parser.add_argument("--moved-cm", type=float, default=1.5,
                        help="observed secondary displacement above which it counts as moved (default 1.5)")
    parser.add_argument("--keep-failed", action="store_true",
                        help="also rows where the force trigger stopped the hand before the stroke")
    parser.add_argument("--engine", default="auto", choices=("auto", "vectorized", "reference"))
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def format_table(results: dict[str, dict]) -> str:
    head = ["action"] + [c[1] for c in _COLUMNS]
    lines = [head]
    for key, m in results.items():
        lines.append([key] + [fmt.format(m[k]) if k in m else "-" for k, _, fmt in _COLUMNS])
    widths = [max(len(r[i]) for r in lines) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))
                     for r in lines)


def run(args) -> int:
    from relaff_drake.learning.schema import read_exploration_csv
    from relaff_drake.learning.model import failed_execution, not_used_note
    from relaff_drake.learning.validation import by_action, plot, predict

    if args.samples < 2:
        raise UserError(f"--samples must be at least 2, got {args.samples}")
    rows = read_exploration_csv(args.heldout)
    pred = predict(args.model, rows, args.samples, args.seed, truth=args.truth, engine=args.engine,
                   keep_failed=args.keep_failed)
    failed = sum(failed_execution(r) for r in rows)
    # rows predict() leaves out for lack of an observed effect (a failed row is counted as failed only)
    not_used = len(rows) - len(pred.rows) - (0 if args.keep_failed else failed)
    if not pred.rows:
        raise UserError(f"{args.heldout}: no executed, fully perceived row to validate on")
    results = by_action(pred, args.moved_cm)
    for a in pred.undefined_actions:
        print(f"note: {args.model} defines no effect of {a}: its objects are predicted to stay", file=sys.stderr)
    if args.json:
        print(json.dumps({"model": args.model, "heldout": args.heldout, "samples": args.samples,
                          "rows": len(rows), "rows_not_used": not_used,
                          "failed_executions": failed, "failed_included": args.keep_failed,
                          "metrics": results}, indent=2))
    else:
        print(f"{args.model} on {len(pred.rows)} held-out actions of {args.heldout} "
              f"({'true' if args.truth else 'perceived'} effects; RMSE in cm, LL: mean log-likelihood per axis)")
        if not_used:
            print(not_used_note(not_used))
        if failed:
            print(f"{failed} held-out row(s) had a force stop on the approach (no stroke): "
                  f"{'included' if args.keep_failed else 'left out; --keep-failed includes them'}")
        print(format_table(results))
    if args.png:
        for path in plot(pred, args.png):
            print(f"wrote {path}")
    return 0
