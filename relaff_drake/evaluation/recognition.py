"""Action recognition (issue 7, item 4; the paper's section 6.1, Tables 5 and 6).

In a setting of several objects an action is executed; from the coordinates before and after, the
learned program's likelihood gives P(A, ObjMain | O, E) over the candidate (action, main object)
pairs, uniform prior. The predicted pair is the argmax; the predicted object sums the posterior
over actions, the predicted action (kind, arm, distance) sums it over objects, as the paper does.

The likelihood of the observed after-coordinates under a candidate is the program's predictive
density estimated from its own samples: each sampled after-state is blurred by the perception
noise (an isotropic Gaussian of ``sigma_cm`` on every coordinate) and the densities averaged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from relaff_drake.actions import Action, paper_actions, parse_action
from relaff_drake.catalogue import CATALOGUE
from relaff_drake.errors import UserError
from relaff_drake.evaluation.scenegen import MIN_GAP_CM
from relaff_drake.scene import Scene, footprint_penetration, parse_scene

# The paper's settings: half the objects in the robot's field of action, the others behind them.
FRONT_Y_CM = (20.0, 32.0)
BACK_Y_CM = (36.0, 52.0)
SETTING_X_CM = (-25.0, 25.0)
MAX_TRIES = 5000

Poses = dict[str, tuple[float, float]]  # object id -> (x, y) cm, table frame


def generate_setting(index: int, n_objects: int, seed: int) -> Scene:
    """A random recognition setting: ceil(n/2) objects in front, the rest behind them; random
    sprism/bprism models; footprints apart. Reproducible from (seed, index)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7, n_objects, index]))
    models = sorted(m for m, e in CATALOGUE.items() if e.shape in ("sprism", "bprism"))
    n_front = math.ceil(n_objects / 2)
    for _ in range(MAX_TRIES):
        ys = np.concatenate([rng.uniform(*FRONT_Y_CM, n_front), rng.uniform(*BACK_Y_CM, n_objects - n_front)])
        xs = rng.uniform(*SETTING_X_CM, n_objects)
        chosen = [models[k] for k in rng.integers(len(models), size=n_objects)]
        data = {"frame": "table", "name": f"setting{index:03d}",
                "objects": [{"id": f"o{i + 1}", "model": m, "x": round(float(x), 1), "y": round(float(y), 1)}
                            for i, (m, x, y) in enumerate(zip(chosen, xs, ys))]}
        try:
            scene = parse_scene(data, data["name"])
        except UserError:
            continue
        objs = scene.objects
        if all(footprint_penetration(a.footprint(), b.footprint()) <= -MIN_GAP_CM
               for i, a in enumerate(objs) for b in objs[i + 1:]):
            return scene
    raise UserError(f"could not place {n_objects} objects for setting {index} in {MAX_TRIES} draws")


def predictive_loglik(samples: np.ndarray, observed: np.ndarray, sigma_cm: float) -> float:
    """log p(observed | samples): the mean over samples (N, K, 2) of the Gaussian density of the
    observed coordinates (K, 2) around each sample, sigma_cm on every coordinate."""
    d2 = ((samples - observed[None]) ** 2).sum(axis=(1, 2))
    k = observed.size
    logs = -0.5 * d2 / sigma_cm ** 2 - k * math.log(sigma_cm * math.sqrt(2 * math.pi))
    m = logs.max()
    return float(m + math.log(np.exp(logs - m).mean()))


@dataclass(frozen=True)
class Prediction:
    """What recognition concluded for one executed action."""

    pair: Action  # the argmax over (action, main object)
    obj: str  # the argmax of the posterior summed over actions
    action: str  # "kind(arm,distance)": the argmax of the posterior summed over objects
    pair_p: float
    obj_p: float
    action_p: float


def action_name(a: Action) -> str:
    """The action without its object, e.g. ``tap(right,10)``."""
    d = int(a.distance_cm) if float(a.distance_cm).is_integer() else a.distance_cm
    return f"{a.kind}({a.arm},{d})"


