"""Action recognition (issue 7, item 4; the paper's section 6.1, Tables 5-7).

In a setting of several objects the robot executes one of the actions applicable there (its own
applicability clauses, e.g. planning/applicability.dc: the arm's action space, no occluding object;
see Domain); from the coordinates before and after, the learned program gives P(A, ObjMain | O, E)
over those (action, main object) pairs, uniform prior. The predicted pair is the argmax; the predicted object
sums the posterior over actions, the predicted action (kind, arm, distance) sums it over objects,
as the paper does.

The likelihood of the observed after-coordinates under a candidate is the program's joint
predictive density over every object, estimated from its own samples of the next state:

- the objects are independent given the before-state and the action (each displacement clause draws
  its own value and reads only time-t coordinates, which are known), so the joint density is the
  product over objects; every object counts, the ones the program leaves in place as well;
- per object, a Gaussian kernel-density estimate of the sampled (x, y), the kernel Scott's rule on the
  sampled covariance plus the perception noise (``sigma_cm``, isotropic): for an object the program
  leaves in place that is exactly N(before, sigma^2), for a Gaussian clause its Gaussian widened by
  the noise and a small smoothing term;
- a small probability ``outlier_p`` that an object moved for a reason the model does not describe
  (a graze of the hand, a box nudged by a neighbour) under a broad Gaussian of ``outlier_sd_cm``
  around where it stood, so one unexplained object costs a fixed penalty instead of overruling
  every other object's evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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
# A coordinate whose samples spread less than this (cm) is deterministic in the program.
DETERMINISTIC_SD_CM = 1e-6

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


@dataclass(frozen=True)
class NoiseModel:
    """What separates the observed after-coordinates from the program's prediction.

    Attributes:
        sigma_cm: perception noise, sd of each observed coordinate (cm).
        outlier_p: probability that an object moved for a reason the model does not describe.
        outlier_sd_cm: sd of such a move around where the object stood (cm).
    """

    sigma_cm: float = 0.5
    outlier_p: float = 0.02
    outlier_sd_cm: float = 15.0

    def __post_init__(self):
        if not self.sigma_cm > 0 or not 0 <= self.outlier_p < 1 or not self.outlier_sd_cm > 0:
            raise ValueError(f"bad noise model {self}: need sigma_cm > 0, 0 <= outlier_p < 1, outlier_sd_cm > 0")


def _log_gauss2(diff: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """log N(diff; 0, cov) for rows of diff (M, 2) and one 2x2 covariance."""
    inv = np.linalg.inv(cov)
    maha = np.einsum("mi,ij,mj->m", diff, inv, diff)
    return -0.5 * maha - math.log(2 * math.pi) - 0.5 * math.log(np.linalg.det(cov))


def kde_loglik(samples: np.ndarray, observed: np.ndarray, sigma_cm: float) -> float:
    """log p(observed | samples) of one object's (x, y): a Gaussian KDE of the samples (N, 2) whose
    kernel is Scott's rule on their covariance (only over the coordinates that vary) plus the
    perception noise sigma_cm^2 on each coordinate.

    Args:
        samples: (N, 2) sampled coordinates, cm.
        observed: (2,) observed coordinates, cm.
        sigma_cm: perception noise sd, cm.
    Returns:
        The log density.
    """
    n = len(samples)
    random = samples.std(axis=0) > DETERMINISTIC_SD_CM
    kernel = sigma_cm ** 2 * np.eye(2)
    if random.any() and n > 1:
        cov = np.atleast_2d(np.cov(samples, rowvar=False))
        cov[~random, :] = 0.0
        cov[:, ~random] = 0.0
        kernel = kernel + n ** (-2.0 / (int(random.sum()) + 4)) * cov  # Scott's factor, squared
    logs = _log_gauss2(samples - observed[None], kernel)
    m = logs.max()
    return float(m + math.log(np.exp(logs - m).mean()))


def predictive_loglik(samples: np.ndarray, observed: np.ndarray, before: np.ndarray, noise: NoiseModel) -> float:
    """log p(observed | candidate): the sum over objects of log((1 - p) KDE + p outlier).

    Args:
        samples: (N, K, 2) the program's samples of every object's (x, y) after the candidate.
        observed: (K, 2) the observed (x, y) after the action.
        before: (K, 2) the (x, y) before it (the centre of the outlier density).
        noise: the noise model.
    """
    out_cov = (noise.outlier_sd_cm ** 2 + noise.sigma_cm ** 2) * np.eye(2)
    total = 0.0
    for k in range(observed.shape[0]):
        model = kde_loglik(samples[:, k], observed[k], noise.sigma_cm)
        if noise.outlier_p == 0:
            total += model
            continue
        outlier = float(_log_gauss2((observed[k] - before[k])[None], out_cov)[0])
        total += float(np.logaddexp(math.log1p(-noise.outlier_p) + model, math.log(noise.outlier_p) + outlier))
    return total


@dataclass(frozen=True)
class Prediction:
    """What recognition concluded for one executed action (posterior sums as the paper does).

    ``action`` is the action as our repertoire names it, with its arm; ``kind`` the action without
    its arm (kind and distance), which is what the paper's Table 5 predicts (its actions had no
    arm), while Table 7 judges the arm on its own.
    """

    pair: Action  # the argmax over (action, main object)
    obj: str  # the argmax of the posterior summed over actions
    action: str  # "kind(arm,distance)": the argmax of the posterior summed over objects
    kind: str  # "kind(distance)": summed over objects and arms
    obj_kind: tuple[str, str]  # (object, "kind(distance)"): the argmax summed over arms
    pair_p: float
    obj_p: float
    action_p: float
    kind_p: float
    obj_kind_p: float


def action_name(a: Action) -> str:
    """The action without its object, e.g. ``tap(right,10)``."""
    return f"{a.kind}({a.arm},{_distance(a)})"


def kind_name(a: Action) -> str:
    """The action without its object and arm, e.g. ``tap(10)``."""
    return f"{a.kind}({_distance(a)})"


def _distance(a: Action):
    return int(a.distance_cm) if float(a.distance_cm).is_integer() else a.distance_cm


def predict(logliks: dict[Action, float]) -> Prediction:
    """The paper's predictions from the candidates' log-likelihoods (uniform prior)."""
    if not logliks:
        raise ValueError("no candidate actions")
    acts = list(logliks)
    lw = np.array([logliks[a] for a in acts])
    post = np.exp(lw - lw.max())
    post /= post.sum()
    sums: dict[str, dict] = {"obj": {}, "action": {}, "kind": {}, "obj_kind": {}}
    for a, p in zip(acts, post):
        for key, value in (("obj", a.obj), ("action", action_name(a)), ("kind", kind_name(a)),
                           ("obj_kind", (a.obj, kind_name(a)))):
            sums[key][value] = sums[key].get(value, 0.0) + p
    best = {key: max(d, key=d.get) for key, d in sums.items()}
    i = int(np.argmax(post))
    return Prediction(acts[i], best["obj"], best["action"], best["kind"], best["obj_kind"], float(post[i]),
                      *(float(sums[key][best[key]]) for key in ("obj", "action", "kind", "obj_kind")))


@dataclass(frozen=True)
class Domain:
    """Where the candidate actions come from: the robot's own applicability clauses.

    Attributes:
        applicability: a DC file defining ``applicable(A):t`` (e.g. planning/applicability.dc), added
            to the affordance program; None: the program's own, or else every paper action.
        registry: a module-level function returning the PredicateRegistry those clauses need (e.g.
            ``reachable/6`` backed by the IK maps); resolved by the command layer, so this module imports
            no upper layer, and a function so process pools can pickle it.
    """

    applicability: str | None = None
    registry: Callable[[], object] | None = None


class ProgramModel:
    """The learned program on one setting: its candidate actions and its samples of the next state.

    Args:
        program_path: the affordance program (it includes transition.dc).
        scene: the setting before the action (its objects become the program's facts).
        samples: particles per candidate.
        domain: the applicability clauses and built-ins (default: none, every paper action).
    """

    def __init__(self, program_path, scene: Scene, samples: int, rng: np.random.Generator,
                 domain: Domain | None = None):
        from relaff_drake.dc import Program, VectorEngine

        domain = domain or Domain()
        program = Program.from_file(program_path)
        if domain.applicability is not None:
            program.add_file(domain.applicability)
        program.add_scene(scene)
        self.engine = VectorEngine(program, registry=domain.registry() if domain.registry else None)
        self.ids = scene.ids
        self.before = np.array([[scene.object(i).x, scene.object(i).y] for i in self.ids], dtype=float)
        self.rng = rng
        self.particles = self.engine.prior(samples, rng)

    def candidates(self) -> list[Action]:
        """The actions ``applicable(A):t`` derives in the before-state when the program (or the
        domain) defines it, else the paper's repertoire on every object."""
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


def candidate_logliks(model: ProgramModel, observed: Poses, candidates: list[Action],
                      noise: NoiseModel) -> dict[Action, float]:
    """Each candidate's log-likelihood of the observed after-coordinates."""
    obs = np.array([observed[oid] for oid in model.ids], dtype=float)
    return {a: predictive_loglik(model.sample_after(a), obs, model.before, noise) for a in candidates}


def recognize(model: ProgramModel, observed: Poses, candidates: list[Action], noise: NoiseModel) -> Prediction:
    """Predict the executed action from the observed after-coordinates."""
    return predict(candidate_logliks(model, observed, candidates, noise))


@dataclass(frozen=True)
class Executed:
    """What the world did with one action.

    Attributes:
        after: every object's true (x, y) cm afterwards.
        performed: False when the robot knows the stroke never happened (the force trigger stopped
            the hand on its approach): there is no effect of the action to recognise.
        note: why not, for the record.
    """

    after: Poses
    performed: bool = True
    note: str | None = None


def model_world_executor(model: ProgramModel, action: Action) -> Executed:
    """The 'perfect world': one sample of the program itself is what happened."""
    after = model.sample_after(action)[0]
    return Executed({oid: (float(x), float(y)) for oid, (x, y) in zip(model.ids, after)})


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


def trial(index: int, scene: Scene, program_path, *, world: str, samples: int, noise: NoiseModel,
          perception_noise_cm: float, seed: int, domain: Domain | None = None,
          execute: Callable[[Scene, Action], Executed] | None = None) -> dict:
    """One setting: execute a random applicable action, recognise it; the record of the trial.

    Randomness comes from (seed, index) alone, so trials can run in any process and order.

    Args:
        world: "model" (the program's own sample is what happened) or "physics" (``execute``).
        noise: the noise model of the likelihood.
        perception_noise_cm: Gaussian noise added to the true after-coordinates (the observation).
        domain: where candidates come from (see Domain); the executed action is one of them.
        execute: for world "physics": (scene, action) -> Executed, raising UserError for an action it
            refuses; the Drake station's is resolved by the command layer
            (relaff_drake.commands.recognize_eval.physics_executor), so this module imports no upper
            layer. A module-level function, so process pools can pickle it.
    """
    if world == "physics" and execute is None:
        raise ValueError("world 'physics' needs execute=, e.g. relaff_drake.commands.recognize_eval.physics_executor()")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11, index]))
    model = ProgramModel(program_path, scene, samples, rng, domain)
    candidates = model.candidates()
    head = {"setting": index, "name": scene.name, "candidates": len(candidates)}
    if not candidates:
        return {**head, "executed": None, "error": "no applicable action"}
    # A random candidate, as the robot would try it: an action the executor refuses (UserError,
    # nothing simulated: outside the arm's action space) or whose stroke never happened (the force
    # trigger stopped the approach; the setting is started again) is followed by the next one in
    # random order.
    done, refusals, aborted = None, [], []
    for k in rng.permutation(len(candidates)):
        executed = candidates[int(k)]
        try:
            done = model_world_executor(model, executed) if world == "model" else execute(scene, executed)
        except UserError as e:
            refusals.append(f"{executed}: {e}")
            continue
        except Exception as e:  # the simulation failed: counted, not fatal
            return {**head, "executed": str(executed), "error": f"could not execute {executed}: {type(e).__name__}: {e}"}
        if done.performed:
            break
        aborted.append(f"{executed}: {done.note}")
        done = None
    if done is None:
        first = (refusals + aborted)[0]
        return {**head, "executed": None, "refused": refusals, "aborted": aborted,
                "error": f"no candidate action could be executed (first: {first})"}
    after = done.after
    if perception_noise_cm:
        after = {k: (x + rng.normal(0, perception_noise_cm), y + rng.normal(0, perception_noise_cm))
                 for k, (x, y) in after.items()}
    logliks = candidate_logliks(model, after, candidates, noise)
    pred = predict(logliks)
    return {**head, "executed": str(executed), "refused": refusals, "aborted": aborted,
            "predicted": str(pred.pair), "predicted_object": pred.obj, "predicted_action": pred.action,
            "predicted_kind": pred.kind, "predicted_object_kind": list(pred.obj_kind),
            "object_ok": pred.obj == executed.obj,
            "kind_ok": pred.kind == kind_name(executed),
            "object_kind_ok": pred.obj_kind == (executed.obj, kind_name(executed)),
            "action_ok": pred.action == action_name(executed),
            "both_ok": pred.pair == executed,
            "arm_ok": pred.action.split("(")[1].split(",")[0] == executed.arm,
            "p_object": pred.obj_p, "p_kind": pred.kind_p, "p_object_kind": pred.obj_kind_p,
            "p_action": pred.action_p, "p_pair": pred.pair_p,
            "p_executed": _posterior_of(logliks, executed), "error": None,
            "before": {o.id: [o.x, o.y] for o in scene.objects},
            "after": {k: [round(x, 3), round(y, 3)] for k, (x, y) in after.items()}}


