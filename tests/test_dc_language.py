"""Parsing, includes, directives, checks and CLI errors of the DC dialect."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from relaff_drake.cli import main
from relaff_drake.dc import DCError, DCSyntaxError, Program, ReferenceEngine, VectorEngine, probability

FIX = Path(__file__).parent / "fixtures" / "dc"


def test_syntax_error_names_file_line_column(tmp_path):
    f = tmp_path / "bad.dc"
    f.write_text("a.\nb(X) := c(X\n.\n")
    with pytest.raises(DCSyntaxError, match=r"bad\.dc:3:1: syntax error: unexpected '\.'; expected .*"):
        Program.from_file(f)


def test_necks_facts_comments_and_directives(tmp_path):
    (tmp_path / "lib.dc").write_text("% a library\nq(1). q(2).\n")
    main_dc = tmp_path / "main.dc"
    main_dc.write_text(":- use_module(library(lists)).\n:- include('lib.dc').\n"
                       "p(X) <- q(X).\nr(X) :- q(X), X > 1.\ns := true.\nt.\n")
    p = Program.from_file(main_dc)
    assert len(p.clauses) == 6
    assert p.notes == [f"{main_dc}:1: note: skipped directive ':- use_module(library(lists)).'"]
    eng = ReferenceEngine(p)
    assert probability(eng, "p(1), r(2), \\+ r(1), s, t", n=1, seed=0) == 1.0


def test_missing_include_and_unknown_distribution(tmp_path):
    f = tmp_path / "m.dc"
    f.write_text("\n:- include('nope.dc').\n")
    with pytest.raises(DCError, match=r"m\.dc:2: included file .*nope\.dc does not exist"):
        Program.from_file(f)
    with pytest.raises(DCError, match=r"x\.dc:1: unknown distribution normal\(0,1\)"):
        Program.from_text("a ~ normal(0, 1).", "x.dc")


def test_unstratified_negation_is_refused_with_the_cycle():
    p = Program.from_text("o(a).\np(X):t := o(X), \\+ q(X):t.\nq(X):t := o(X), p(X):t.\n", "n.dc")
    with pytest.raises(DCError, match=r"negation is not stratified: p/1:t depends on \\\+ q/1:t"):
        VectorEngine(p)


@pytest.mark.parametrize("text,msg", [
    ("a := b.", r"unknown predicate b/0"),
    ("x:t ~ val(1). a := x:t ~= 1.", r"uses time :t in a clause without time"),
    ("x:0 ~ val(1). y:t+1 ~ val(V) := x:t ~= V, y:t+1 ~= _.", r"uses time :t\+1"),
    ("f(1). a := f(X) ~= 1.", r"f/1 is not a random variable"),
    ("x:0 ~ val(1). x:t ~ val(2).", r"a predicate is either state"),
    ("x ~ val(1). x := true.", r"x/0 is a deterministic predicate here but a random variable"),
])
def test_program_checks(text, msg):
    with pytest.raises(DCError, match=msg):
        VectorEngine(Program.from_text(text))


def test_a_predicate_nothing_defines_is_its_own_error_kind():
    # Callers (relaff query's --scene hint) tell a missing fact by its kind and name, not the wording.
    from relaff_drake.dc import UndefinedPredicate

    for text, name in (("a := b.", "b/0"), ("x:0 ~ val(1). y:t+1 ~ val(1) := z(o1):t.", "z/1")):
        with pytest.raises(UndefinedPredicate) as info:
            VectorEngine(Program.from_text(text))
        assert info.value.predicate == name
    with pytest.raises(DCError, match=r"defined without time") as info:  # defined, but used with a time
        VectorEngine(Program.from_text("b. x:0 ~ val(1). y:t+1 ~ val(1) := b:t."))
    assert not isinstance(info.value, UndefinedPredicate)


def test_unbound_variable_in_arithmetic():
    p = Program.from_text("x ~ val(Y) := Y is Z + 1.", "u.dc")
    for make in (VectorEngine, ReferenceEngine):
        with pytest.raises(DCError, match=r"u\.dc:1: unbound variable Z in arithmetic"):
            probability(make(p), "x ~= _", n=10, seed=0)


def test_findall_over_static_facts_vectorises():
    p = Program.from_text("o(a). o(b). o(c). n ~ val(N) := findall(X, o(X), L), length(L, N).")
    assert probability(VectorEngine(p), "n ~= 3", n=10, seed=0) == 1.0


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_query_json(capsys):
    code, out, _ = run_cli(capsys, "query", str(FIX / "push_displ.dc"), "--query", "displ(o1) ~= D, D > 6",
                           "--samples", "100000", "--seed", "3", "--json")
    assert code == 0
    d = json.loads(out)
    assert set(d) == {"probability", "samples"} and d["samples"] == 100000
    assert abs(d["probability"] - 0.00135) < 0.0005
    code, out, _ = run_cli(capsys, "query", str(FIX / "push_displ.dc"), "--expect", "displ(o1)", "--json",
                           "--engine", "reference", "--samples", "400")
    assert code == 0 and abs(json.loads(out)["expectation"] - 3) < 0.25


def test_cli_rollout_json(capsys, tmp_path):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"frame": "table", "objects": [
        {"id": "or", "model": "sprism_a", "x": -10.11, "y": 42.70},
        {"id": "ol", "model": "sprism_b", "x": -3.17, "y": 44.60}]}))
    code, out, _ = run_cli(capsys, "rollout", str(FIX / "tap_model.dc"), "--scene", str(scene),
                           "--action", "tap(or,right,10)", "--action", "tap(or,right,10)",
                           "--query", "left(ol, or):t", "--json", "--samples", "2000")
    assert code == 0 and json.loads(out) == {"probability": 1.0, "samples": 2000}


@pytest.mark.parametrize("argv,msg", [
    (["query", "FIX/push_displ.dc", "--query", "nothing(o1)"], "unknown predicate nothing/1"),
    (["query", "FIX/push_displ.dc", "--query", "displ(o1) ~= D, D >"], "syntax error: unexpected"),
    (["query", "FIX/push_displ.dc", "--query", "displ(o1) ~= D, D > 6", "--evidence", "displ(o1) ~= far"],
     "probability zero"),
    (["query", "FIX/missing.dc", "--query", "a"], "cannot read program"),
    (["rollout", "FIX/tap_model.dc", "--action", "tap(o9,right,10)", "--query", "goal:t"], "unknown constant(s) o9"),
])
def test_cli_errors_exit_2_one_line(capsys, argv, msg):
    argv = [a.replace("FIX", str(FIX)) for a in argv]
    code, _out, err = run_cli(capsys, *argv)
    assert code == 2 and msg in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("query, where", [
    ("displ(o1) ~= D, D >", "column 20: syntax error: unexpected end of the query"),  # 19 characters
    ("displ(o1) ~= D, D > 6.", None),  # a final '.' is allowed
    ("displ(o1 ~= D", "column 14: syntax error: unexpected end of the query; expected ')', ','"),
    ("displ(o1) ~= D, ) > 6", "column 17: syntax error: unexpected ')'"),
    ("  displ(o1) $ D", "column 13: syntax error: unexpected character '$'"),  # the user's columns
])
def test_query_syntax_errors_point_into_the_query(capsys, query, where):
    code, _out, err = run_cli(capsys, "query", str(FIX / "push_displ.dc"), "--query", query, "--samples", "10")
    if where is None:
        assert code == 0
        return
    assert code == 2 and f"query {query!r}, {where}" in err and err.count("\n") == 1


def test_query_without_a_scene_says_the_program_needs_one(capsys, tmp_path):
    # default.dc's transition uses object/1, which only a scene defines: the shipped file is fine
    default = FIX.parents[2] / "models" / "affordances" / "default.dc"
    code, _out, err = run_cli(capsys, "query", str(default), "--expect", "coordX(o1):t")
    assert code == 2 and err.count("\n") == 1
    assert "transition.dc:10: unknown predicate object/1 (no clause defines it)" in err  # the reason stays
    assert "object/1 comes from a scene: give --scene SCENE.json" in err
    # a program that defines object/1 itself gets no such hint
    f = tmp_path / "p.dc"
    f.write_text("object(o1).\np ~ gaussian(0, 1) := object(o1), q.\n")
    code, _out, err = run_cli(capsys, "query", str(f), "--query", "p ~= _")
    assert code == 2 and "unknown predicate q/0" in err and "--scene" not in err


def test_cli_falls_back_to_reference_with_a_warning(capsys, tmp_path):
    f = tmp_path / "mv.dc"
    f.write_text("m ~ gaussian([0, 0], [1, 0, 0, 1]).\n")
    code, out, err = run_cli(capsys, "query", str(f), "--query", "m ~= _", "--samples", "50", "--json")
    assert code == 0 and json.loads(out)["probability"] == 1.0
    assert "warning: the vectorised engine cannot run this program" in err


def test_relaff_entry_point_runs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "relaff_drake.cli", "query", str(FIX / "push_displ.dc"),
                        "--expect", "displ(o1)", "--samples", "1000"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("E(displ(o1)) = ")


def test_time_suffixes_in_queries():
    p = Program.from_text("x:0 ~ gaussian(0, 1). x:t+1 ~ val(Y) := x:t ~= X, Y is X + 10, action(go).")
    for make in (VectorEngine, ReferenceEngine):
        eng = make(p)
        # at time 0, :0 and :t are the same time; evidence may name either
        assert probability(eng, "x:0 ~= A, x:t ~= B, A =:= B", ["x:0 ~= 0.5"], n=20, seed=0) == 1.0
        assert probability(eng, "x:t ~= X, X > 5", n=50, seed=0, actions=["go"]) == 1.0
        with pytest.raises(DCError, match="refers to time 0"):
            probability(eng, "x:0 ~= _", n=5, seed=0, actions=["go"])