def predict(logliks: dict[Action, float]) -> Prediction:
    """The paper's three predictions from the candidates' log-likelihoods (uniform prior)."""
    if not logliks:
        raise ValueError("no candidate actions")
    acts = list(logliks)
    lw = np.array([logliks[a] for a in acts])
    post = np.exp(lw - lw.max())
    post /= post.sum()
    by_obj: dict[str, float] = {}
    by_act: dict[str, float] = {}
    for a, p in zip(acts, post):
        by_obj[a.obj] = by_obj.get(a.obj, 0.0) + p
        by_act[action_name(a)] = by_act.get(action_name(a), 0.0) + p
    best = int(np.argmax(post))
    obj = max(by_obj, key=by_obj.get)
    act = max(by_act, key=by_act.get)
    return Prediction(acts[best], obj, act, float(post[best]), by_obj[obj], by_act[act])


class ProgramModel:
    """The learned program on one setting: its candidate actions and its samples of the next state.

    Args:
        program_path: the affordance program (it includes transition.dc).
        scene: the setting before the action (its objects become the program's facts).
        samples: particles per candidate.
    """

    def __init__(self, program_path, scene: Scene, samples: int, rng: np.random.Generator):
        from relaff_drake.dc import Program, VectorEngine

        program = Program.from_file(program_path)
        program.add_scene(scene)
        self.engine = VectorEngine(program)
        self.ids = scene.ids
        self.rng = rng
        self.particles = self.engine.prior(samples, rng)

    def candidates(self) -> list[Action]:
        """The program's ``applicable(A):t`` actions when it defines them, else the paper's
        repertoire on every object."""
        names, mat = self.engine.applicable(self.particles)
        if names:
            return [parse_action(n) for n, ok in zip(names, mat.all(axis=0)) if ok]
        return paper_actions(self.ids)

    def sample_after(self, action: Action) -> np.ndarray:
        """(N, K, 2) sampled (x, y) of every object after ``action``."""
        ps = self.engine.step(self.particles, str(action), self.rng)
        cols = []
        for oid in self.ids:
            x, dx = self.engine.get(ps, f"coordX({oid}):t")
            y, dy = self.engine.get(ps, f"coordY({oid}):t")
            if not (dx.all() and dy.all()):
                raise UserError(f"the program leaves the coordinates of {oid} undefined after {action}")
            cols.append(np.stack([x, y], axis=1))
        return np.stack(cols, axis=1)


def recognize(model: ProgramModel, observed: Poses, candidates: list[Action], sigma_cm: float) -> Prediction:
    """Predict the executed action from the observed after-coordinates."""
    obs = np.array([observed[oid] for oid in model.ids], dtype=float)
    return predict({a: predictive_loglik(model.sample_after(a), obs, sigma_cm) for a in candidates})


def model_world_executor(model: ProgramModel, action: Action) -> Poses:
    """The 'perfect world': one sample of the program itself is what happened."""
    after = model.sample_after(action)[0]
    return {oid: (float(x), float(y)) for oid, (x, y) in zip(model.ids, after)}


def run_trials(settings: list[Scene], program_path, *, workers: int = 1, progress: bool = True, **kw) -> list[dict]:
    """`trial` on every setting, in this process or a process pool of ``workers``; in order."""
    import sys
    from concurrent.futures import ProcessPoolExecutor
    from functools import partial
    from multiprocessing import get_context

    from tqdm import tqdm

    jobs = partial(_trial_of, program_path=program_path, kw=kw)
    bar = dict(total=len(settings), desc="settings", unit="setting", file=sys.stderr, disable=not progress)
    items = list(enumerate(settings))
    if workers <= 1:
        return [jobs(item) for item in tqdm(items, **bar)]
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("forkserver")) as pool:
        return list(tqdm(pool.map(jobs, items), **bar))


def _trial_of(item, program_path, kw):
    index, scene = item
    return trial(index, scene, program_path, **kw)


