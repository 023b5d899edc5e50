"""The resumable, parallel episode runner (issue 7, item 3).

`run_episodes` runs ``episode_fn(scene, goal, options)`` on every scene of a list and appends each
finished episode to ``DIR/episodes.jsonl`` the moment it finishes, so an interrupted run loses
nothing and a resumed run skips what is there (keyed by scene index and seed). Episodes run in a
process pool by default, or on Dask distributed: a `LocalCluster` of K workers, or an existing
cluster's scheduler address. Each episode's seed comes from the run seed and the scene index only,
so results do not depend on the backend, the number of workers or the order episodes finish in.

An episode that raises, returns a malformed record or exceeds the timeout is recorded as a failure
with the reason; the run goes on.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import logging
import multiprocessing
import os
import sys
import threading
import time
import traceback
from collections import Counter, deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from tqdm import tqdm

from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults
from relaff_drake.evaluation.provenance import RUN_FILE, record_command
from relaff_drake.evaluation.records import (
    PERCEPTIONS, PLANNERS, WORLDS, EpisodeOptions, append_record, check_episode_result, make_record,
    read_records, record_key, record_line,
)
from relaff_drake.scene import Scene

EpisodeFn = Callable[[Scene, int, EpisodeOptions], dict]
EPISODES_FILE = "episodes.jsonl"
# --retry-errors moves the records of the episodes it runs again here (kept, not lost).
RETRIED_FILE = "episodes.retried.jsonl"
# The statuses of episodes that did not finish (records.py): what --retry-errors runs again.
UNFINISHED = ("error", "timeout")
SCENES_FILE = "scenes.json"
# A worker process that dies (a crash in native code) takes its episode with it; the episode is
# retried alone, and recorded as a failure when it kills its worker this many times.
MAX_WORKER_DEATHS = 2
# An episode stuck in native code ignores the timeout's exception; its worker is killed once it is
# this long past the timeout (in the process pool the other episodes in flight are run again; on
# Dask the worker's nanny restarts it and the scheduler gives its other tasks to a live worker).
HARD_GRACE_S = 60.0
# Dask: each episode says where it runs in the scheduler's metadata under this name (and the run's
# token), so that the client can time it from its start, not from its submission.
RUNNING_METADATA = "relaff-episodes-running"
# ... and how often the client reads it.
DASK_CHECK_S = 1.0


class EpisodeTimeout(Exception):
    """Raised inside an episode that ran past the run's per-episode timeout."""


@dataclass(frozen=True)
class RunConfig:
    """Everything that decides an episode's outcome besides its scene; a resumed run must match."""

    seed: int = 0
    max_actions: int = 4
    world: str = "physics"
    perception: str = "stereo"
    faults: Faults = field(default_factory=Faults)
    timeout_s: float | None = None
    model: str | None = None  # the affordance program; None: the loop's default
    planner: str = PLANNERS[0]  # the loop's planner: "flat" (Algorithm 1) or "search"
    episode_fn: str | None = None  # --episode-fn MODULE:FUNCTION; None: the world's own loop

    def __post_init__(self):
        if self.world not in WORLDS:
            raise UserError(f"world must be one of {', '.join(WORLDS)}, got {self.world!r}")
        if self.perception not in PERCEPTIONS:
            raise UserError(f"perception must be one of {', '.join(PERCEPTIONS)}, got {self.perception!r}")
        if self.max_actions < 1:
            raise UserError(f"max-actions must be at least 1, got {self.max_actions}")
        if self.planner not in PLANNERS:
            raise UserError(f"planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise UserError(f"timeout must be a positive number of seconds, got {self.timeout_s}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["faults"] = self.faults.to_dict()
        return d

    def options(self, scene_index: int) -> EpisodeOptions:
        return EpisodeOptions(seed=episode_seed(self.seed, scene_index), max_actions=self.max_actions,
                              world=self.world, perception=self.perception, faults=self.faults,
                              scene_index=scene_index, model=self.model, planner=self.planner)


def episode_seed(run_seed: int, scene_index: int) -> int:
    """The seed of episode ``scene_index`` of a run: a function of the two numbers alone."""
    return int(np.random.SeedSequence([int(run_seed), int(scene_index)]).generate_state(1)[0])


def scenes_digest(scenes: list[Scene]) -> str:
    text = json.dumps([s.to_dict() for s in scenes], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


@contextmanager
def deadline(seconds: float | None):
    """Raise EpisodeTimeout in this thread once ``seconds`` have passed (None: no limit).

    A timer thread injects the exception with PyThreadState_SetAsyncExc, which works in the main
    thread of a pool worker and in a Dask worker's task thread alike. It takes effect at the next
    Python bytecode: native code that never returns to Python is not interrupted.
    """
    if not seconds:
        yield
        return
    thread_id = threading.get_ident()
    lock = threading.Lock()
    active = [True]

    def fire():
        with lock:
            if active[0]:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id),
                                                           ctypes.py_object(EpisodeTimeout))

    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with lock:
            active[0] = False
        timer.cancel()


