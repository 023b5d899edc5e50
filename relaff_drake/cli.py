"""The `relaff` command line. Each subcommand lives in its own module under relaff_drake/commands/
and is imported only when used, so `relaff query` never pays for importing Drake.

A command module defines ``add_arguments(parser)`` and ``run(args) -> int``. A UserError raised
anywhere becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from relaff_drake.errors import UserError

# name -> (module, one-line help). Add a command by adding a line here and a module.
COMMANDS: dict[str, tuple[str, str]] = {
    "query": ("relaff_drake.commands.query", "probability of a body (or expectation) under a DC program, given evidence"),
    "rollout": ("relaff_drake.commands.rollout", "probability of a body after a sequence of actions from the :0 prior"),
    "scenes": ("relaff_drake.commands.scenes", "write a scene list of starting configurations for the evaluation"),
    "eval": ("relaff_drake.commands.eval", "run the closed loop on a scene list: results.json, Table 8, Figure 13"),
    "report": ("relaff_drake.commands.report", "docs/results.md from result folders of `relaff eval`"),
    "recognize-eval": ("relaff_drake.commands.recognize_eval", "action recognition accuracy in multi-object settings (Tables 5-6)"),
    "explore": ("relaff_drake.commands.explore", "behavioural exploration: random actions on object pairs, one CSV row each"),
    "learn": ("relaff_drake.commands.learn", "fit the affordance model from exploration data, write a DC program"),
    "perceive": ("relaff_drake.commands.perceive", "render both eyes, run stereo perception, print each object seen next to the truth"),
    "validate": ("relaff_drake.commands.validate", "held-out RMSE, log-likelihood, coverage and region accuracy of a model"),
    "act": ("relaff_drake.commands.act", "simulate one action on a scene, print every object's pose before and after"),
    "reach": ("relaff_drake.commands.reach", "draw an arm's IK action space over the table (--regenerate rebuilds the maps)"),
    "plan": ("relaff_drake.commands.plan", "one planning step on a scene: the Q table of Algorithm 1 and the best action"),
    "run": ("relaff_drake.commands.run", "the closed loop in physics: perceive, plan, act until the goal holds"),
    "demo": ("relaff_drake.commands.demo", "the closed loop on a three-object scene, goal 2, with Meshcat and a saved replay"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="relaff", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    argv = sys.argv[1:] if argv is None else argv
    # Build only the chosen command's parser (the others would import their modules).
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_module=module)
    args = parser.parse_args(argv)
    try:
        return int(args._module.run(args) or 0)
    except UserError as e:
        print(f"relaff {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"relaff {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
