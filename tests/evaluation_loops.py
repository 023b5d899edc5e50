"""Hand-written episode functions for the evaluation tests (no Drake, no planner): their outcome
is a function of the episode's seed alone, like a real loop's must be."""

from __future__ import annotations

import os
import time

import numpy as np


def seeded_loop(scene, goal, options):
    """A pretend loop: success, actions and skills drawn from the episode seed."""
    rng = np.random.default_rng(options.seed)
    n = int(rng.integers(1, options.max_actions + 1))
    motor = [bool(v) for v in rng.random(n) < 0.85]
    seen = [bool(v) for v in rng.random(n + 1) < 0.9]
    return {"success": bool(rng.random() < 0.7), "actions": [f"tap({scene.objects[0].id},right,10)"] * n,
            "motor_ok": all(motor), "perception_ok": all(seen), "plan_seconds": [0.001] * n,
            "motor_ok_steps": motor, "perception_ok_steps": seen, "faults_seen": options.faults.to_dict()}


def flaky_loop(scene, goal, options):
    """Raises on every third scene, returns a malformed record on scene 5, else as seeded_loop."""
    if options.scene_index % 3 == 1:
        raise RuntimeError(f"the hand slipped on {scene.name}")
    if options.scene_index == 5:
        return {"success": "yes"}
    return seeded_loop(scene, goal, options)


def slow_loop(scene, goal, options):
    """Scene 0 hangs (in Python) far past any test timeout; the others are quick."""
    if options.scene_index == 0:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            time.sleep(0.01)
    return seeded_loop(scene, goal, options)


def interrupting_loop(scene, goal, options):
    """Like seeded_loop, but a Ctrl-C arrives during scene 3 (a user stopping the run)."""
    if options.scene_index == 3:
        raise KeyboardInterrupt
    return seeded_loop(scene, goal, options)


def paced_loop(scene, goal, options):
    """seeded_loop taking 0.3 s an episode, so a run can be interrupted half-way."""
    time.sleep(float(os.environ.get("RELAFF_TEST_EPISODE_S", "0.3")))
    return seeded_loop(scene, goal, options)


def crashing_loop(scene, goal, options):
    """Scene 2 kills its worker process outright (as a crash in native code would)."""
    if options.scene_index == 2:
        os._exit(3)
    return seeded_loop(scene, goal, options)


def perception_faults_only_loop(scene, goal, options):
    """A loop that applies only the perception faults, and says so."""
    return seeded_loop(scene, goal, options)


perception_faults_only_loop.supported_faults = {"perception_noise_cm", "missed_detection"}


def native_hang_loop(scene, goal, options):
    """Scene 1 blocks in one C call (time.sleep), which no Python-level timeout interrupts."""
    if options.scene_index == 1:
        time.sleep(120)
    return seeded_loop(scene, goal, options)


def brief_native_hang_loop(scene, goal, options):
    """As native_hang_loop, but scene 1 blocks for 6 s only: long past a sub-second timeout, short
    enough that an in-process cluster, which cannot stop the thread, closes soon after."""
    if options.scene_index == 1:
        time.sleep(6)
    return seeded_loop(scene, goal, options)


def busy_after_hang_loop(scene, goal, options):
    """Scene 0 blocks in C for 60 s; scenes 1 and 2 compute for 2 and 2.5 s (a healthy episode that
    a worker's restart may make the scheduler run again)."""
    i = options.scene_index
    if i == 0:
        time.sleep(60)
    elif i in (1, 2):
        end = time.monotonic() + (2.0 if i == 1 else 2.5)
        while time.monotonic() < end:
            pass
    return seeded_loop(scene, goal, options)