def run_one(episode_fn: EpisodeFn, scene: Scene, options: EpisodeOptions, timeout_s: float | None) -> dict:
    """Run one episode and return its record; never raises for what the episode does."""
    start = time.perf_counter()
    result, status, error, tb = None, "ok", None, None
    try:
        try:
            with deadline(timeout_s):
                raw = episode_fn(scene, scene.goal, options)
        except EpisodeTimeout:
            raise
        except Exception as e:  # the episode's own failure: recorded, not raised
            status, error, tb = "error", f"{type(e).__name__}: {e}", traceback.format_exc(limit=-8)
        else:
            try:
                result = check_episode_result(raw)
            except (ValueError, TypeError) as e:
                status, error = "error", f"bad episode record: {e}"
    except EpisodeTimeout:
        status, error = "timeout", f"the episode ran longer than the timeout of {timeout_s:g} s"
    rec = make_record(options.scene_index, options.seed, scene.name, scene.goal, len(scene.objects),
                      result=result, status=status, error=error, seconds=time.perf_counter() - start)
    if tb:
        rec["traceback"] = tb
    return rec


def _failure(scene_index: int, scene: Scene, options: EpisodeOptions, message: str, status: str = "error") -> dict:
    return make_record(scene_index, options.seed, scene.name, scene.goal, len(scene.objects),
                       result=None, status=status, error=message)


def _hung(scene_index: int, scene: Scene, options: EpisodeOptions, limit_s: float, worker_fate: str) -> dict:
    """The record of an episode that never returned (stuck in native code) and what became of its worker."""
    return _failure(scene_index, scene, options, f"the episode ran {limit_s:g} s without returning "
                    f"(stuck in native code?); its {worker_fate}", "timeout")


def prepare_run_dir(out_dir: Path, scenes: list[Scene], config: RunConfig, resume: bool,
                    retry_errors: bool = False) -> list[dict]:
    """Create or reopen a result folder; return the episodes already finished there.

    With ``retry_errors`` the episodes that raised or timed out are not finished: their records
    move from episodes.jsonl to RETRIED_FILE (episodes.jsonl is rewritten whole, then renamed into
    place, so an interruption leaves the one or the other) and they run again.

    Raises:
        UserError: the folder holds episodes and ``resume`` is False, or it holds a run with other
            settings or scenes than these.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    run_path = out_dir / RUN_FILE
    records = read_records(out_dir / EPISODES_FILE, repair=resume)
    run = {"config": config.to_dict(), "scenes_sha256": scenes_digest(scenes), "n_scenes": len(scenes)}
    if records and not resume:
        raise UserError(f"{out_dir} already holds {len(records)} finished episodes: pass --resume to "
                        "continue that run, or choose another --out")
    if run_path.exists() and (records or resume):
        old = json.loads(run_path.read_text())
        if old.get("scenes_sha256") != run["scenes_sha256"]:
            how = (f"{old.get('n_scenes')} scenes there, {len(scenes)} now" if old.get("n_scenes") != len(scenes)
                   else f"the same {len(scenes)} scenes in number, other in content")
            raise UserError(f"{out_dir}: cannot resume: the scene list is not the one of the run there ({how})")
        there, now = old.get("config") or {}, run["config"]
        changed = [k for k in sorted(set(there) | set(now)) if there.get(k) != now.get(k)]
        if changed:
            raise UserError(f"{out_dir}: cannot resume: settings differ from the run there: "
                            + "; ".join(f"{k}: {there.get(k)!r} there, {now.get(k)!r} now" for k in changed))
        run = {**old, **run}
    run_path.write_text(json.dumps(run, indent=2) + "\n")
    (out_dir / SCENES_FILE).write_text(json.dumps([s.to_dict() for s in scenes], indent=2) + "\n")
    seen, unique = set(), []
    for rec in records:
        if record_key(rec) not in seen:
            seen.add(record_key(rec))
            unique.append(rec)
    if retry_errors:
        again = [r for r in unique if r.get("status") in UNFINISHED]
        if again:
            for rec in again:
                append_record(out_dir / RETRIED_FILE, rec)
            unique = [r for r in unique if r.get("status") not in UNFINISHED]
            tmp = out_dir / (EPISODES_FILE + ".tmp")
            with open(tmp, "wb") as f:
                f.write(b"".join(record_line(r) for r in unique))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, out_dir / EPISODES_FILE)
    return unique


class _Progress:
    """Appends each record to the log and advances the bar."""

    def __init__(self, out_dir: Path, total: int, done: list[dict], show: bool):
        self.path = out_dir / EPISODES_FILE
        self.records = list(done)
        self.bar = tqdm(total=total, initial=len(done), desc="episodes", unit="ep", file=sys.stderr,
                        disable=not show, dynamic_ncols=True)
        self._postfix()

    def _postfix(self):
        ok = sum(bool(r.get("success")) for r in self.records)
        bad = sum(r.get("status") != "ok" for r in self.records)
        self.bar.set_postfix(success=f"{ok}/{len(self.records)}", failed=bad, refresh=False)

    def add(self, rec: dict):
        append_record(self.path, rec)
        self.records.append(rec)
        self._postfix()
        self.bar.update(1)

    def close(self):
        self.bar.close()


def _run_serial(tasks, episode_fn, config, progress):
    for i, scene, options in tasks:
        progress.add(run_one(episode_fn, scene, options, config.timeout_s))


def _canary(episode_fn) -> bool:
    """An empty task: a worker that runs it can start and import the episode function's module."""
    return callable(episode_fn)


