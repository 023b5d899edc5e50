"""relaff query: the probability of a body, or the expectation of a random variable, given evidence,
under a DC program (optionally with a scene's facts added)."""

from __future__ import annotations

import json

from relaff_drake.errors import UserError

# The facts a scene adds (add_common's --scene): a program that uses them needs one.
SCENE_FACTS = ("object/1", "shape/2")


def add_arguments(parser) -> None:
    parser.add_argument("program", help="the DC program (.dc)")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--query", help='a body, e.g. "displ(o1) ~= D, D > 6"')
    what.add_argument("--expect", help='a ground random variable, e.g. "displ(o1)"')
    add_common(parser)


def add_common(parser) -> None:
    parser.add_argument("--evidence", action="append", default=[], metavar="'T ~= V'",
                        help="evidence (repeatable), e.g. \"coordX(o1):t ~= 3.5\"")
    parser.add_argument("--scene", help="a scene file: adds object/1, shape/2, coordX(Id):0 and coordY(Id):0")
    parser.add_argument("--samples", type=int, default=10000, help="number of samples (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--engine", choices=("vectorized", "reference"), default="vectorized")
    parser.add_argument("--json", action="store_true", help="print JSON")


def load_program(args):
    """The program with the scene's facts; skipped-directive notes go to stderr."""
    from relaff_drake.dc import Program

    program = Program.from_file(args.program)
    if args.scene:
        from relaff_drake.scene import load_scene
        program.add_scene(load_scene(args.scene))
    program.warn_notes()
    if args.samples < 1:
        raise UserError(f"--samples must be >= 1, got {args.samples}")
    return program


def scene_hint(args, error: UserError) -> UserError:
    """``error``, with a hint to give --scene when none was given and the error is that a scene's
    fact is undefined (so it does not read as if the program file were broken)."""
    from relaff_drake.dc import UndefinedPredicate

    if args.scene is None and isinstance(error, UndefinedPredicate) and error.predicate in SCENE_FACTS:
        return UserError(f"{error}; {error.predicate} comes from a scene: give --scene SCENE.json")
    return error


def registry_for(program, texts=()):
    """The built-ins for ``program``: the default ones, plus ``reachable/4`` and ``reachable/6`` (the
    IK maps' action spaces, as ``relaff plan`` uses them) when the program or a query/evidence text
    calls one that the program does not define. The planning package (and the maps) are imported
    only then.

    Args:
        program: the parsed program.
        texts: query / evidence bodies given on the command line.
    Returns:
        A PredicateRegistry.
    """
    from relaff_drake.dc import REGISTRY
    from relaff_drake.dc.check import walk
    from relaff_drake.dc.parser import parse_term
    from relaff_drake.dc.terms import Struct

    defined = {c.key[1] for c in program.clauses if c.key[0] == "reachable"}
    bodies = [g for c in program.clauses for g in c.body]
    for text in texts:
        try:
            bodies.extend(parse_term(text, "query"))
        except Exception:  # noqa: BLE001 -- a bad text is reported by the query itself
            continue
    uses = {len(t.args) for g in bodies for _k, t, _time, _n in walk(g)
            if isinstance(t, Struct) and t.functor == "reachable" and len(t.args) in (4, 6)} - defined
    if not uses:
        return REGISTRY
    from planning.domain import planning_registry

    return planning_registry(arities=tuple(sorted(uses)))


def make_engine(program, kind: str, actions=(), registry=None):
    """The requested engine; a program the vectorised engine refuses runs on the reference engine
    with a warning (never a silently different answer)."""
    import sys

    from relaff_drake.dc import ReferenceEngine, VectorEngine, VectorizeError

    if kind == "vectorized":
        try:
            return VectorEngine(program, actions=actions, registry=registry)
        except VectorizeError as e:
            print(f"warning: the vectorised engine cannot run this program ({e}); using the reference engine",
                  file=sys.stderr)
    return ReferenceEngine(program, registry=registry)


def run_with_fallback(fn, engine, program):
    """Run ``fn(engine)``; if the vectorised engine refuses a query at compile time, rerun on the
    reference engine with a warning."""
    import sys

    from relaff_drake.dc import ReferenceEngine, VectorizeError

    try:
        return fn(engine), engine
    except VectorizeError as e:
        if engine.name == "reference":
            raise
        print(f"warning: the vectorised engine cannot run this query ({e}); using the reference engine",
              file=sys.stderr)
        ref = ReferenceEngine(program, registry=engine.registry)
        return fn(ref), ref


def print_result(args, key: str, value: float, what: str, engine, ess: float | None = None) -> None:
    if args.json:
        print(json.dumps({key: value, "samples": args.samples}))
    else:
        given = f" | {', '.join(args.evidence)}" if args.evidence else ""
        label = "P" if key == "probability" else "E"
        eff = f", effective sample size {ess:.0f}" if ess is not None and args.evidence else ""
        print(f"{label}({what}{given}) = {value:.6g}  ({args.samples} samples{eff}, {engine.name} engine, "
              f"seed {args.seed})")


def run(args) -> int:
    from relaff_drake.dc import DCError

    try:
        return _run(args)
    except DCError as e:
        raise scene_hint(args, e) from None


def _run(args) -> int:
    from relaff_drake.dc import expectation
    from relaff_drake.dc.query import estimate

    program = load_program(args)
    engine = make_engine(program, args.engine,
                         registry=registry_for(program, [args.query or args.expect or "true", *args.evidence]))
    if args.query is not None:
        (p, ess), engine = run_with_fallback(
            lambda e: estimate(e, args.query, args.evidence, n=args.samples, seed=args.seed), engine, program)
        print_result(args, "probability", p, args.query, engine, ess)
    else:
        v, engine = run_with_fallback(
            lambda e: expectation(e, args.expect, args.evidence, n=args.samples, seed=args.seed), engine, program)
        print_result(args, "expectation", v, args.expect, engine)
    return 0
