"""relaff rollout: start from the :0 prior, apply actions in order (DDC steps), and give the
probability of a body at the final time (``:t`` in the body means that time)."""

from __future__ import annotations

from relaff_drake.commands.query import (add_common, load_program, make_engine, print_result, registry_for,
                                         run_with_fallback)
from relaff_drake.errors import UserError


def add_arguments(parser) -> None:
    parser.add_argument("program", help="the DC program (.dc)")
    parser.add_argument("--action", action="append", required=True, metavar="A",
                        help="an action term, e.g. tap(o1,right,10) (repeat for a sequence)")
    parser.add_argument("--query", required=True, help='a body at the final time, e.g. "goal:t"')
    add_common(parser)


def check_actions(program, actions) -> list:
    """Each action must match some action(...) literal of the program (a typo would do nothing)."""
    from relaff_drake.dc.check import walk
    from relaff_drake.dc.parser import parse_single
    from relaff_drake.dc.reference import unify
    from relaff_drake.dc.terms import Struct, is_ground, term_atoms

    patterns = []
    for c in program.clauses:
        for g in c.body:
            for _k, term, _time, _n in walk(g):
                if isinstance(term, Struct) and term.functor == "action" and len(term.args) == 1:
                    patterns.append(term.args[0])
    constants = set()
    for c in program.clauses:
        term_atoms(c.head, constants)
        for g in c.body:
            term_atoms(g, constants)
    terms = []
    for a in actions:
        t = parse_single(a, f"action {a!r}")
        if not is_ground(t):
            raise UserError(f"action {a!r} is not ground")
        if not any(unify(t, p, {}) is not None for p in patterns):
            raise UserError(f"action {a!r} matches no action(...) in {program.clauses[0].source if program.clauses else 'the program'}")
        unknown = sorted(x.name for x in term_atoms(t, set()) - constants)
        if unknown:
            raise UserError(f"action {a!r}: unknown constant(s) {', '.join(unknown)} (not in the program or scene)")
        terms.append(t)
    return terms


def run(args) -> int:
    from relaff_drake.dc.query import estimate

    program = load_program(args)
    actions = check_actions(program, args.action)
    engine = make_engine(program, args.engine, actions=actions, registry=registry_for(program, [args.query, *args.evidence]))
    (p, ess), engine = run_with_fallback(
        lambda e: estimate(e, args.query, args.evidence, n=args.samples, seed=args.seed, actions=actions),
        engine, program)
    print_result(args, "probability", p, args.query + " after " + ", ".join(args.action), engine, ess)
    return 0