def _fresh_pool(ctx, workers: int, episode_fn) -> ProcessPoolExecutor:
    """A process pool whose workers are known to start, so that a later death is an episode's.

    Raises:
        UserError: a fresh worker dies (or fails) on the empty task.
    """
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    try:
        pool.submit(_canary, episode_fn).result(timeout=300)
    except Exception as e:
        pool.shutdown(wait=False, cancel_futures=True)
        raise UserError(f"the episode worker processes cannot start ({type(e).__name__}: {e}); "
                        "run with --workers 1 to see the error in this process") from None
    return pool


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes (the executor has no public way to stop a running task)."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.kill()


def _run_pool(tasks, episode_fn, config, workers, progress, hard_grace_s=HARD_GRACE_S):
    """A process pool with at most ``workers`` episodes in flight, so that a dying worker is tied
    to the episodes it was running: those are retried, one at a time, in a pool that is known to
    start; one that kills its worker MAX_WORKER_DEATHS times is recorded as a failure. An episode
    ``hard_grace_s`` past the timeout (stuck in native code) is recorded as timed out and its
    worker killed."""
    pending = deque(tasks)
    deaths: Counter = Counter()
    ctx = multiprocessing.get_context("forkserver")
    pool = _fresh_pool(ctx, workers, episode_fn)
    inflight: dict = {}
    started: dict = {}
    try:
        while pending or inflight:
            while pending and len(inflight) < workers:
                suspect = deaths[pending[0][0]] > 0
                if suspect and inflight:
                    break  # a suspect runs alone
                task = pending.popleft()
                try:
                    fut = pool.submit(run_one, episode_fn, task[1], task[2], config.timeout_s)
                except BrokenProcessPool:  # a worker died since the last wait: its future tells whose
                    pending.appendleft(task)
                    break
                inflight[fut], started[fut] = task, time.monotonic()
                if suspect:
                    break
            if not inflight:  # broken with nothing in flight: start again
                pool.shutdown(wait=True, cancel_futures=True)
                pool = _fresh_pool(ctx, workers, episode_fn)
                continue
            finished, _ = wait(inflight, timeout=1.0 if config.timeout_s else None, return_when=FIRST_COMPLETED)
            if not finished:
                limit = config.timeout_s + hard_grace_s
                hung = [f for f in inflight if time.monotonic() - started[f] > limit]
                if hung:
                    for f in hung:
                        i, scene, options = inflight.pop(f)
                        progress.add(_hung(i, scene, options, limit, "worker was killed"))
                    pending.extendleft(reversed(list(inflight.values())))  # innocent: run again, no death
                    inflight.clear()
                    _kill_workers(pool)
                    pool.shutdown(wait=True, cancel_futures=True)
                    pool = _fresh_pool(ctx, workers, episode_fn)
                continue
            died = []
            for fut in finished:
                task = inflight.pop(fut)
                try:
                    progress.add(fut.result())
                except BrokenProcessPool:
                    died.append(task)
                except Exception as e:  # e.g. the record could not be sent back
                    progress.add(_failure(task[0], task[1], task[2], f"{type(e).__name__}: {e}"))
            if died:
                died += list(inflight.values())  # the others die with the pool
                inflight.clear()
                pool.shutdown(wait=True, cancel_futures=True)
                pool = _fresh_pool(ctx, workers, episode_fn)  # raises if no worker can start at all
                for i, scene, options in died:
                    deaths[i] += 1
                    if deaths[i] >= MAX_WORKER_DEATHS:
                        progress.add(_failure(i, scene, options, "the worker process died while running "
                                              f"this episode ({deaths[i]} times; a crash in native code?)"))
                    else:
                        pending.appendleft((i, scene, options))
    finally:
        pool.shutdown(wait=not inflight, cancel_futures=True)