def _posterior_of(logliks: dict[Action, float], action: Action) -> float:
    lw = np.array(list(logliks.values()))
    return float(math.exp(logliks[action] - lw.max()) / np.exp(lw - lw.max()).sum())


# (record key, confidence key, label): Table 5's three tasks with the paper's A (an action without an
# arm: kind and distance), then the same with the arm our repertoire adds, and the arm alone (Table 7).
TASKS = (("object", "p_object", "ObjMain"),
         ("kind", "p_kind", "A (kind, distance)"),
         ("object_kind", "p_object_kind", "ObjMain and A (kind, distance)"),
         ("action", "p_action", "A with its arm (kind, arm, distance)"),
         ("both", "p_pair", "ObjMain and A with its arm"),
         ("arm", None, "Arm alone (left / right / both)"))


def summarize_recognition(records: list[dict]) -> dict:
    """Accuracy (Table 5), mean confidence on the successes (Table 6), the arm (Table 7's split), the
    random baseline, and the confusion of actions."""
    done = [r for r in records if r.get("error") is None]
    out = {"settings": len(records), "recognised": len(done), "skipped": len(records) - len(done)}
    for key, conf, _ in TASKS:
        ok = [r for r in done if r.get(f"{key}_ok")]
        out[key] = {"success": len(ok), "accuracy": len(ok) / len(done) if done else None,
                    "confidence_when_right": float(np.mean([r[conf] for r in ok])) if ok and conf else None}
    out["candidates_mean"] = float(np.mean([r["candidates"] for r in done])) if done else None
    out["random_choice"] = float(np.mean([1.0 / r["candidates"] for r in done])) if done else None
    out["aborted_attempts"] = sum(len(r.get("aborted", [])) for r in records)
    confusion: dict[str, dict[str, int]] = {}
    for r in done:
        row = confusion.setdefault(action_name(parse_action(r["executed"])), {})
        row[r["predicted_action"]] = row.get(r["predicted_action"], 0) + 1
    out["action_confusion"] = confusion
    wrong = [r for r in done if not r["object_ok"]]
    out["object_errors"] = {"neighbour_moved": sum(_moved(r, r["predicted_object"]) for r in wrong),
                            "unmoved": sum(not _moved(r, r["predicted_object"]) for r in wrong)}
    return out


