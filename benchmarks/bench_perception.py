"""Benchmark of stereo perception (issue 3) over random scenes rendered by the camera rig.

    .venv/bin/python benchmarks/bench_perception.py [--scenes 200] [--seed 0] [--noise 0] [--repeat 1]
                                                    [--json out.json]

Scenes hold 2-6 catalogue objects at random valid poses (relaff_drake/scene.py validates them):
most in the paper's workspace (x in [-30, 30], y in [20, 60] cm, yaw in [-25, 25] degrees), one in
ten anywhere on the table, so that some are cut by the image border. Each object is put in one
category from the ground truth (label images and the true silhouette, read only here):

    clean      wholly in both images and covered by nothing
    occluded   in both images, 3-90% of its silhouette covered by other objects in some eye
    border     its true silhouette leaves an image in some eye
    hidden     nothing (or < 10% of it) visible in either eye

and the table gives the table-plane centre error (median, 95th percentile, share within the paper's
+-2 cm), the paper's triangulated-centroid error for comparison, shape accuracy (from the size
alone, and after the box fit), the size error against the object's expected paper size, how often
each category was flagged, the perceived yaw's error (which the executor acts on), and the time
per frame of each stage.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from diagrams import camera_rig  # noqa: E402
from perception.box_fit import box_corners_W, silhouette  # noqa: E402
from perception.pipeline import StereoPerceiver, expected_size_cm  # noqa: E402
from relaff_drake.catalogue import CATALOGUE, TABLE_X_CM, TABLE_Y_CM  # noqa: E402
from relaff_drake.frames import world_to_table_point  # noqa: E402
from relaff_drake.scene import SceneError, parse_scene  # noqa: E402

WORKSPACE_X = (-30.0, 30.0)
WORKSPACE_Y = (20.0, 60.0)
YAW_DEG = 25.0


def random_scene(rng: np.random.Generator, n: int, index: int):
    """A valid scene of ``n`` random catalogue objects (rejection sampling on overlaps)."""
    models = list(CATALOGUE)
    for _ in range(200):
        objs = []
        for i in range(n):
            wide = rng.random() < 0.1
            xr = (TABLE_X_CM[0] + 3, TABLE_X_CM[1] - 3) if wide else WORKSPACE_X
            yr = (TABLE_Y_CM[0] + 4, TABLE_Y_CM[1] - 4) if wide else WORKSPACE_Y
            objs.append({"id": f"o{i + 1}", "model": str(rng.choice(models)),
                         "x": round(float(rng.uniform(*xr)), 2), "y": round(float(rng.uniform(*yr)), 2),
                         "yaw_deg": round(float(rng.uniform(-YAW_DEG, YAW_DEG)), 1)})
        try:
            return parse_scene({"objects": objs}, f"scene[{index}]")
        except SceneError:
            continue
    raise RuntimeError(f"no valid scene of {n} objects in 200 tries")


def true_category(o, images) -> tuple[str, float]:
    """(category, covered fraction) of scene object ``o`` from the ground truth."""
    cut, covered, visible = False, 0.0, 0
    for cam, label in ((images.rig.left, images.left_label), (images.rig.right, images.right_label)):
        poly = silhouette(cam, box_corners_W(o.x, o.y, o.yaw_deg, o.size_cm))
        if not cam.in_image(poly).all():
            cut = True
        # The silhouette's area in the image (clipped to it) against the pixels that show the object.
        inside = _clip_area(poly, cam.width, cam.height)
        seen = int((label == images.labels[o.id]).sum())
        visible = max(visible, seen)
        covered = max(covered, 1.0 - seen / max(inside, 1.0))
    if visible < 10 or covered > 0.9:
        return "hidden", covered
    if cut:
        return "border", covered
    if covered > 0.03:
        return "occluded", covered
    return "clean", covered


def _clip_area(poly: np.ndarray, width: int, height: int) -> float:
    """Area (px^2) of a convex polygon clipped to the image rectangle (Sutherland-Hodgman)."""
    pts = [tuple(p) for p in poly]
    for axis, bound, keep_less in ((0, -0.5, False), (0, width - 0.5, True), (1, -0.5, False), (1, height - 0.5, True)):
        out = []
        for i, p in enumerate(pts):
            q = pts[(i + 1) % len(pts)]
            pin = p[axis] <= bound if keep_less else p[axis] >= bound
            qin = q[axis] <= bound if keep_less else q[axis] >= bound
            if pin:
                out.append(p)
            if pin != qin:
                t = (bound - p[axis]) / (q[axis] - p[axis])
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
        pts = out
        if not pts:
            return 0.0
    a = np.array(pts)
    return float(abs(np.sum(a[:, 0] * np.roll(a[:, 1], -1) - np.roll(a[:, 0], -1) * a[:, 1])) / 2.0)


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the per-object records here")
    ap.add_argument("--repeat", type=int, default=1,
                    help="perceive each frame this many times and keep the fastest (a shared machine)")
    ap.add_argument("--disparity-scale", type=float, default=0.5,
                    help="SGBM image downscaling (1.0: full resolution)")
    ap.add_argument("--noise", type=float, default=0.0,
                    help="add Gaussian noise of this standard deviation (grey levels) to both images")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    noise_rng = np.random.default_rng(args.seed + 1)
    records, timings, cpu, render_s, evaluations = [], [], [], [], []
    load_before = os.getloadavg()[0]
    for k in range(args.scenes):
        scene = random_scene(rng, int(rng.integers(2, 7)), k)
        t0 = time.perf_counter()
        images = camera_rig.render(scene)
        render_s.append(time.perf_counter() - t0)
        left, right = images.left_rgb, images.right_rgb
        if args.noise > 0:
            left, right = (np.clip(im + noise_rng.normal(0, args.noise, im.shape), 0, 255).astype(np.uint8)
                           for im in (left, right))
        perceiver = StereoPerceiver(images.rig, {o.id: o.color for o in scene.objects},
                                    disparity_scale=args.disparity_scale)
        runs = [perceiver.perceive(left, right) for _ in range(max(1, args.repeat))]
        result = runs[0]
        evaluations.append(sum(f.evaluations for fits in result.candidates.values() for _, f in fits))
        timings.append(min((r.timings_ms for r in runs), key=lambda t: t["total"]))
        cpu.append(min((r.cpu_ms for r in runs), key=lambda t: t["total"]))
        for o in scene.objects:
            seen = result.object(o.id)
            cat, covered = true_category(o, images)
            rec = {"scene": k, "id": o.id, "model": o.model, "shape": o.shape, "x": o.x, "y": o.y,
                   "yaw": o.yaw_deg, "category": cat, "covered": round(covered, 3),
                   "shape_seen": seen.shape, "model_seen": seen.model, "size_seen": seen.size_cm,
                   "shape_from_size": result.size_shape.get(o.id), "flags": list(seen.flags),
                   "sigma": seen.sigma_cm, "err": None, "dx": None, "dy": None, "centroid_err": None}
            if seen.x is not None:
                rec.update(dx=seen.x - o.x, dy=seen.y - o.y, err=math.hypot(seen.x - o.x, seen.y - o.y))
            if seen.yaw_deg is not None:  # a box's yaw is defined modulo 180 degrees
                rec["yaw_err"] = abs((seen.yaw_deg - o.yaw_deg + 90.0) % 180.0 - 90.0)
            if o.id in result.centroid_W:
                c = world_to_table_point(result.centroid_W[o.id])
                rec["centroid_err"] = math.hypot(c[0] - o.x, c[1] - o.y)
                rec["centroid_dxy"] = [float(c[0] - o.x), float(c[1] - o.y)]
            records.append(rec)
        if (k + 1) % 25 == 0:
            print(f"  {k + 1}/{args.scenes} scenes", file=sys.stderr)

    print(f"# stereo perception: {args.scenes} scenes (seed {args.seed}), {len(records)} objects, "
          f"640 x 480, camera rig, image noise sigma {args.noise:g}, SGBM at scale "
          f"{args.disparity_scale:g}, times: fastest of {args.repeat}\n")
    print("| objects | n | centre err median cm | p95 cm | within 2 cm | mean dx, dy cm | "
          "centroid err median (paper) | shape right | flagged (clean: any flag; else its own) | missing |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for cat in ("clean", "occluded", "border", "hidden"):
        rs = [r for r in records if r["category"] == cat]
        if not rs:
            continue
        errs = [r["err"] for r in rs if r["err"] is not None]
        cen = [r["centroid_err"] for r in rs if r["centroid_err"] is not None]
        dx = np.mean([r["dx"] for r in rs if r["dx"] is not None]) if errs else float("nan")
        dy = np.mean([r["dy"] for r in rs if r["dy"] is not None]) if errs else float("nan")
        shape_ok = np.mean([r["shape_seen"] == r["shape"] for r in rs])
        own_flag = {"occluded": "occluded", "border": "border", "hidden": "missing"}.get(cat)
        # clean: any flag (a false alarm); otherwise the category's own flag
        flagged = np.mean([bool(r["flags"]) if own_flag is None else own_flag in r["flags"] for r in rs])
        missing = np.mean([r["err"] is None for r in rs])
        within = np.mean([e <= 2.0 for e in errs]) if errs else float("nan")
        print(f"| {cat} | {len(rs)} | {pct(errs, 50):.3f} | {pct(errs, 95):.3f} | {100 * within:.1f}% | "
              f"{dx:+.3f}, {dy:+.3f} | {pct(cen, 50):.2f} | {100 * shape_ok:.1f}% | {100 * flagged:.0f}% | "
              f"{100 * missing:.0f}% |")

    # The executor acts on the perceived yaw (planning/planner_system.object_belief): how far off it is.
    print("\n| objects | n with a yaw | yaw err median deg | p95 | max | beyond 3 deg |\n|---|---|---|---|---|---|")
    for cat in ("clean", "occluded", "border"):
        yaw_errs = [r["yaw_err"] for r in records if r["category"] == cat and r.get("yaw_err") is not None]
        if yaw_errs:
            print(f"| {cat} | {len(yaw_errs)} | {pct(yaw_errs, 50):.2f} | {pct(yaw_errs, 95):.2f} | "
                  f"{max(yaw_errs):.1f} | {100 * np.mean([e > 3.0 for e in yaw_errs]):.1f}% |")

    clean = [r for r in records if r["category"] == "clean"]
    size_err = [r["size_seen"] - expected_size_cm(r["model"]) for r in clean if r["size_seen"] is not None]
    by_size = np.mean([r["shape_from_size"] == r["shape"] for r in clean]) if clean else float("nan")
    model_ok = np.mean([r["model_seen"] == r["model"] for r in clean]) if clean else float("nan")
    within_2sigma = np.mean([r["err"] <= 2 * r["sigma"] for r in clean if r["err"] is not None]) if clean else float("nan")
    print(f"\nclean objects: size error (seen - expected paper size) median {pct(size_err, 50):+.2f} cm, "
          f"|error| p95 {pct(np.abs(size_err), 95):.2f} cm; shape from the size alone right "
          f"{100 * by_size:.1f}%; catalogue model right {100 * model_ok:.1f}%; error within 2 sigma "
          f"{100 * within_2sigma:.1f}%")
    false_flags = np.mean([bool(set(r["flags"]) - {"poor_fit"}) for r in clean]) if clean else float("nan")
    print(f"clean objects with a flag other than poor_fit: {100 * false_flags:.1f}%")

    print("\n| stage (ms per frame pair) | wall mean | wall p95 | CPU mean | CPU p95 | CPU max |\n"
          "|---|---|---|---|---|---|")
    for stage in ("segment", "disparity", "triangulate", "fit", "total"):
        v, c = [t[stage] for t in timings], [t[stage] for t in cpu]
        print(f"| {stage} | {np.mean(v):.1f} | {pct(v, 95):.1f} | {np.mean(c):.1f} | {pct(c, 95):.1f} | "
              f"{np.max(c):.1f} |")
    n_obj = [len({r["id"] for r in records if r["scene"] == k}) for k in range(args.scenes)]
    for n in (2, 6):
        c = [t["total"] for t, m in zip(cpu, n_obj) if m == n]
        if c:
            print(f"| total, {n} objects | | | {np.mean(c):.1f} | {pct(c, 95):.1f} | {np.max(c):.1f} |")
    print(f"| (render both eyes incl. building the rig) | {1e3 * np.mean(render_s):.0f} | "
          f"{1e3 * pct(render_s, 95):.0f} | {1e3 * np.max(render_s):.0f} |")
    print(f"\nbox fit work: {np.sum(evaluations) / len(records):.1f} batched residual evaluations per object "
          "(a load-free measure of the fit's cost)")
    print(f"load average (1 min) at start {load_before:.2f}, at end {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores; CPU time counts every thread of the process")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
