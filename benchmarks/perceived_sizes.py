"""How often stereo perception's centre and the paper's size miss the ±2 cm of the perceptual criterion.

    .venv/bin/python benchmarks/perceived_sizes.py eval/paper.json [--objects 2 3 6] [--scenes 40] [--rig]

The paper's perceptual skills success (section 6.3, Table 8) asks every perceived centre and size
of an episode to be within ±2 cm of the truth. This renders the start configuration of the first
``--scenes`` scenes of the list with each number of objects, in the station (the robot in view,
as the closed loop sees it; ``--rig``: the bare camera rig of the perception tests), runs stereo
perception once (perception.pipeline.StereoPerceiver, as `relaff perceive`), and tables, per number
of objects: how often the shape was right, the sightings whose table-plane centre or paper size
(perception/size_shape.py, against perception.pipeline.expected_size_cm of the true model, as
diagrams/closed_loop.py judges it) is more than 2 cm off, and the median size error and its 5-95%
range. An episode makes several sightings of every object (one per snapshot), so a per-sighting
miss rate q leaves roughly (1 - q) ** sightings of episodes within the criterion.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from perception.pipeline import StereoPerceiver, expected_size_cm  # noqa: E402
from relaff_drake.commands.perceive import render  # noqa: E402
from relaff_drake.evaluation.criteria import PERCEPTION_TOLERANCE_CM  # noqa: E402
from relaff_drake.scene import load_scene_list  # noqa: E402


def sightings(scene, use_station: bool) -> list[dict]:
    """One perception of the scene's start: per object, the centre error and the size error (cm)."""
    left, right, rig = render(scene, use_station=use_station)
    result = StereoPerceiver(rig, {o.id: o.color for o in scene.objects}).perceive(left, right)
    out = []
    for o in scene.objects:
        seen = result.object(o.id)
        if seen.x is None:  # not seen: the criterion judges only what was perceived
            continue
        size_err = None if seen.size_cm is None else seen.size_cm - expected_size_cm(o.model)
        out.append({"shape_right": seen.shape == o.shape, "size_err": size_err,
                    "centre_err": max(abs(seen.x - o.x), abs(seen.y - o.y)), "occluded": "occluded" in seen.flags})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenes", help="a scene list (JSON array of scenes, docs/scene-format.md)")
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 3, 6])
    ap.add_argument("--scenes", dest="n_scenes", type=int, default=40, help="scenes per number of objects")
    ap.add_argument("--rig", action="store_true", help="the bare camera rig instead of the station")
    a = ap.parse_args(argv)
    scenes = load_scene_list(a.scenes)
    tol = PERCEPTION_TOLERANCE_CM
    t0 = time.perf_counter()
    print(f"{a.scenes}, start configurations, {'camera rig' if a.rig else 'station'}, ±{tol:g} cm\n")
    print("| objects | scenes | sightings | occluded | shape right | centre off | size off | size off, occluded | "
          "size error median (cm) | size error 5-95% (cm) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in a.objects:
        chosen = [s for s in scenes if len(s.objects) == n][:a.n_scenes]
        rows = [r for s in chosen for r in sightings(s, not a.rig)]
        if not rows:
            print(f"| {n} | {len(chosen)} | 0 | - | - | - | - | - | - | - |")
            continue
        sized = [r for r in rows if r["size_err"] is not None]
        errs = np.array([r["size_err"] for r in sized])
        occ = [r for r in sized if r["occluded"]]
        pct = lambda k, m: f"{100 * k / m:.1f}%" if m else "-"  # noqa: E731
        print(f"| {n} | {len(chosen)} | {len(rows)} | {pct(sum(r['occluded'] for r in rows), len(rows))} | "
              f"{pct(sum(r['shape_right'] for r in rows), len(rows))} | "
              f"{pct(sum(r['centre_err'] > tol for r in rows), len(rows))} | "
              f"{pct(int(np.sum(np.abs(errs) > tol)), len(sized))} | "
              f"{pct(sum(abs(r['size_err']) > tol for r in occ), len(occ))} | "
              f"{statistics.median(errs):+.2f} | {np.percentile(errs, 5):+.1f} .. {np.percentile(errs, 95):+.1f} |")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