def _moved(record: dict, oid: str, threshold_cm: float = 1.5) -> bool:
    """Whether object ``oid`` moved more than threshold_cm in a trial (the learning's 'moved')."""
    (bx, by), (ax, ay) = record["before"][oid], record["after"][oid]
    return math.hypot(ax - bx, ay - by) > threshold_cm


def recognition_table(summary: dict) -> str:
    """Table 5 of the paper for our run, with Table 6's confidences, the tasks with the arm, and the
    random choice among the applicable pairs (Table 7's baseline)."""
    lines = ["| Prediction task | Total | Success | Pct. | Mean confidence when right |", "|---|---|---|---|---|"]
    for key, _, label in TASKS:
        s = summary.get(key)
        if s is None:
            continue
        pct = "-" if s["accuracy"] is None else f"{100 * s['accuracy']:.1f}%"
        conf = "-" if s.get("confidence_when_right") is None else f"{100 * s['confidence_when_right']:.1f}%"
        lines.append(f"| {label} | {summary['recognised']} | {s['success']} | {pct} | {conf} |")
    if summary.get("random_choice") is not None:
        lines.append(f"| Random choice given constraints (ObjMain and A with its arm) | | | "
                     f"{100 * summary['random_choice']:.1f}% | |")
    return "\n".join(lines) + "\n"


def confusion_table(summary: dict) -> str:
    """The confusion of actions: executed (rows) against predicted (columns), counts."""
    conf = summary.get("action_confusion") or {}
    names = sorted(set(conf) | {p for row in conf.values() for p in row}, key=_action_order)
    short = [n.replace("push", "p").replace("tap", "t").replace("right", "R").replace("left", "L").replace("both", "B")
             for n in names]
    lines = ["| executed \\ predicted | " + " | ".join(short) + " | total | right |",
             "|---" * (len(names) + 3) + "|"]
    for n in names:
        row = conf.get(n)
        if not row:
            continue
        total = sum(row.values())
        cells = [str(row.get(m, "")) if row.get(m) else "." for m in names]
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {total} | {100 * row.get(n, 0) / total:.0f}% |")
    return "\n".join(lines) + "\n"


def _action_order(name: str):
    kind, rest = name.split("(", 1)
    arm, dist = rest.rstrip(")").split(",")
    return (kind, float(dist), {"left": 0, "right": 1, "both": 2}.get(arm, 3))
