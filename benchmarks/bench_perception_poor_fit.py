"""Benchmark of stereo perception on the physics loop's own frames (issue 7: perception's poor fits).

    .venv/bin/python benchmarks/bench_perception_poor_fit.py [--cases FILE] [--baseline DIR] [--json OUT]
    .venv/bin/python benchmarks/bench_perception_poor_fit.py --capture SCENES.json --episodes 6,23
                                                             [--seed-from EPISODES.jsonl] --out FILE

The cases are frames the closed loop (diagrams/closed_loop.py, physics and stereo perception)
perceived: the whole plant's positions at each belief update (robot and objects, full 6-DoF poses)
with the scene. Each case is rebuilt in the station at those positions, both eyes rendered, and the
perception pipeline run on them; the truth is read from the plant. Objects fall in categories by
their true tilt (the angle between the body's z axis and the world's):

    toppled   tilt > 60 degrees: a prism knocked over, lying on a side
    leaning   5-60 degrees: resting on a neighbour or on the hand
    upright   below 5 degrees (the frames without any tilted object give the normal set)

and the table gives the centre error (median, p90, max), the share within the paper's +-2 cm, how
often the error exceeds 2 sigma (sigma: the reported one), the median sigma, the share flagged
poor_fit, and the share whose catalogue model is right. With ``--baseline DIR`` (a directory holding
an older ``perception`` package, e.g. ``git archive COMMIT perception | tar -x -C DIR``) the same
cases also run through that package in a subprocess and its table is printed first.

``--capture`` makes the cases: it runs the closed loop on the named scenes (each with its seed from
the committed evaluation's episode record) and records the plant at every belief update, reading the
plant where the loop's own monitor reads the true poses.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
if "--perception-from" in sys.argv:  # the baseline's subprocess: its perception package goes first
    sys.path.insert(0, str(Path(sys.argv[sys.argv.index("--perception-from") + 1]).resolve()))

DEFAULT_CASES = ROOT / "benchmarks" / "bench_perception_poor_fit_cases.json"
CATEGORIES = ("toppled", "leaning", "upright")
TILTED_DEG = 5.0
TOPPLED_DEG = 60.0


def tilt_deg(R: np.ndarray) -> float:
    """Angle (degrees) between a body's z axis and the world's."""
    return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))


def category(tilt: float) -> str:
    return "toppled" if tilt > TOPPLED_DEG else "leaning" if tilt > TILTED_DEG else "upright"


# -- capture -------------------------------------------------------------------------------------
def capture(scenes_path: str, episodes: list[int], seeds_path: str, out: str) -> None:
    """Run the physics loop on ``episodes`` (indices into the scene list) and write the cases."""
    import diagrams.station as station
    from diagrams.closed_loop import LoopOptions, run_loop
    from planning.goals import load_goal
    from relaff_drake.scene import load_scene_list

    scenes = load_scene_list(scenes_path)
    seeds = {}
    for line in Path(seeds_path).read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            seeds[r["scene_index"]] = r["seed"]
    cases = []
    read_poses = station.object_poses_cm

    for index in episodes:
        if index not in seeds or not 0 <= index < len(scenes):
            raise SystemExit(f"--episodes: no scene {index} with a seed in {seeds_path}")
        frames: list[list[float]] = []

        def recording(plant, plant_context, ids=None, _frames=frames):
            # The loop's monitor reads the true poses once per belief update: keep the plant there.
            _frames.append([round(float(v), 6) for v in plant.GetPositions(plant_context)])
            return read_poses(plant, plant_context, ids)

        station.object_poses_cm = recording
        try:
            scene = scenes[index]
            goal = scene.goal
            run_loop(scene, load_goal(goal), LoopOptions(perception="stereo", max_actions=4, seed=seeds[index]))
        finally:
            station.object_poses_cm = read_poses
        # The first read is the loop's initial poses and the last its final ones; between them, one
        # read per belief update (run_loop's monitor).
        for k, q in enumerate(frames[1:-1]):
            cases.append({"episode": index, "frame": k, "scene": scene.to_dict(), "q": q})
        print(f"episode {index}: {len(frames) - 2} frames", flush=True)
    Path(out).write_text(json.dumps({"scenes": scenes_path, "cases": cases}) + "\n")
    print(f"wrote {len(cases)} cases to {out}")


# -- measure -------------------------------------------------------------------------------------
def render_case(case: dict):
    """The station rebuilt at the case's plant positions: (left, right, rig, truth by id)."""
    from diagrams import cameras
    from diagrams.station import MakeStation, StationScenario
    from relaff_drake.frames import world_to_table_point
    from relaff_drake.scene import parse_scene

    scene = parse_scene(case["scene"], f"case {case['episode']}/{case['frame']}")
    diagram = MakeStation(StationScenario(scene, cameras=True))
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, np.asarray(case["q"], float))
    rig = cameras.stereo_rig(plant, plant_context)
    left, right = (np.array(diagram.GetOutputPort(f"{eye}.color_image").Eval(context).data[:, :, :3])
                   for eye in cameras.EYE_NAMES)
    truth = {}
    for o in scene.objects:
        X = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("body", plant.GetModelInstanceByName(o.id)))
        t = world_to_table_point(X.translation())
        truth[o.id] = {"x": float(t[0]), "y": float(t[1]), "tilt": tilt_deg(X.rotation().matrix()),
                       "model": o.model}
    return scene, left, right, rig, truth


