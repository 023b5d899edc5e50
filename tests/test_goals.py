"""The goal library and users' goal files: loading, and the refusals with clear messages."""

import numpy as np
import pytest

from planning.domain import build_domain
from planning.goals import GOALS_DIR, load_goal, named_shapes
from relaff_drake.errors import UserError
from relaff_drake.evaluation.goals import goal_holds
from relaff_drake.scene import parse_scene

MODEL = "tests/fixtures/planner/paper_model.dc"


def everywhere(arm, kind, distance_cm, shape, x, y):  # reachable/6
    return np.ones(np.shape(x), bool)


def scene_of(*objs):
    return parse_scene({"objects": [{"id": f"o{i + 1}", "model": m, "x": x, "y": y}
                                    for i, (m, x, y) in enumerate(objs)]}, "test")


MIXED = scene_of(("sprism_a", -10, 30), ("bprism_a", 10, 30))


@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_library_goals_load_and_build(number):
    goal = load_goal(number)
    assert goal.path == GOALS_DIR / f"goal{number}.dc"
    d = build_domain(MIXED, goal, MODEL, reachable=everywhere)
    ok, _ = d.engine.holds(d.engine.prior(1, np.random.default_rng(0)), d.goal_query, np.random.default_rng(0))
    assert bool(ok[0]) == goal_holds(number, MIXED)


@pytest.mark.parametrize("xy, want", [
    ([(-10, 30), (10, 30)], [False, False, False, False]),  # sprism right of the bprism, not in the shelf
    ([(12, 45), (4, 45)], [True, True, True, True]),  # near, sprism left of bprism, both in the shelf
    ([(10, 44), (5, 37)], [True, True, False, False]),  # the bprism in front of the shelf line
])
def test_library_goals_agree_with_the_harness_goals(xy, want):
    scene = scene_of(("sprism_a", *xy[0]), ("bprism_a", *xy[1]))
    for number, expected in zip((1, 2, 3, 4), want):
        d = build_domain(scene, load_goal(number), MODEL, reachable=everywhere)
        ok, _ = d.engine.holds(d.engine.prior(1, np.random.default_rng(0)), d.goal_query, np.random.default_rng(0))
        assert bool(ok[0]) == expected == goal_holds(number, scene), number


def test_goal_naming_a_shape_the_scene_lacks_is_refused():
    only_sprisms = scene_of(("sprism_a", -10, 30), ("sprism_b", 10, 30))
    with pytest.raises(UserError, match=r"goal2.dc:\d+: goal 2 names the shape 'bprism', but no object in the "
                                        r"scene is a bprism \(the scene has sprism\)"):
        build_domain(only_sprisms, load_goal(2), MODEL, reachable=everywhere)


def test_goal_naming_an_unknown_shape_is_refused(tmp_path):
    f = tmp_path / "cube.dc"
    f.write_text("goal:t := shape(O, cube), inshelf(O):t.\n")
    with pytest.raises(UserError, match=r"cube.dc:1: .* names the shape 'cube', which is not a shape of the catalogue"):
        build_domain(MIXED, load_goal(goal_file=f), MODEL, reachable=everywhere)


def test_goal_with_an_unknown_predicate_is_refused(tmp_path):
    f = tmp_path / "typo.dc"
    f.write_text("% a typo\ngoal:t := object(O), inshelve(O):t.\n")
    with pytest.raises(UserError, match=r"typo.dc:2: unknown predicate inshelve/1:t"):
        build_domain(MIXED, load_goal(goal_file=f), MODEL, reachable=everywhere)


def test_goal_naming_an_object_not_in_the_scene_is_refused(tmp_path):
    f = tmp_path / "o7.dc"
    f.write_text("goal:t := inshelf(o1):t,\n    left(o7, o2):t.\n")
    with pytest.raises(UserError, match=r"o7.dc:1: .* names the object 'o7', which is not in the scene \(objects: o1, o2\)"):
        build_domain(MIXED, load_goal(goal_file=f), MODEL, reachable=everywhere)


def test_goal_file_without_goal_clause_is_refused(tmp_path):
    f = tmp_path / "nogoal.dc"
    f.write_text("target:t := inshelf(o1):t.\n")
    with pytest.raises(UserError, match="defines no goal:t clause") as e:
        load_goal(goal_file=f)
    # the example prints cleanly, and the relations need no include (they always come with a goal)
    message = str(e.value)
    assert '"goal:t := near(o1, o2):t."' in message and "\\" not in message
    assert "include" not in message and "near/2, left/2 and inshelf/1 are always available" in message


@pytest.mark.parametrize("kwargs, message", [
    ({}, "give a goal"), ({"number": 1, "goal_file": "x.dc"}, "not both"), ({"number": 5}, "goals 1, 2, 3, 4"),
    ({"goal_file": "/nonexistent/g.dc"}, "no such goal file"),
])
def test_bad_goal_arguments(kwargs, message):
    with pytest.raises(UserError, match=message):
        load_goal(**kwargs)


def test_user_goal_file_uses_the_relations_without_include(tmp_path):
    f = tmp_path / "mine.dc"
    f.write_text("goal:t := inshelf(o1):t, left(o1, o2):t.\n")
    goal = load_goal(goal_file=f)
    assert named_shapes(goal) == []
    far = scene_of(("sprism_a", 10, 45), ("bprism_a", -10, 30))
    d = build_domain(far, goal, MODEL, reachable=everywhere)
    ok, _ = d.engine.holds(d.engine.prior(1, np.random.default_rng(0)), d.goal_query, np.random.default_rng(0))
    assert ok[0]


def test_goal_file_with_a_syntax_error_names_its_line(tmp_path):
    f = tmp_path / "bad.dc"
    f.write_text("goal:t := inshelf(o1):t,\n")
    with pytest.raises(UserError, match="bad.dc"):
        load_goal(goal_file=f)
