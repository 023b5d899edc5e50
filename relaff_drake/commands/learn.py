"""`relaff learn DATA.csv [--out MODEL.dc]`: fit the relational affordance model (the paper's section
4.2) from exploration data and write it as a DC program, with the left arm mirrored from the right."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from relaff_drake.errors import UserError

DEFAULT_OUT = "models/affordances/learned.dc"


def add_arguments(parser) -> None:
    parser.add_argument("data", help="exploration CSV (relaff explore)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"the DC program to write (default {DEFAULT_OUT})")
    parser.add_argument("--truth", action="store_true",
                        help="fit the simulator's true effects instead of the perceived ones")
    parser.add_argument("--note", action="append", default=[], metavar="TEXT",
                        help="a line for the program's header, e.g. how the data was made (repeatable)")
    parser.add_argument("--keep-failed", action="store_true",
                        help="also fit rows where the force trigger stopped the hand before the stroke")
    parser.add_argument("--moved-cm", type=float, default=None,
                        help="the secondary counts as moved (for approx_ok) above this displacement "
                             "(default 1.5 cm)")


def run(args) -> int:
    from relaff_drake.commands._output import prepare_output
    from relaff_drake.learning.dcwriter import write_program
    from relaff_drake.learning.model import DEFAULT_MOVED_CM, OWN, learn
    from relaff_drake.learning.schema import read_exploration_csv

    moved = DEFAULT_MOVED_CM if args.moved_cm is None else args.moved_cm
    if not moved > 0:
        raise UserError(f"--moved-cm must be positive, got {moved:g}")
    prepare_output(args.out, "--out")
    rows = read_exploration_csv(args.data)
    if not rows:
        raise UserError(f"{args.data}: no rows to learn from")
    model = learn(rows, truth=args.truth, moved_cm=moved, keep_failed=args.keep_failed)
    if not model.actions:
        raise UserError(f"{args.data}: no executed row with every value needed (see the in_action_space "
                        "and perceived columns)")
    command = "relaff learn " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["learn"] \
        else f"relaff learn {shlex.quote(args.data)} --out {shlex.quote(args.out)}"
    seeds = sorted({r.seed for r in rows})
    episodes = sorted(r.episode for r in rows)
    data = (f"Data file: {args.data}: {len(rows)} episodes ({episodes[0]}-{episodes[-1]}) of exploration "
            f"seed(s) {', '.join(map(str, seeds))}")
    write_program(model, Path(args.out), command, [data, *args.note])
    for note in model.notes:
        print(f"note: {note}")
    fits = [f for a in model.actions.values() if a.arm != "left"
            for f in [*(g for pair in a.main.values() for g in pair),
                      *(g for p in a.pairs.values() for g in (p.displX, p.displY))] if f is not None]
    regions = [p.region for a in model.actions.values() if a.arm != "left" for p in a.pairs.values()]
    n_left = sum(a.arm == "left" for a in model.actions.values())
    print(f"learned {len(model.actions) - n_left} actions from {model.n_used} of {model.n_rows} rows "
          f"and mirrored {n_left} for the left arm: {len(fits)} fitted Gaussians "
          f"({sum(f.source != OWN for f in fits)} pooled), {len(regions)} regions "
          f"({sum(r.source != OWN for r in regions)} pooled or from the geometric prior); wrote {args.out}")
    return 0
