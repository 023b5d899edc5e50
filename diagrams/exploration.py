"""The exploration rig: one exploratory action in the physics station, seen by the stereo eyes.

``simulate_episode(episode)`` is the "drake" simulator of `relaff explore` (relaff_drake/commands/explore.py
passes it to relaff_drake/exploration.run_exploration):

1. the station simulates the action (diagrams/run_action.simulate_action) on the true scene; the
   executor plans the hand strokes with Drake's InverseKinematics, and an action with no IK
   solution is not executed: the row records it outside the action space (the paper's section
   4.1 learns action spaces exactly so; the precomputed maps are not consulted here), and neither
   is one whose stroke the executor cut short because the hand left the arm's reach;
2. the eyes render the scene before and after (diagrams/camera_rig: the table, the boxes and the two
   eyes, no arms: the arms are back at home after an action) and stereo perception
   (perception/pipeline.StereoPerceiver) measures each object's centre: the perceived effects.
"""

from __future__ import annotations

from relaff_drake.exploration import Episode, Outcome
from relaff_drake.scene import Scene


def perceive_centres(scene: Scene) -> dict[str, tuple[float, float] | None]:
    """Each object's perceived centre (x, y) in cm, None for an object perception missed."""
    from diagrams.camera_rig import render
    from perception.pipeline import StereoPerceiver

    images = render(scene)
    perceiver = StereoPerceiver(images.rig, {o.id: o.color for o in scene.objects})
    seen = {o.id: o for o in perceiver.perceive(images.left_rgb, images.right_rgb).objects}
    return {oid: (seen[oid].x, seen[oid].y) if oid in seen and seen[oid].detected else None
            for oid in scene.ids}


def simulate_episode(ep: Episode) -> Outcome:
    """Simulate and perceive one exploratory action (see the module docstring)."""
    from diagrams.run_action import simulate_action
    from planning.motor_skills import STROKE_CUT_SHORT, ActionUnreachable

    scene = ep.scene
    seen_before = perceive_centres(scene)
    true_before = {o.id: (o.x, o.y) for o in scene.objects}
    try:
        out = simulate_action(scene, ep.action, check_reach=False)
    except ActionUnreachable as e:
        return Outcome(False, true_before, None, seen_before, None, note=f"no IK solution: {e}")
    cut = [n for n in out.status.notes if n == STROKE_CUT_SHORT]
    if cut:
        # IK failed along the stroke: the object is not in the action space of this action (the
        # paper's definition; planning's reach maps test the start and the end of the stroke too).
        dx, dy = out.displacement(ep.action.obj)
        return Outcome(False, true_before, None, seen_before, None,
                       note=f"{cut[0]} (the main object moved {dx:.1f}, {dy:.1f} cm)")
    # The station settles the boxes on the table before the action: measure from its own start.
    true_before = {k: (v[0], v[1]) for k, v in out.before.items()}
    true_after = {k: (v[0], v[1]) for k, v in out.after.items()}
    seen_after = perceive_centres(scene.with_poses(out.after))
    notes = list(out.status.notes)
    if out.status.stopped_by_force:
        notes.insert(0, f"force stop on {out.status.stopped_by_force}")
    return Outcome(True, true_before, true_after, seen_before, seen_after, note="; ".join(notes))