@contextmanager
def _dask_client(workers: int, scheduler: str | None):
    """A Dask client: of the cluster at ``scheduler``, or of a LocalCluster of ``workers`` processes."""
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from None
        except ValueError as e:  # e.g. no port: Dask's parser refuses the address before connecting
            raise UserError(f"--scheduler {scheduler}: not a Dask scheduler address "
                            f"(expected e.g. tcp://HOST:8786): {e}") from None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_one_on_dask(episode_fn, scene, options, timeout_s, token, key):
    """run_one on a Dask worker, first telling the scheduler which worker it started on. Each
    attempt writes a value of its own: a task the scheduler runs again (its worker lost) is timed
    afresh."""
    from distributed import get_client, get_worker

    where = [RUNNING_METADATA, token, key]
    try:
        get_client().set_metadata(where, [get_worker().address, os.urandom(8).hex()])
    except OSError:  # the scheduler out of reach a moment: the episode runs, unwatched
        where = None
    try:
        return run_one(episode_fn, scene, options, timeout_s)
    finally:
        if where is not None:
            try:
                get_client().set_metadata(where, None)  # returned: no longer running
            except OSError:
                pass


def _run_dask(tasks, episode_fn, config, client, progress, hard_grace_s=HARD_GRACE_S):
    """Every task on the cluster. An episode still running ``hard_grace_s`` past the timeout (stuck
    in native code, where the timeout's exception never lands) is recorded as timed out and its
    worker restarted through its nanny; the record says when it cannot be (no nanny, or the worker
    is gone), and the run goes on. Tasks queued on a restarted worker go to a live one; the
    scheduler counts the loss against them, and one lost this way three times ends as an error."""
    token = os.urandom(8).hex()  # this run's, so that another run's metadata is never read as ours
    futures = {}
    for i, scene, options in tasks:
        key = f"episode-{i}-{options.seed}-{token}"  # two sweeps on one scheduler never share a task
        fut = client.submit(_run_one_on_dask, episode_fn, scene, options, config.timeout_s, token, key,
                            pure=False, key=key)
        futures[fut] = (i, scene, options)
    started: dict[str, tuple[str, float]] = {}  # key -> (its attempt's id, when this client first saw it)
    next_check = time.monotonic()
    try:
        while futures:
            finished = [f for f in futures if f.done()]
            for fut in finished:
                i, scene, options = futures.pop(fut)
                try:
                    progress.add(fut.result())
                except Exception as e:  # a worker killed by this episode, or a failed transfer
                    progress.add(_failure(i, scene, options, f"{type(e).__name__}: {e}"))
            if config.timeout_s is not None and futures and time.monotonic() >= next_check:
                next_check = time.monotonic() + DASK_CHECK_S
                stuck = [(f, a) for f, a in _stuck(client, futures, token, started, config.timeout_s + hard_grace_s)
                         if not f.done()]  # one that just returned is collected above, next time round
                # cancelled first: else the scheduler hands the task to another worker once its own leaves
                client.cancel([f for f, _ in stuck])
                fates = _restart(client, {a for _, a in stuck})
                for fut, addr in stuck:
                    i, scene, options = futures.pop(fut)
                    progress.add(_hung(i, scene, options, config.timeout_s + hard_grace_s,
                                       f"Dask worker {addr} {fates[addr]}"))
            if not finished:
                time.sleep(0.2)
    finally:
        client.cancel(list(futures))  # interrupted: the cluster stops the rest
        try:
            client.set_metadata([RUNNING_METADATA, token], {})  # leave a long-lived scheduler clean
        except Exception:  # the cluster may already be gone
            pass


def _stuck(client, futures, token, started, limit_s):
    """(future, worker address) of the episodes whose current attempt has been running longer than
    ``limit_s``. An attempt whose worker the scheduler no longer has is over (the task waits to run
    again, perhaps behind many others): it is not timed."""
    try:
        running = client.get_metadata([RUNNING_METADATA, token], default={})
        alive = set(client.scheduler_info(n_workers=-1)["workers"]) if running else set()
    except OSError:  # the scheduler out of reach a moment: judge nothing this time
        return []
    now, out = time.monotonic(), []
    for fut in futures:
        if running.get(fut.key) is None:
            continue
        addr, attempt = running[fut.key]
        if addr not in alive:
            started.pop(fut.key, None)
        elif started.get(fut.key, (None,))[0] != attempt:
            started[fut.key] = (attempt, now)
        elif now - started[fut.key][1] > limit_s:
            out.append((fut, addr))
    return out


