"""relaff query / relaff rollout on programs that call reachable/4 or reachable/6: the IK maps'
built-ins are there (the same action spaces relaff plan uses), registered only when the program or
query calls them."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from relaff_drake.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENE = {"frame": "table", "objects": [{"id": "o1", "model": "sprism_a", "x": 10.0, "y": 35.0},
                                       {"id": "o2", "model": "sprism_a", "x": -30.0, "y": 64.0}]}
PROGRAM = """
reach_tap(O):t := object(O), coordX(O):t ~= X, coordY(O):t ~= Y, member(Arm, [left, right]), reachable(Arm, tap, X, Y).
coordX(O):t+1 ~ val(X) := coordX(O):t ~= X0, action(tap(O, right, D)), X is X0 + D.
coordX(O):t+1 ~ val(X) := coordX(O):t ~= X0, action(tap(O, left, D)), X is X0 - D.
coordX(O):t+1 ~ val(X) := coordX(O):t ~= X, \\+ action(tap(O, _, _)).
coordY(O):t+1 ~ val(Y) := coordY(O):t ~= Y.
"""


def _files(tmp_path, program=PROGRAM):
    (tmp_path / "scene.json").write_text(json.dumps(SCENE))
    (tmp_path / "reach.dc").write_text(program)
    return str(tmp_path / "reach.dc"), str(tmp_path / "scene.json")


def _expected(arm, kind, x, y):
    from planning.domain import action_spaces

    return float(bool(action_spaces().start_only(arm, kind, x, y)))


def _json(capsys):
    return json.loads(capsys.readouterr().out)["probability"]


@pytest.mark.parametrize("engine", ["vectorized", "reference"])
def test_query_calls_the_ik_maps(tmp_path, capsys, engine):
    prog, scene = _files(tmp_path)
    for o, x, y in (("o1", 10.0, 35.0), ("o2", -30.0, 64.0)):
        want = max(_expected("left", "tap", x, y), _expected("right", "tap", x, y))
        assert main(["query", prog, "--scene", scene, "--query", f"reach_tap({o}):t", "--samples", "20",
                     "--engine", engine, "--json"]) == 0
        assert _json(capsys) == want
    # in the query text itself, with no clause of the program calling it
    (tmp_path / "p.dc").write_text("p.\n")
    assert main(["query", str(tmp_path / "p.dc"), "--query", "reachable(right, push, 0, 30)", "--samples", "5", "--json"]) == 0
    assert _json(capsys) == _expected("right", "push", 0.0, 30.0)


def test_rollout_sees_reachability_change(tmp_path, capsys):
    # o1 at x = 10 is outside the right arm's tap space; a left tap of 20 cm brings it to x = -10,
    # inside; rollout evaluates reachable/4 at the final time
    prog, scene = _files(tmp_path)
    assert (_expected("right", "tap", 10.0, 35.0), _expected("right", "tap", -10.0, 35.0)) == (0.0, 1.0)
    q = "coordX(o1):t ~= X, coordY(o1):t ~= Y, reachable(right, tap, X, Y)"
    for actions, want in ((["tap(o1,right,20)"], 0.0), (["tap(o1,left,20)"], 1.0)):
        assert main(["rollout", prog, "--scene", scene, "--action", *actions, "--query", q,
                     "--samples", "10", "--json"]) == 0
        assert _json(capsys) == want


def test_query_calls_the_whole_stroke_action_spaces(tmp_path, capsys):
    # reachable/6, as planning/applicability.dc asks it: a 20 cm right tap of a small prism at x = 0 is
    # cut short by the arm's reach, the 10 cm one is not; reachable/4 (the start) says yes to both
    from planning.domain import action_spaces

    spaces = action_spaces()
    assert spaces("right", "tap", 10, "sprism", 0.0, 40.0) and not spaces("right", "tap", 20, "sprism", 0.0, 40.0)
    (tmp_path / "p.dc").write_text("p.\n")
    for d, want in ((10, 1.0), (20, 0.0)):
        assert main(["query", str(tmp_path / "p.dc"), "--query", f"reachable(right, tap, {d}, sprism, 0, 40)",
                     "--samples", "5", "--json"]) == 0
        assert _json(capsys) == want


def test_a_program_defining_reachable_keeps_its_own(tmp_path, capsys):
    prog, scene = _files(tmp_path, "reachable(_, _, _, _) := fail.\n" + PROGRAM)
    assert main(["query", prog, "--scene", scene, "--query", "reach_tap(o1):t", "--samples", "5", "--json"]) == 0
    assert _json(capsys) == 0.0


def test_programs_without_reachable_do_not_import_planning(tmp_path):
    (tmp_path / "p.dc").write_text("x ~ gaussian(0, 1).\n")
    code = ("import sys; from relaff_drake.cli import main; "
            f"main(['query', {str(tmp_path / 'p.dc')!r}, '--query', 'x ~= X, X > 0', '--samples', '10']); "
            "print('planning' in sys.modules, 'planning.reachability' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False False"


@pytest.mark.parametrize("engine", ["vectorized", "reference"])
def test_a_program_defining_reachable_4_keeps_it_while_reachable_6_is_the_built_in(tmp_path, capsys, engine):
    # p calls the program's own reachable/4 (never true); q, a clause of constants, the built-in /6
    # (the reference prover passes the distance as an array)
    (tmp_path / "p.dc").write_text("reachable(_, _, _, _) := fail.\np := reachable(right, tap, 0, 40).\n"
                                   "q := reachable(right, tap, 10, sprism, 0, 40).\n")
    for query, want in (("p", 0.0), ("q", 1.0)):
        assert main(["query", str(tmp_path / "p.dc"), "--query", query, "--samples", "3", "--engine", engine,
                     "--json"]) == 0
        assert _json(capsys) == want


def test_action_spaces_take_a_distance_per_particle():
    import numpy as np

    from planning.domain import action_spaces

    spaces = action_spaces()
    d = np.array([10.0, 20.0, 10.0, 20.0])
    got = spaces("right", "tap", d, "sprism", np.zeros(4), np.full(4, 40.0))
    assert got.tolist() == [True, False, True, False]
