"""Which closed loop `relaff eval` runs: the episode function for each world.

The loops are built elsewhere (issue 6); the harness finds them by name so that it has no import
of Drake or the planner itself:

    --world physics   diagrams.closed_loop.run_episode(scene, goal, options) -> dict
    --world model     planning.model_world.run_episode(scene, goal, options) -> dict

``options`` is a `records.EpisodeOptions`; the dict is the episode record of `records.py`.
``--episode-fn MODULE:FUNCTION`` runs any other function of that signature (a user's own loop).
"""

from __future__ import annotations

import importlib

from relaff_drake.errors import UserError

LOOPS = {"physics": "diagrams.closed_loop:run_episode", "model": "planning.model_world:run_episode"}


def resolve_episode_fn(world: str, spec: str | None = None):
    """The episode function for ``world``, or the one named by ``spec`` (``MODULE:FUNCTION``).

    Raises:
        UserError: the module or function does not exist (yet): nothing is run, no result faked.
    """
    target = spec or LOOPS[world]
    module_name, sep, fn_name = target.partition(":")
    if not sep or not module_name or not fn_name:
        raise UserError(f"--episode-fn {target!r}: expected MODULE:FUNCTION, e.g. mypkg.loop:run_episode")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name and module_name.startswith(e.name):
            why = (f"the closed loop for --world {world} is not built yet" if spec is None
                   else "no such module")
            raise UserError(f"cannot evaluate: {target}(scene, goal, options) is missing ({why}: "
                            f"no module {e.name!r}); nothing was run") from None
        raise UserError(f"cannot evaluate: importing {module_name} failed: {e}") from None
    fn = getattr(module, fn_name, None)
    if not callable(fn):
        raise UserError(f"cannot evaluate: {module_name} has no function {fn_name!r} "
                        f"(expected {target}(scene, goal, options) -> dict); nothing was run")
    return fn
