"""relaff reach --arm right --action tap [--png FILE]: draw an arm's action space over the table
(where an object's centre may be for the action to have IK solutions); --regenerate rebuilds the maps."""

from __future__ import annotations

import numpy as np

STEP_CM = 2.5  # the terminal drawing's cell


def add_arguments(parser) -> None:
    parser.add_argument("--arm", choices=("left", "right", "both"), help="the arm (both: the two-arm push)")
    parser.add_argument("--action", choices=("tap", "push"), help="the action kind")
    parser.add_argument("--distance", type=float, metavar="CM",
                        help="stroke length in cm (default: the kind's shortest paper distance, tap 10, push 15)")
    parser.add_argument("--model", default="sprism_a", help="object model whose footprint is used (default sprism_a)")
    parser.add_argument("--png", metavar="FILE", help="write the map as a PNG instead of drawing it in the terminal")
    parser.add_argument("--regenerate", action="store_true",
                        help="recompute the IK maps (models/reachability/maps.npz); takes a few minutes")


def _grid(arm, kind, distance, size, step):
    from planning.reachability import reachable
    from relaff_drake.catalogue import TABLE_X_CM, TABLE_Y_CM

    xs = np.arange(TABLE_X_CM[1], TABLE_X_CM[0] - 1e-9, -step)  # robot's left first, as it sees it
    ys = np.arange(TABLE_Y_CM[1], TABLE_Y_CM[0] - 1e-9, -step)  # far edge first
    X, Y = np.meshgrid(xs, ys)
    return xs, ys, reachable(arm, kind, X, Y, distance_cm=distance, size_cm=size)


def _terminal(arm, kind, distance, size) -> str:
    from relaff_drake.catalogue import SHELF_Y_CM

    xs, ys, ok = _grid(arm, kind, distance, size, STEP_CM)
    lines = [f"action space: {kind} with the {arm} arm{'s' if arm == 'both' else ''}, "
             f"{distance:g} cm, object footprint {size[0]:g} x {size[1]:g} cm (# = reachable)",
             "seen from behind the robot: far edge at the top, the robot's left (table +x) on the left"]
    for iy, y in enumerate(ys):
        row = "".join("#" if v else ("-" if abs(y - SHELF_Y_CM) < STEP_CM / 2 else ".") for v in ok[iy])
        lines.append(f"y={y:5.1f} {row}")
    lines.append(f"{'':8}x={xs[0]:g}{'':>{max(1, len(xs) - 12)}}x={xs[-1]:g}")
    lines.append(f"{'':8}{'(robot here)':^{len(xs)}}")
    return "\n".join(lines)


def _png(path, arm, kind, distance, size) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from relaff_drake.catalogue import SHELF_Y_CM, TABLE_X_CM, TABLE_Y_CM

    xs, ys, ok = _grid(arm, kind, distance, size, 1.0)
    fig, ax = plt.subplots(figsize=(7, 5.2))
    ax.imshow(ok, extent=(xs[0] + 0.5, xs[-1] - 0.5, ys[-1] - 0.5, ys[0] + 0.5), origin="upper",
              cmap="Greens", vmin=-0.3, vmax=1.3, interpolation="nearest")
    ax.set_xlim(TABLE_X_CM[1], TABLE_X_CM[0])  # the robot's left on the left, as it sees the table
    ax.set_ylim(TABLE_Y_CM[0], TABLE_Y_CM[1])
    ax.add_patch(plt.Rectangle((-30, 20), 60, 40, fill=False, ls="--", color="0.3", label="paper workspace"))
    ax.axhline(SHELF_Y_CM, color="0.5", lw=1, label="shelf line (y = 40)")
    ax.set_xlabel("x (cm, table frame: + is the robot's left)")
    ax.set_ylabel("y (cm, away from the robot)")
    arms = "both arms" if arm == "both" else f"{arm} arm"
    ax.set_title(f"Action space: {kind} {distance:g} cm, {arms} (green = IK reachable)\n"
                 f"object footprint {size[0]:g} x {size[1]:g} cm at yaw 0")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> int:
    from relaff_drake.actions import DISTANCE_RANGE_CM, PAPER_DISTANCES_CM
    from relaff_drake.catalogue import CATALOGUE
    from relaff_drake.errors import UserError

    if args.regenerate:
        from planning.reachability import compute_maps, save_maps

        maps = compute_maps(progress=True)
        print(f"wrote {save_maps(maps)} ({maps['ms_per_point']:.1f} ms of IK per grid point)")
        if args.arm is None:
            return 0
    if args.arm is None or args.action is None:
        raise UserError("give --arm and --action (or --regenerate)")
    if args.arm == "both" and args.action != "push":
        raise UserError("--arm both is the two-arm push: use it with --action push")
    if args.model not in CATALOGUE:
        raise UserError(f"unknown model {args.model!r}; known models: {', '.join(CATALOGUE)}")
    distance = min(PAPER_DISTANCES_CM[args.action]) if args.distance is None else args.distance
    lo, hi = DISTANCE_RANGE_CM  # the range `relaff act` (parse_action) accepts
    if not lo <= distance <= hi:
        raise UserError(f"--distance {distance:g}: distance {distance:g} cm is outside [{lo:g}, {hi:g}] cm")
    size = CATALOGUE[args.model].size_cm[:2]
    from planning.reachability import MapsMissing

    if args.png:
        from relaff_drake.commands._output import prepare_output

        prepare_output(args.png, "--png")
    try:
        if args.png:
            _png(args.png, args.arm, args.action, distance, size)
            print(f"wrote {args.png}")
        else:
            print(_terminal(args.arm, args.action, distance, size))
    except MapsMissing as e:
        raise UserError(str(e)) from None
    return 0
