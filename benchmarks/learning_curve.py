"""Learning curve: held-out quality of the learned model against the number of exploratory actions.

    .venv/bin/python benchmarks/learning_curve.py --train data/exploration.csv --heldout data/heldout.csv \
        [--sizes 150 300 600 1200] [--samples 1000] [--png docs/figures/learning_curve.png] [--windows K]

Learns on the first N episodes of --train (episodes are seeded one by one, so the first N of a long
run are exactly a run of N), validates each model on --heldout with the vectorised engine, and
prints one table (all actions pooled; RMSE in cm, coverage of the 95% predictive interval).

``--windows K`` also learns on the next disjoint runs of N episodes (episodes N..2N-1, and so on,
up to K runs in all, as many as --train holds): each is what another exploration of N actions
would have given. Every window gets its row, and each size a row of the windows' mean and range,
so that a figure of one run of N actions is seen beside its spread. The plot shows the first runs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from relaff_drake.learning.dcwriter import write_program
from relaff_drake.learning.model import learn
from relaff_drake.learning.schema import read_exploration_csv
from relaff_drake.learning.validation import by_action, predict

COLUMNS = ("main_rmse", "main_coverage95", "main_loglik", "sec_rmse", "sec_moving_rmse", "sec_moving_coverage95",
           "region_accuracy")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", required=True)
    ap.add_argument("--heldout", required=True)
    ap.add_argument("--sizes", type=int, nargs="+", default=[150, 300, 600, 1200])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--truth", action="store_true", help="learn and validate on true effects")
    ap.add_argument("--png", help="plot the curve here")
    ap.add_argument("--windows", type=int, default=1,
                    help="disjoint runs of N episodes to learn on per size (default 1: the first N)")
    args = ap.parse_args(argv)
    if args.windows < 1:
        ap.error(f"--windows must be >= 1, got {args.windows}")

    train = sorted(read_exploration_csv(args.train), key=lambda r: r.episode)
    held = read_exploration_csv(args.heldout)
    sizes = [n for n in args.sizes if n <= len(train)]
    if len(sizes) < len(args.sizes):
        print(f"note: {args.train} has {len(train)} rows; sizes above that skipped", file=sys.stderr)
    results, spreads = [], []  # results: the first window of each size (the curve)
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            rows = []
            for w in range(min(args.windows, len(train) // n)):
                t0 = time.perf_counter()
                model = learn(train[w * n:(w + 1) * n], truth=args.truth)
                path = Path(tmp) / f"m{n}_{w}.dc"
                write_program(model, path, f"learning_curve n={n} window={w}")
                m = by_action(predict(path, held, args.samples, 0, truth=args.truth), model.moved_cm)["all"]
                rows.append((f"{w * n}-{(w + 1) * n - 1}", model.n_used, m, time.perf_counter() - t0))
            results.append((n,) + rows[0][1:])
            spreads.append((n, rows))
    print(f"held-out: {args.heldout} ({len(held)} rows); {'true' if args.truth else 'perceived'} effects")
    print(f"{'actions':>8} {'episodes':>10} {'used':>5} " + " ".join(f"{c:>21}" for c in COLUMNS) + f" {'s':>6}")
    for n, rows in spreads:
        for episodes, used, m, dt in rows:
            cells = " ".join(f"{m.get(c, float('nan')):>21.3f}" for c in COLUMNS)
            print(f"{n:>8} {episodes:>10} {used:>5} {cells} {dt:>6.1f}")
        if len(rows) > 1:
            cells = " ".join(f"{_spread([r[2].get(c, float('nan')) for r in rows]):>21}" for c in COLUMNS)
            print(f"{n:>8} {f'{len(rows)} runs':>10} {'':>5} {cells} {'':>6}")
    if args.png and results:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
        ns = [r[0] for r in results]
        for key, label in (("main_rmse", "main"), ("sec_rmse", "secondary (all rows)"),
                           ("sec_moving_rmse", "secondary (predicted moving)")):
            a.plot(ns, [r[2].get(key, float("nan")) for r in results], "o-", label=label)
        a.set_xscale("log")
        a.set_xticks(ns, [str(n) for n in ns])
        a.set_xlabel("exploratory actions")
        a.set_ylabel("held-out RMSE (cm)")
        a.legend(fontsize=8)
        for key, label in (("main_coverage95", "main"), ("sec_moving_coverage95", "secondary (moving)"),
                           ("region_accuracy", "approx_ok accuracy")):
            b.plot(ns, [r[2].get(key, float("nan")) for r in results], "o-", label=label)
        b.axhspan(0.90, 0.98, color="g", alpha=0.1)
        b.set_xscale("log")
        b.set_xticks(ns, [str(n) for n in ns])
        b.set_xlabel("exploratory actions")
        b.set_ylabel("95% coverage / accuracy")
        b.legend(fontsize=8)
        fig.tight_layout()
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.png, dpi=90)
        print(f"wrote {args.png}")
    return 0


def _spread(values: list[float]) -> str:
    """The mean of the windows' values and their range, e.g. "0.887 (0.79 to 0.93)"."""
    return f"{sum(values) / len(values):.3f} ({min(values):.2f} to {max(values):.2f})"


if __name__ == "__main__":
    sys.exit(main())
