"""`relaff demo`: the closed loop on the shipped three-object scene (models/scenes/demo.json), goal 2
(every sprism to the left of every bprism), with the robot's eyes (stereo perception). It prints the
Meshcat URL to watch it live, every step, and saves a standalone replay to the file it names."""

from __future__ import annotations

from pathlib import Path

DEMO_SCENE = Path(__file__).resolve().parents[2] / "models" / "scenes" / "demo.json"
DEMO_GOAL = 2
DEFAULT_REPLAY = "relaff_demo.html"


def add_arguments(parser) -> None:
    parser.add_argument("--record", metavar="FILE.html", default=DEFAULT_REPLAY,
                        help=f"where to save the replay (default ./{DEFAULT_REPLAY})")
    parser.add_argument("--perception", choices=("stereo", "truth"), default="stereo",
                        help="stereo: the robot's eyes (default); truth: the true poses")
    parser.add_argument("--model", metavar="M.dc", help="the affordance program (default models/affordances/default.dc)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    parser.add_argument("--serve", action="store_true", help="keep serving Meshcat after the run until Ctrl-C")


def run(args) -> int:
    from planning.goals import check_goal, load_goal
    from relaff_drake.commands import run as run_command
    from relaff_drake.scene import load_scene

    scene = load_scene(DEMO_SCENE)
    goal = load_goal(DEMO_GOAL)
    check_goal(goal, scene)

    from pydrake.geometry import Meshcat

    from diagrams.closed_loop import LoopOptions, run_loop
    from planning.domain import model_path
    from relaff_drake.commands._meshcat import serve_until_interrupted
    from relaff_drake.commands._output import prepare_output

    model_path(args.model)
    record = prepare_output(args.record, "--record").resolve()  # the replay is written after the loop
    meshcat = Meshcat()
    print(f"relaff demo: {scene.name}\n  scene {DEMO_SCENE}\n  watch it live: {meshcat.web_url()}", flush=True)
    result = run_loop(scene, goal, LoopOptions(perception=args.perception, seed=args.seed, model=args.model),
                      meshcat=meshcat, record_html=str(record),
                      on_step=lambda step: print(run_command.format_step(step), flush=True))
    print(run_command.format_end(result))
    print(f"replay saved to {record} (open it in a browser; it works offline)")
    if args.serve:
        serve_until_interrupted()
    return 0