def trial(index: int, scene: Scene, program_path, *, world: str, samples: int, sigma_cm: float,
          perception_noise_cm: float, seed: int, execute: Callable[[Scene, Action], Poses] | None = None) -> dict:
    """One setting: execute a random candidate action, recognise it; the record of the trial.

    Randomness comes from (seed, index) alone, so trials can run in any process and order.

    Args:
        world: "model" (the program's own sample is what happened) or "physics" (``execute``).
        execute: for world "physics": (scene, action) -> true after-poses, raising UserError for an
            action it refuses; the Drake station's is resolved by the command layer
            (relaff_drake.commands.recognize_eval.physics_executor), so this module imports no
            upper layer. A module-level function, so process pools can pickle it.
    """
    if world == "physics" and execute is None:
        raise ValueError("world 'physics' needs execute=, e.g. relaff_drake.commands.recognize_eval.physics_executor()")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11, index]))
    model = ProgramModel(program_path, scene, samples, rng)
    candidates = model.candidates()
    if not candidates:
        return {"setting": index, "name": scene.name, "executed": None, "candidates": 0,
                "error": "no applicable action"}
    # A random candidate the robot can execute: in physics the executor refuses (UserError, nothing
    # simulated) an action outside the arm's action space, and the next one in random order is tried.
    after, refusals = None, []
    for k in rng.permutation(len(candidates)):
        executed = candidates[int(k)]
        try:
            after = model_world_executor(model, executed) if world == "model" else execute(scene, executed)
            break
        except UserError as e:
            refusals.append(f"{executed}: {e}")
        except Exception as e:  # the simulation failed: counted, not fatal
            return {"setting": index, "name": scene.name, "executed": str(executed), "candidates": len(candidates),
                    "error": f"could not execute {executed}: {type(e).__name__}: {e}"}
    if after is None:
        return {"setting": index, "name": scene.name, "executed": None, "candidates": len(candidates),
                "error": f"no candidate action could be executed (first refusal: {refusals[0]})"}
    if perception_noise_cm:
        after = {k: (x + rng.normal(0, perception_noise_cm), y + rng.normal(0, perception_noise_cm))
                 for k, (x, y) in after.items()}
    pred = recognize(model, after, candidates, sigma_cm)
    return {"setting": index, "name": scene.name, "executed": str(executed), "candidates": len(candidates),
            "predicted": str(pred.pair), "predicted_object": pred.obj, "predicted_action": pred.action,
            "object_ok": pred.obj == executed.obj, "action_ok": pred.action == action_name(executed),
            "both_ok": pred.pair == executed, "p_pair": pred.pair_p, "p_object": pred.obj_p,
            "p_action": pred.action_p, "error": None,
            "before": {o.id: [o.x, o.y] for o in scene.objects},
            "after": {k: [round(x, 3), round(y, 3)] for k, (x, y) in after.items()}}


def summarize_recognition(records: list[dict]) -> dict:
    """Accuracy (Table 5) and mean confidence on the successes (Table 6) of the trials."""
    done = [r for r in records if r.get("error") is None]
    out = {"settings": len(records), "recognised": len(done), "skipped": len(records) - len(done)}
    for key, conf in (("object", "p_object"), ("action", "p_action"), ("both", "p_pair")):
        ok = [r for r in done if r[f"{key}_ok"]]
        out[key] = {"success": len(ok), "accuracy": len(ok) / len(done) if done else None,
                    "confidence_when_right": float(np.mean([r[conf] for r in ok])) if ok else None}
    out["candidates_mean"] = float(np.mean([r["candidates"] for r in done])) if done else None
    return out


def recognition_table(summary: dict) -> str:
    """Table 5 of the paper for our run, with Table 6's confidences."""
    lines = ["| Prediction task | Total | Success | Pct. | Mean confidence when right |", "|---|---|---|---|---|"]
    for key, label in (("object", "ObjMain"), ("action", "A"), ("both", "ObjMain and A")):
        s = summary[key]
        pct = "-" if s["accuracy"] is None else f"{100 * s['accuracy']:.1f}%"
        conf = "-" if s["confidence_when_right"] is None else f"{100 * s['confidence_when_right']:.1f}%"
        lines.append(f"| {label} | {summary['recognised']} | {s['success']} | {pct} | {conf} |")
    return "\n".join(lines) + "\n"
