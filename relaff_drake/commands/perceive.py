"""relaff perceive SCENE.json [--json] [--save-images DIR]: render both eyes, run stereo perception,
and print each object's perceived shape and position next to the truth (table frame, cm).

The station (diagrams/station.py) is built for the scene with its cameras on; ``--rig`` renders the
same eyes over a bare table instead (no robot: faster, and what the perception tests use).
"""

from __future__ import annotations

import json
import math
import sys

from relaff_drake.errors import UserError


def add_arguments(parser) -> None:
    parser.add_argument("scene", help="scene file (JSON, docs/scene-format.md)")
    parser.add_argument("--json", action="store_true",
                        help='print {"objects": [{"id", "shape_true", "shape_seen", "x_true", "y_true", '
                             '"x_seen", "y_seen", "size_seen", "flags"}]}')
    parser.add_argument("--save-images", metavar="DIR",
                        help="write left.png, right.png, segmentation.png, disparity.png with the detections")
    parser.add_argument("--rig", action="store_true",
                        help="render with the bare camera rig (table, objects, eyes) instead of the station")


def render(scene, use_station: bool = True):
    """Both eyes' RGB images of ``scene`` and the eyes as perception knows them.

    Returns:
        (left_rgb, right_rgb, rig): uint8 (H, W, 3) images and a perception.camera.StereoRig.
    """
    import numpy as np

    from diagrams import cameras

    if not use_station:
        from diagrams import camera_rig

        im = camera_rig.render(scene)
        return im.left_rgb, im.right_rgb, im.rig
    try:
        from diagrams.station import MakeStation, StationScenario
    except ImportError as e:
        raise UserError(f"the station cannot be built here ({e}); --rig renders without the robot") from None

    diagram = MakeStation(StationScenario(scene, cameras=True))
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    rig = cameras.stereo_rig(plant, plant.GetMyContextFromRoot(context))
    left, right = (np.array(diagram.GetOutputPort(f"{eye}.color_image").Eval(context).data[:, :, :3])
                   for eye in cameras.EYE_NAMES)
    return left, right, rig


def _round(v, n=2):
    return None if v is None else round(float(v), n)


def rows(scene, result) -> list[dict]:
    """One row per scene object: truth next to what was seen (the --json schema)."""
    out = []
    for o in scene.objects:
        seen = result.object(o.id)
        out.append({
            "id": o.id, "shape_true": o.shape, "shape_seen": seen.shape,
            "x_true": _round(o.x), "y_true": _round(o.y),
            "x_seen": _round(seen.x), "y_seen": _round(seen.y),
            "size_seen": _round(seen.size_cm), "flags": list(seen.flags),
        })
    return out


def run(args) -> int:
    from relaff_drake.scene import load_scene

    scene = load_scene(args.scene)
    from perception.pipeline import StereoPerceiver

    left, right, rig = render(scene, use_station=not args.rig)
    colours = {o.id: o.color for o in scene.objects}
    try:
        perceiver = StereoPerceiver(rig, colours)
    except ValueError as e:
        raise UserError(f"{args.scene}: {e}") from None
    result = perceiver.perceive(left, right)
    table = rows(scene, result)

    if args.save_images:
        from perception.draw import save_images

        try:
            paths = save_images(args.save_images, left, right, result, rig, colours)
        except OSError as e:
            raise UserError(f"--save-images {args.save_images}: {e}") from None
        if not args.json:
            print("wrote " + ", ".join(str(p) for p in paths))

    if args.json:
        json.dump({"objects": table}, sys.stdout, indent=2)
        print()
        return 0
    print(f"{'id':<10} {'shape true':<10} {'seen':<7} {'x true':>7} {'y true':>7} {'x seen':>7} "
          f"{'y seen':>7} {'err cm':>6} {'size':>6}  flags")
    for r in table:
        err = ("" if r["x_seen"] is None
               else f"{math.hypot(r['x_seen'] - r['x_true'], r['y_seen'] - r['y_true']):.2f}")
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        print(f"{r['id']:<10} {r['shape_true']:<10} {r['shape_seen'] or '-':<7} {fmt(r['x_true']):>7} "
              f"{fmt(r['y_true']):>7} {fmt(r['x_seen']):>7} {fmt(r['y_seen']):>7} {err:>6} "
              f"{fmt(r['size_seen']):>6}  {','.join(r['flags'])}")
    t = result.timings_ms
    print("perception ms: " + ", ".join(f"{k} {v:.1f}" for k, v in t.items()))
    return 0
