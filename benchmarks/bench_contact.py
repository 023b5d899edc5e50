"""How a box struck by the acted-on box ends up: ahead of it and touching, or past it.

    .venv/bin/python benchmarks/bench_contact.py [data/exploration1200.csv ...]

Offline, from exploration rows (true effects): the rows whose secondary lies ahead of the main along
the stroke (+x for a right tap, -x for a left one, +y for a push), overlapping it across the stroke,
and that the main reached (it travelled further than the gap between their faces). For those the
table gives the final gap along the stroke between their faces (0: touching, < 0: nearer than
touching, < -width: the secondary ended behind the main), by the kind of contact:

- face: one centre lies across the other's face (their centres nearer across the stroke than half
  the longer face): models/affordances/transition.dc's ahead/2, where the struck box is kept ahead;
- corner: the footprints overlap across the stroke, but neither centre is across the other's face;
- bar: one of the two is a long bar (it turns).

Then the objects beside a push, in its paddle's span and travel (transition.dc's beside_paddle/4,
not ahead/2) that the paddle's end passed: how many moved, and where they ended against the line
where their back face is level with the paddle's end, and how far aside (away from the object, cm)
they went: the fit of transition.dc's swept_to/1 and of its sideways spread.

Footprints are the catalogue's mean per shape, as transition.dc's footprint/3; paddle spans are
transition.dc's paddle_span/3.
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict

import numpy as np

from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.learning.dcwriter import TRANSITION_DC
from relaff_drake.learning.schema import read_exploration_csv

PASSED_CM = 2.0  # nearer than touching by more than this: the struck box did not stay ahead


def footprints() -> dict[str, tuple[float, float]]:
    out = {}
    for shape in SHAPES:
        sizes = [m.size_cm for m in CATALOGUE.values() if m.shape == shape]
        out[shape] = (float(np.mean([s[0] for s in sizes])), float(np.mean([s[1] for s in sizes])))
    return out


def contacts(rows, fp) -> list[tuple[str, str, float]]:
    """(action kind, contact kind, final face gap cm) of every reached secondary ahead of its main."""
    out = []
    for r in rows:
        eff = r.observed(True)
        if eff is None:
            continue
        (wm, dm), (ws, ds) = fp[r.main_shape], fp[r.sec_shape]
        dx, dy = r.sec_x - r.main_x, r.sec_y - r.main_y
        if r.action == "tap":
            sign = 1.0 if r.arm == "right" else -1.0
            along, across, half_sum, long_half = dx * sign, abs(dy), (dm + ds) / 2, max(dm, ds) / 2
            width = (wm + ws) / 2
            main_moved, sec_moved = eff["displX_main"] * sign, eff["displX_sec"] * sign
        else:
            along, across, half_sum, long_half = dy, abs(dx), (wm + ws) / 2, max(wm, ws) / 2
            width = (dm + ds) / 2
            main_moved, sec_moved = eff["displY_main"], eff["displY_sec"]
        if along <= 0 or across >= half_sum or main_moved <= along - width:
            continue  # behind the main, beside its path, or never reached
        if "lbar" in (r.main_shape, r.sec_shape):
            kind = "bar"
        else:
            kind = "face" if across < long_half else "corner"
        out.append((r.action, kind, along + sec_moved - main_moved - width))
    return out


def paddle_spans() -> dict[str, tuple[float, float]]:
    text = TRANSITION_DC.read_text()
    return {m[0]: (float(m[1]), float(m[2]))
            for m in re.findall(r"^paddle_span\((\w+), (-?[\d.]+), (-?[\d.]+)\)\.", text, re.M)}


def swept(rows, fp, spans) -> list[tuple[bool, float, float]]:
    """(moved > 1.5 cm, final y minus the paddle-line centre, x displacement away from the object) of
    every object beside a push whose paddle's end passed it."""
    out = []
    for r in rows:
        eff = r.observed(True)
        if eff is None or r.action != "push":
            continue
        (wm, dm), (ws, ds) = fp[r.main_shape], fp[r.sec_shape]
        lo, hi = spans[r.arm]
        xm, ym, xs, ys = r.main_x, r.main_y, r.sec_x, r.sec_y
        in_travel = ys + ds / 2 > ym - dm / 2 - 4 and ys - ds / 2 < ym - dm / 2 - 2 + r.param
        left = lo < -wm / 2 and xs + ws / 2 > xm + lo and xs - ws / 2 < xm - wm / 2
        right = hi > wm / 2 and xs - ws / 2 < xm + hi and xs + ws / 2 > xm + wm / 2
        ahead = ys > ym and abs(xs - xm) < max(wm, ws) / 2 and "lbar" not in (r.main_shape, r.sec_shape)
        if not in_travel or not (left or right) or ahead:
            continue
        line = ym + eff["displY_main"] - dm / 2 + ds / 2  # its centre with its back face at the paddle's end
        if line <= ys:
            continue  # the paddle's end stopped short of its back face
        away = eff["displX_sec"] * (1.0 if xs > xm else -1.0)
        out.append((bool(np.hypot(eff["displX_sec"], eff["displY_sec"]) > 1.5), ys + eff["displY_sec"] - line, away))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="*", default=["data/exploration1200.csv"])
    args = ap.parse_args(argv)
    fp = footprints()
    rows = [r for path in args.csv for r in read_exploration_csv(path)]
    by = defaultdict(list)
    for action, kind, gap in contacts(rows, fp):
        by[(action, kind)].append(gap)
        by[("all", kind)].append(gap)
    print(f"{len(rows)} rows of {', '.join(args.csv)}; final face gap along the stroke, cm (true effects)")
    print(f"| action | contact | n | passed (gap < -{PASSED_CM:g}) | within 0.5 cm of touching | "
          "gap 10% | median | 90% |")
    print("|---|---|---|---|---|---|---|---|")
    for action in ("tap", "push", "all"):
        for kind in ("face", "corner", "bar"):
            g = np.array(by.get((action, kind), []))
            if not g.size:
                continue
            p10, p50, p90 = np.percentile(g, [10, 50, 90])
            print(f"| {action} | {kind} | {g.size} | {int((g < -PASSED_CM).sum())} | "
                  f"{int((np.abs(g) <= 0.5).sum())} | {p10:.2f} | {p50:.2f} | {p90:.2f} |")
    sw = swept(rows, fp, paddle_spans())
    moved = np.array([m for m, _, _ in sw])
    end = np.array([e for _, e, _ in sw])
    aside = np.array([a for _, _, a in sw])
    print()
    print("Beside a push, passed by the paddle's end: final y minus where its back face is level with it, cm")
    print("| n | moved (> 1.5 cm) | mean | sd | 10% | median | 90% | aside: mean | sd |")
    print("|---|---|---|---|---|---|---|---|---|")
    if sw:
        p10, p50, p90 = np.percentile(end, [10, 50, 90])
        print(f"| {len(sw)} | {int(moved.sum())} | {end.mean():.2f} | {end.std():.2f} | {p10:.2f} | {p50:.2f} | "
              f"{p90:.2f} | {aside.mean():.2f} | {aside.std():.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
