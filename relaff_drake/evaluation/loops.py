"""Which closed loop `relaff eval` runs: the episode function for each world.

The loops are built elsewhere (issue 6); the harness finds them by name so that it has no import
of Drake or the planner itself:

    --world physics   diagrams.closed_loop.run_episode(scene, goal, options) -> dict
    --world model     planning.model_world.run_episode(scene, goal, options) -> dict

``options`` is a `records.EpisodeOptions`; the dict is the episode record of `records.py`.
``--episode-fn MODULE:FUNCTION`` runs any other function of that signature (a user's own loop).

A loop that applies only some faults says which by an attribute on the function,
``run_episode.supported_faults = {"perception_noise_cm", "missed_detection"}`` (names of
`faults.Faults` fields); `relaff eval --faults` then refuses the others before running anything,
instead of recording every episode as a failure.
"""

from __future__ import annotations

import importlib
from dataclasses import fields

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


def check_faults(episode_fn, faults) -> None:
    """Refuse faults the episode function declares it does not apply (see the module docstring).

    Raises:
        UserError: naming the unsupported faults and the supported ones.
    """
    supported = getattr(episode_fn, "supported_faults", None)
    if supported is None:
        return
    asked = {f.name for f in fields(faults) if getattr(faults, f.name)}
    missing = sorted(asked - set(supported))
    if missing:
        name = f"{episode_fn.__module__}.{episode_fn.__name__}"
        raise UserError(f"--faults: {name} does not apply {', '.join(missing)} "
                        f"(it applies: {', '.join(sorted(supported)) or 'no faults'}); nothing was run")
