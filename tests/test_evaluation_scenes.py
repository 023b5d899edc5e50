"""Goal predicates and the scene-list generator of `relaff scenes`."""

from pathlib import Path

import pytest

from relaff_drake.cli import main
from relaff_drake.evaluation.goals import Placed, goal_holds
from relaff_drake.evaluation.scenegen import (
    WORKSPACE_X_CM, WORKSPACE_Y_CM, GenerationSpec, estimate_actions, generate_scenes,
)
from relaff_drake.scene import load_scene_list, parse_scene

S, B = "sprism", "bprism"


@pytest.mark.parametrize("goal, objs, holds", [
    (1, [Placed(S, 0, 30), Placed(B, 9.9, 30)], True),
    (1, [Placed(S, 0, 30), Placed(B, 10.0, 30)], False),  # near is strictly below 10 cm
    (1, [Placed(S, 0, 30), Placed(B, 6, 38)], False),  # exactly 10 cm apart: not near
    (2, [Placed(S, 5, 30), Placed(B, 4.9, 50), Placed(B, -20, 25)], True),
    (2, [Placed(S, 5, 30), Placed(B, 5, 50)], False),  # left is strict
    (2, [Placed(B, 5, 30), Placed(B, 9, 50)], True),  # no sprism: holds vacuously
    (3, [Placed(S, 10, 41), Placed(B, 0, 45), Placed(S, -10, 20)], True),
    (3, [Placed(S, 10, 40), Placed(B, 0, 45)], False),  # y = 40 is not in the shelf
    (3, [Placed(S, -1, 50), Placed(B, 0, 45)], False),
    (4, [Placed(S, 10, 41), Placed(B, 0, 45), Placed(S, 20, 55)], True),
    (4, [Placed(S, 10, 41), Placed(B, 0, 45), Placed(S, 20, 35)], False),
    (4, [Placed(S, 10, 41), Placed(B, 11, 45)], False),
])
def test_goal_predicates(goal, objs, holds):
    assert goal_holds(goal, objs) is holds


def test_idealised_action_counts():
    # two objects 25 cm apart in x: one 20 cm tap leaves 5 cm
    assert estimate_actions(1, [Placed(S, -25, 30), Placed(B, 0, 30)]) == 1
    # goal 2: one sprism 30 cm right of the bprism needs two taps (or one each)
    assert estimate_actions(2, [Placed(S, -15, 30), Placed(B, 15, 30)]) == 2
    # goal 4: two objects outside the shelf, in order: two pushes
    assert estimate_actions(4, [Placed(S, 10, 30), Placed(B, -10, 30)]) == 2
    # goal 4: out of the budget
    assert estimate_actions(4, [Placed(S, -25, 21), Placed(B, 25, 21)], budget=4) is None
    assert estimate_actions(3, [Placed(S, 10, 50), Placed(B, 0, 45)]) == 0


@pytest.fixture(scope="module")
def paper_list():
    spec = GenerationSpec(seed=42, configs=10)
    return spec, generate_scenes(spec)


def test_generated_scenes_follow_the_protocol(paper_list):
    spec, made = paper_list
    assert len(made) == 4 * 3 * 10
    cells = {}
    for scene, count in made:
        cells[(scene.goal, len(scene.objects))] = cells.get((scene.goal, len(scene.objects)), 0) + 1
        assert not goal_holds(scene.goal, scene)
        assert 1 <= count <= spec.max_actions
        shapes = {o.shape for o in scene.objects}
        if scene.goal >= 2:
            assert {S, B} <= shapes
        for o in scene.objects:
            assert WORKSPACE_X_CM[0] <= o.x <= WORKSPACE_X_CM[1] and WORKSPACE_Y_CM[0] <= o.y <= WORKSPACE_Y_CM[1]
    assert set(cells.values()) == {10}


def test_generation_is_reproducible_and_prefix_stable(paper_list):
    spec, made = paper_list
    again = generate_scenes(spec)
    assert [s.to_dict() for s, _ in again] == [s.to_dict() for s, _ in made]
    fewer = generate_scenes(GenerationSpec(seed=42, configs=3, goals=(2,), objects=(3,)))
    first = [s for s, _ in made if s.goal == 2 and len(s.objects) == 3][:3]
    assert [s.to_dict() for s, _ in fewer] == [s.to_dict() for s in first]
    other = generate_scenes(GenerationSpec(seed=43, configs=1, goals=(2,), objects=(3,)))
    assert other[0][0].to_dict() != first[0].to_dict()