def _restart(client, addresses) -> dict[str, str]:
    """Restart each worker once; what became of each, for the episode's record."""
    try:
        alive = set(client.scheduler_info(n_workers=-1)["workers"]) if addresses else set()
    except OSError:  # the scheduler out of reach a moment: try each, restart_workers says what came of it
        alive = set(addresses)
    fates = {}
    for addr in addresses:
        if addr not in alive:
            fates[addr] = "was already gone"
            continue
        try:
            status = client.restart_workers([addr], raise_for_error=False).get(addr)
        except Exception as e:  # no nanny to restart it (ValueError), or it left meanwhile
            status = f"{type(e).__name__}: {e}"
        fates[addr] = "was restarted" if status == "OK" else f"could not be restarted ({status}); it may stay stuck"
    return fates


def run_episodes(scenes: list[Scene], episode_fn: EpisodeFn, out_dir: str | Path, *,
                 config: RunConfig = RunConfig(), workers: int | None = None, backend: str = "process",
                 scheduler: str | None = None, resume: bool = False, retry_errors: bool = False,
                 progress: bool = True, command: list[str] | None = None,
                 hard_grace_s: float = HARD_GRACE_S) -> list[dict]:
    """Run ``episode_fn`` on every scene; return all records of the run sorted by scene index.

    Args:
        scenes: the scene list; every scene must carry a goal.
        episode_fn: ``fn(scene, goal, options) -> dict`` (see records.py); it must be picklable
            (a module-level function) for the process pool and Dask.
        out_dir: the result folder; ``episodes.jsonl`` there grows by one line per finished episode.
        config: seed, budget, world, perception, faults, per-episode timeout.
        workers: parallel episodes (default: the number of cores); 1 with the process backend runs
            the episodes in this process.
        backend: "process" (a process pool) or "dask" (a Dask LocalCluster of ``workers``).
        scheduler: a Dask scheduler address (``tcp://HOST:PORT``); implies the Dask backend.
        resume: go on with the run already in ``out_dir``, skipping its finished episodes.
        retry_errors: with ``resume``, run again the episodes that raised or timed out there
            (prepare_run_dir).
        progress: show a tqdm bar with ETA on stderr.
        command: the command line that started this run, kept in DIR/run.json with the machine.
        hard_grace_s: seconds past the timeout after which a worker whose episode never returns
            (native code) is killed (the pool's) or restarted (Dask's, through its nanny) and the
            episode recorded as timed out.

    Returns:
        One record per scene (earlier ones from the log when resuming), sorted by scene index.
    """
    if backend not in ("process", "dask"):
        raise UserError(f"backend must be 'process' or 'dask', got {backend!r}")
    for i, scene in enumerate(scenes):
        if scene.goal is None:
            raise UserError(f"{scene.source}: scene {i} has no 'goal'; every scene of an evaluation needs one")
    if not scenes:
        raise UserError("the scene list is empty: an evaluation needs at least one scene")
    if workers is not None and workers < 1:
        raise UserError(f"workers must be at least 1, got {workers}")
    if retry_errors and not resume:
        raise UserError("--retry-errors runs again the failed episodes of a run: it goes with --resume")
    workers = workers or os.cpu_count() or 1
    out_dir = Path(out_dir)
    with ExitStack() as stack:
        # Connect first: an unreachable scheduler leaves the result folder untouched.
        client = stack.enter_context(_dask_client(workers, scheduler)) if scheduler or backend == "dask" else None
        done = prepare_run_dir(out_dir, scenes, config, resume, retry_errors)
        if command:
            record_command(out_dir, command)
        done_keys = {record_key(r) for r in done}
        tasks = [(i, s, config.options(i)) for i, s in enumerate(scenes)
                 if (i, episode_seed(config.seed, i)) not in done_keys]
        bar = _Progress(out_dir, len(scenes), done, progress)
        stack.callback(bar.close)
        if client is not None:
            _run_dask(tasks, episode_fn, config, client, bar, hard_grace_s)
        elif workers == 1:
            _run_serial(tasks, episode_fn, config, bar)
        else:
            _run_pool(tasks, episode_fn, config, workers, bar, hard_grace_s)
    return sorted(bar.records, key=lambda r: r["scene_index"])
