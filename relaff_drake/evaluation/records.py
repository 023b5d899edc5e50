"""The episode record (issue 7's results.json schema), the options an episode function receives,
and the append-only `episodes.jsonl` log that makes a run resumable.

An episode function is ``fn(scene, goal, options) -> dict`` and returns at least

    success        bool    the goal holds (by the ground truth) when the loop stopped
    actions        [str]   the executed actions, e.g. "tap(o1,right,10)"
    motor_ok       bool    every action's effect was within what exploration observed (paper 6.3)
    perception_ok  bool    every perceived centre and size was within ±2 cm of the truth
    plan_seconds   [float] wall time of each planning step

(`relaff_drake.evaluation.criteria` computes both criteria from the ground truth), and may add
``motor_ok_steps`` / ``perception_ok_steps`` (a bool per action / per perception
snapshot, for the "per action execution" row of Table 8), ``stop_reason`` (why the loop stopped:
"goal", "budget", "no applicable action", ...; counted in the summary) and any other JSON values (kept as they
are). The harness adds who the episode was and how it ended:

    scene_index, seed, name, goal, objects, status ("ok" | "error" | "timeout"), error (text or
    None), n_actions, episode_seconds

An episode that raised or timed out has status "error"/"timeout", success False, and motor_ok /
perception_ok None (unknown): it counts as a goal failure and is left out of the skill criteria.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults

WORLDS = ("physics", "model")
PERCEPTIONS = ("stereo", "truth")
PLANNERS = ("flat", "search")  # the loops' planners (planning/planner.py plan_with; the default first)
STATUSES = ("ok", "error", "timeout")
REQUIRED = {"success": bool, "actions": list, "motor_ok": bool, "perception_ok": bool, "plan_seconds": list}
HARNESS_KEYS = ("scene_index", "seed", "name", "goal", "objects", "status", "error", "n_actions",
                "episode_seconds")


@dataclass(frozen=True)
class EpisodeOptions:
    """What an episode function is told besides the scene and the goal.

    Attributes:
        seed: the episode's own seed (derived from the run seed and the scene index); all of the
            episode's randomness (perception noise, sampling, faults) comes from it.
        max_actions: the action budget (the paper: 4).
        world: "physics" (Drake simulation) or "model" (sampling from the learned program).
        perception: "stereo" (the cameras) or "truth" (true poses, for ablations).
        faults: how the world is made harder than the model.
        scene_index: the scene's index in the list (for messages and file names).
        model: the affordance program (.dc) to plan with; None: the loop's default
            (models/affordances/default.dc).
        planner: the planner's name: "flat" (Algorithm 1) or "search" (open-loop search).
    """

    seed: int
    max_actions: int = 4
    world: str = "physics"
    perception: str = "stereo"
    faults: Faults = field(default_factory=Faults)
    scene_index: int = 0
    model: str | None = None
    planner: str = PLANNERS[0]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["faults"] = self.faults.to_dict()
        return d


def record_key(record: dict) -> tuple[int, int]:
    """The identity of an episode within a run: (scene index, seed)."""
    return (int(record["scene_index"]), int(record["seed"]))


def _bool_list(value, what: str) -> list[bool]:
    if not isinstance(value, list) or not all(isinstance(v, bool) for v in value):
        raise ValueError(f"{what} must be a list of booleans, got {value!r}")
    return value


def check_episode_result(result) -> dict:
    """Validate what an episode function returned; ValueError says what is wrong."""
    if not isinstance(result, dict):
        raise ValueError(f"the episode function must return a dict, got {type(result).__name__}")
    for key, kind in REQUIRED.items():
        if key not in result:
            raise ValueError(f"the episode result has no {key!r} (required: {', '.join(REQUIRED)})")
        if not isinstance(result[key], kind):
            raise ValueError(f"the episode result's {key!r} must be {kind.__name__}, got {result[key]!r}")
    if not all(isinstance(a, str) for a in result["actions"]):
        raise ValueError(f"'actions' must be a list of strings, got {result['actions']!r}")
    if not all(isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
               for t in result["plan_seconds"]):
        raise ValueError(f"'plan_seconds' must be a list of finite numbers, got {result['plan_seconds']!r}")
    for key in ("motor_ok_steps", "perception_ok_steps"):
        if key in result:
            _bool_list(result[key], repr(key))
    clash = [k for k in HARNESS_KEYS if k in result]
    if clash:
        raise ValueError(f"the episode result may not set the harness's own keys {clash}")
    json.dumps(result)  # TypeError here: a value that is not JSON
    return result


def make_record(scene_index: int, seed: int, name: str | None, goal: int, objects: int, *,
                result: dict | None, status: str = "ok", error: str | None = None,
                seconds: float = 0.0) -> dict:
    """A finished episode's record: the harness's keys first, then what the episode returned."""
    rec = {"scene_index": scene_index, "seed": seed, "name": name, "goal": goal, "objects": objects,
           "status": status, "error": error}
    if result is None:
        rec.update(success=False, actions=[], motor_ok=None, perception_ok=None, plan_seconds=[])
    else:
        rec.update(result)
    rec["n_actions"] = len(rec["actions"])
    rec["episode_seconds"] = round(float(seconds), 4)
    return rec


def record_line(record: dict) -> bytes:
    """A record as it stands in episodes.jsonl: one compact JSON line."""
    return (json.dumps(record, separators=(",", ":")) + "\n").encode()


def append_record(path: Path, record: dict) -> None:
    """Append one record as one line with a single write on an O_APPEND file, then fsync.

    One write of one line means an interrupted run leaves at worst a torn last line, which
    `read_records` drops; every earlier episode is kept.
    """
    line = record_line(record)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def read_records(path: Path, repair: bool = False) -> list[dict]:
    """The records of an episodes.jsonl file (empty when it does not exist).

    A last line without its newline is an interrupted write: dropped (and cut from the file when
    ``repair``). Any other bad line is an error naming the line.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    records, offset = [], 0
    lines = data.split(b"\n")
    for lineno, raw in enumerate(lines, 1):
        last = lineno == len(lines)
        if last and raw.strip() == b"":
            break
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict) or "scene_index" not in rec or "seed" not in rec:
                raise ValueError("not an episode record")
        except ValueError as e:
            if last:  # torn final write
                if repair:
                    with open(path, "r+b") as f:
                        f.truncate(offset)
                break
            raise UserError(f"{path}:{lineno}: not an episode record ({e}); fix or remove that line") from None
        records.append(rec)
        offset += len(raw) + 1
    return records
