"""The paper's motor and perceptual skill criteria against the ground truth."""

import pytest

from relaff_drake.actions import parse_action
from relaff_drake.errors import UserError
from relaff_drake.evaluation.criteria import EffectEnvelope, perception_ok
from relaff_drake.learning.schema import ExplorationRow, write_rows


def row(dx, dy, sdx=0.0, sdy=0.0, action="tap", arm="right", param=10.0, main="sprism", sec="sprism", ran=True,
        episode=0):
    return ExplorationRow(
        episode=episode, seed=0, main_id="o1", main_model=f"{main}_a", main_shape=main, sec_id="o2",
        sec_model=f"{sec}_a", sec_shape=sec, action=action, arm=arm, param=param, main_x=0, main_y=30,
        sec_x=5, sec_y=30, distX=5, distY=0, distX_true=5, distY_true=0, in_action_space=ran,
        displX_main=dx, displY_main=dy, displX_sec=sdx, displY_sec=sdy, displX_main_true=dx if ran else None,
        displY_main_true=dy if ran else None, displX_sec_true=sdx if ran else None, displY_sec_true=sdy if ran else None)


ROWS = [row(9.0, 0.5, episode=0), row(11.0, -0.5, 6.0, 0.2, episode=1), row(10.0, 0.0, 8.0, 0.0, episode=2),
        row(40, 40, ran=False, episode=3)]


def test_perception_within_two_centimetres():
    truth = {"o1": ((10.0, 40.0), (4.0, 8.0, 8.0)), "o2": ((-5.0, 30.0), (4.0, 14.5, 9.0))}
    assert perception_ok({"o1": ((11.9, 38.1), (4.5, 9.9, 8.0))}, truth)  # o2 missed: no property observed
    assert not perception_ok({"o1": ((12.1, 40.0), (4.0, 8.0, 8.0))}, truth)
    assert not perception_ok({"o1": ((10.0, 40.0), (4.0, 10.5, 8.0))}, truth)  # size off by 2.5
    assert not perception_ok({"o9": ((10.0, 40.0), (4.0, 8.0, 8.0))}, truth)  # an object that is not there
    with pytest.raises(ValueError, match="o1"):
        perception_ok({"o1": ((10.0, 40.0, 4.0), (4.0, 8.0, 8.0))}, truth)


def test_effects_inside_the_explored_boxes_are_seen(tmp_path):
    env = EffectEnvelope.from_rows(ROWS)
    tap = parse_action("tap(o1,right,10)")
    assert env.effect_observed(tap, "sprism", (10.5, 0.0))
    assert env.effect_observed(tap, "sprism", (11.9, 1.4))  # within the 1 cm margin
    assert not env.effect_observed(tap, "sprism", (13.0, 0.0))
    assert env.effect_observed(tap, "sprism", (10.0, 0.0), others=[("sprism", (7.0, 0.0)), ("bprism", (0.5, 0.2))])
    assert not env.effect_observed(tap, "sprism", (10.0, 0.0), others=[("sprism", (2.0, 3.0))])
    assert not env.effect_observed(tap, "sprism", (10.0, 0.0), others=[("bprism", (7.0, 0.0))])  # never seen move
    assert not env.effect_observed(tap, "sprism", (10.0, 0.0), main_rotation_deg=35)
    assert not env.effect_observed(parse_action("tap(o1,left,10)"), "sprism", (-10.0, 0.0))  # never explored
    assert not env.effect_observed(tap, "bprism", (10.0, 0.0))
    write_rows(tmp_path / "x.csv", ROWS)
    again = EffectEnvelope.from_csv(tmp_path / "x.csv")
    assert again.effect_observed(tap, "sprism", (10.5, 0.0)) and not again.effect_observed(tap, "sprism", (13.0, 0.0))


def test_no_executed_rows_is_refused():
    with pytest.raises(UserError, match="no executed exploration rows"):
        EffectEnvelope.from_rows([row(1, 1, ran=False)])
