"""The exploration rig on the physics station (slow: Drake simulation and rendering)."""

import pytest

from relaff_drake import exploration as ex
from relaff_drake.scene import parse_scene
from relaff_drake.actions import Action

pytestmark = pytest.mark.slow


def test_a_right_arm_tap_on_a_pair_gives_a_consistent_row():
    from diagrams.exploration import simulate_episode

    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": -10.0, "y": 35.0},
                                     {"id": "o2", "model": "sprism_b", "x": -3.0, "y": 35.5}]})
    ep = ex.Episode(0, 0, scene, Action("tap", "o1", "right", 10.0))
    row = ex.outcome_row(ep, simulate_episode(ep))
    assert row.in_action_space, row.exec_note
    assert 5 < row.displX_main_true < 14 and abs(row.displY_main_true) < 3
    assert row.displX_sec_true > 1.5  # touching neighbour in the stroke's way moves too
    # Perceived effects are measured by stereo, not copied from the truth.
    assert row.displX_main != row.displX_main_true
    assert abs(row.displX_main - row.displX_main_true) < 2.0
    assert abs(row.distX - row.distX_true) < 2.0


def test_an_unreachable_object_is_recorded_outside_the_action_space():
    from diagrams.exploration import simulate_episode

    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": 45.0, "y": 70.0},
                                     {"id": "o2", "model": "sprism_b", "x": 0.0, "y": 30.0}]})
    ep = ex.Episode(0, 0, scene, Action("push", "o1", "right", 15.0))
    row = ex.outcome_row(ep, simulate_episode(ep))
    assert not row.in_action_space and row.displX_main_true is None
    assert row.exec_note