def test_relaff_scenes_writes_a_valid_list(tmp_path, capsys):
    out = tmp_path / "list.json"
    assert main(["scenes", "--goals", "1,3", "--objects", "2,6", "--configs", "2", "--seed", "1",
                 "--out", str(out)]) == 0
    scenes = load_scene_list(out)
    assert [(s.goal, len(s.objects)) for s in scenes] == [(1, 2)] * 2 + [(1, 6)] * 2 + [(3, 2)] * 2 + [(3, 6)] * 2
    assert scenes[0].name == "g1_n2_c00"
    assert "wrote 8 scenes" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--goals", "5"], "goal 5 is not one of"),
    (["--goals", "1,x"], "comma-separated integers"),
    (["--objects", "1"], "between 2 and 18"),
    (["--shapes", "sprism", "--goals", "2"], "need both 'sprism' and 'bprism'"),
    (["--shapes", "cube"], "unknown shape 'cube'"),
])
def test_relaff_scenes_refuses_bad_arguments(tmp_path, capsys, args, message):
    assert main(["scenes", *args, "--out", str(tmp_path / "l.json")]) == 2
    assert message in capsys.readouterr().err


def _dc_engines():
    """The DC engines (reference and vectorised) and the probability query, once they exist."""
    try:
        from relaff_drake.dc.program import Program
        from relaff_drake.dc.query import probability
        from relaff_drake.dc.reference import ReferenceEngine
        from relaff_drake.dc.vectorized import VectorEngine
    except ImportError as e:
        pytest.skip(f"the DC engine is not built yet ({e}); this test compares planning/goals/*.dc with "
                    "relaff_drake/evaluation/goals.py once it is")
    return Program, probability, (ReferenceEngine, VectorEngine)


BOUNDARY_SCENES = [  # where a strict/non-strict slip would show: 10 cm apart, y = 40, equal x
    [("sprism_a", 0, 30), ("bprism_a", 6, 38)],
    [("sprism_a", 5, 41), ("bprism_a", 5, 60)],
    [("sprism_a", 9, 40), ("bprism_a", -9, 55)],
    [("sprism_a", 9, 40.1), ("bprism_a", -9, 55), ("bprism_b", -20, 20)],
    [("bprism_a", 0, 30), ("bprism_b", 20, 50)],  # no sprism
]


def test_dc_goal_clauses_agree_with_the_python_predicates(paper_list):
    Program, probability, engines = _dc_engines()
    goals_dir = Path(__file__).resolve().parents[1] / "planning" / "goals"
    if not goals_dir.exists():
        pytest.skip("planning/goals/ (the DC goal library) is not there yet")
    boundary = [parse_scene({"objects": [{"id": f"o{i + 1}", "model": m, "x": x, "y": y}
                                          for i, (m, x, y) in enumerate(objs)]}, f"boundary[{k}]")
                for k, objs in enumerate(BOUNDARY_SCENES)]
    scenes = boundary + [s for s, _ in paper_list[1][::4]]
    for scene in scenes:
        for goal in (1, 2, 3, 4):
            program = Program.from_file(goals_dir / f"goal{goal}.dc")
            program.add_scene(scene)
            for engine in engines:
                p = probability(engine(program), "goal:t", n=1, seed=0)
                assert (p == 1.0) == goal_holds(goal, scene), (scene.name or scene.source, goal, engine.__name__, p)


def test_a_reach_filter_keeps_only_scenes_it_accepts():
    spec = GenerationSpec(goals=(2, 4), objects=(3,), configs=4, seed=8)
    reach = lambda o: o.x < 10 and o.y < 50  # noqa: E731  (a stand-in for the arms' action spaces)
    made = generate_scenes(spec, reach)
    assert all(reach(o) for s, _ in made for o in s.objects)
    assert [s.to_dict() for s, _ in made] != [s.to_dict() for s, _ in generate_scenes(spec)]


def test_relaff_scenes_reachable_uses_the_ik_maps_or_says_they_are_missing(tmp_path, capsys):
    code = main(["scenes", "--goals", "1", "--objects", "2", "--configs", "2", "--reachable",
                 "--out", str(tmp_path / "l.json")])
    if code == 2:
        assert "--reachable" in capsys.readouterr().err
    else:
        assert code == 0 and len(load_scene_list(tmp_path / "l.json")) == 2