def measure(cases: list[dict]) -> list[dict]:
    """One row per object of every case: truth, what was seen, and the time of the frame."""
    from perception.pipeline import StereoPerceiver

    rows = []
    for case in cases:
        scene, left, right, rig, truth = render_case(case)
        perceiver = StereoPerceiver(rig, {o.id: o.color for o in scene.objects})
        t0 = time.process_time()
        result = perceiver.perceive(left, right)
        cpu_ms = (time.process_time() - t0) * 1e3
        # The box fits' batched residual evaluations: the fitting work, free of the machine's load.
        evaluations = sum(f.evaluations for fits in result.candidates.values() for _, f in fits)
        frame_tilted = any(v["tilt"] > TILTED_DEG for v in truth.values())
        for o in result.objects:
            tr = truth[o.id]
            rows.append({"episode": case["episode"], "frame": case["frame"], "id": o.id,
                         "category": category(tr["tilt"]), "frame_tilted": frame_tilted,
                         "tilt": tr["tilt"], "model_true": tr["model"], "model_seen": o.model,
                         "x_true": tr["x"], "y_true": tr["y"], "x_seen": o.x, "y_seen": o.y,
                         "sigma": o.sigma_cm, "flags": list(o.flags), "frame_cpu_ms": cpu_ms,
                         "frame_evaluations": evaluations})
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """The table's rows: the three categories, and the upright objects of frames with no tilted one."""
    groups = [(c, [r for r in rows if r["category"] == c]) for c in CATEGORIES]
    groups.append(("upright, frame without tilt", [r for r in rows if not r["frame_tilted"]]))
    out = []
    for name, rs in groups:
        seen = [r for r in rs if r["x_seen"] is not None]
        err = np.array([np.hypot(r["x_seen"] - r["x_true"], r["y_seen"] - r["y_true"]) for r in seen])
        sig = np.array([r["sigma"] for r in seen])
        out.append({
            "category": name, "n": len(rs), "missing": len(rs) - len(seen),
            "median_cm": float(np.median(err)) if len(err) else None,
            "p90_cm": float(np.percentile(err, 90)) if len(err) else None,
            "max_cm": float(err.max()) if len(err) else None,
            "within_2cm": float(np.mean(err <= 2.0)) if len(err) else None,
            "over_2sigma": float(np.mean(err > 2.0 * sig)) if len(err) else None,
            "over_2sigma_and_2cm": float(np.mean((err > 2.0 * sig) & (err > 2.0))) if len(err) else None,
            "median_sigma": float(np.median(sig)) if len(sig) else None,
            "poor_fit": float(np.mean(["poor_fit" in r["flags"] for r in seen])) if seen else None,
            "model_right": float(np.mean([r["model_seen"] == r["model_true"] for r in seen])) if seen else None,
        })
    return out


def print_table(title: str, summary: list[dict], rows: list[dict]) -> None:
    def num(v):
        return "-" if v is None else f"{v:.2f}"

    def pct(v):
        return "-" if v is None else f"{100 * v:.1f}%"

    print(f"\n{title}")
    print("| objects | n | median cm | p90 cm | max cm | within ±2 cm | err > 2σ | err > 2σ and > 2 cm "
          "| median σ cm | poor_fit | model right |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        print(f"| {s['category']} | {s['n']} | {num(s['median_cm'])} | {num(s['p90_cm'])} | {num(s['max_cm'])} | "
              f"{pct(s['within_2cm'])} | {pct(s['over_2sigma'])} | {pct(s['over_2sigma_and_2cm'])} | "
              f"{num(s['median_sigma'])} | {pct(s['poor_fit'])} | {pct(s['model_right'])} |")
    frames = {(r["episode"], r["frame"]): r for r in rows}
    for what, key in (("CPU ms", "frame_cpu_ms"), ("box-fit evaluations", "frame_evaluations")):
        tilted = [r[key] for r in frames.values() if r["frame_tilted"]]
        plain = [r[key] for r in frames.values() if not r["frame_tilted"]]
        def stats(v):
            return f"mean {np.mean(v):.1f}, median {np.median(v):.1f} ({len(v)})" if v else "-"

        print(f"perception {what} per frame pair: all {stats([r[key] for r in frames.values()])}; "
              f"frames with a tilted object {stats(tilted)}; others {stats(plain)}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=str(DEFAULT_CASES))
    p.add_argument("--baseline", metavar="DIR", help="a directory holding an older perception package")
    p.add_argument("--json", metavar="OUT", help="write the rows and the summary")
    p.add_argument("--perception-from", metavar="DIR", help=argparse.SUPPRESS)
    p.add_argument("--capture", metavar="SCENES", help="make cases from these scenes instead (see above)")
    p.add_argument("--episodes", default="", help="with --capture: scene indices, comma-separated")
    p.add_argument("--seed-from", default=str(ROOT / "eval" / "physics" / "episodes.jsonl"),
                   help="with --capture: the episode records holding each scene's seed")
    p.add_argument("--out", default=str(DEFAULT_CASES), help="with --capture: the cases file to write")
    args = p.parse_args(argv)

    if args.capture:
        capture(args.capture, [int(v) for v in args.episodes.split(",") if v.strip()], args.seed_from, args.out)
        return 0

    data = json.loads(Path(args.cases).read_text())
    cases = data["cases"]
    if args.baseline:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "baseline.json"
            subprocess.run([sys.executable, __file__, "--cases", args.cases, "--json", str(out),
                            "--perception-from", args.baseline], check=True, stdout=subprocess.DEVNULL)
            base = json.loads(out.read_text())
        print_table(f"baseline ({args.baseline}):", base["summary"], base["rows"])

    import perception

    rows = measure(cases)
    summary = summarise(rows)
    print_table(f"this tree ({Path(perception.__file__).parent}):", summary, rows)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "summary": summary}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
