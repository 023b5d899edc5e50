import pytest

from relaff_drake.actions import Action, paper_actions, parse_action
from relaff_drake.errors import UserError


def test_parse_and_print_round_trip():
    a = parse_action(" tap( o1 , right, 10)")
    assert a == Action("tap", "o1", "right", 10.0)
    assert str(a) == "tap(o1,right,10)"
    assert a.direction == (1.0, 0.0)
    assert parse_action("tap(o1,left,20)").direction == (-1.0, 0.0)
    assert parse_action("push(o2,both,15)").arms_used == ("left", "right")


@pytest.mark.parametrize("text, message", [
    ("grasp(o1,right,10)", "unknown action 'grasp'"),
    ("tap(o1,both,10)", "tap takes arm left or right"),
    ("push(o1,right,90)", "outside"),
    ("tap o1", "expected KIND"),
])
def test_bad_actions_say_why(text, message):
    with pytest.raises(UserError, match=message):
        parse_action(text)


def test_paper_repertoire_has_ten_actions_per_object():
    assert len(paper_actions(["o1", "o2"])) == 20
