"""The vectorised engine's plan optimisations compute exactly what the compiled ops compute.

VectorEngine(optimise=True) folds a masked sampler's private parameter ops into the sampler and
batches isomorphic ops of different groundings on small runs; optimise=False runs the ops as
compiled. Both must give the same numbers from the same random stream (bit for bit), on the
paper-style programs and on random ones, on small runs (batched) and large ones (not), and each
optimisation must leave alone what it cannot do.
"""

from pathlib import Path

import numpy as np
import pytest

from relaff_drake.dc import PredicateRegistry, Program, VectorEngine
from relaff_drake.dc.vectorized import BATCH_ELEMS
from relaff_drake.scene import parse_scene

from dc_random_programs import ddc_program

FIXTURES = Path(__file__).parent / "fixtures"


def _scene(seed, n=4):
    """n objects in a row with random gaps (some taps push a neighbour: the secondary clauses apply)."""
    rng = np.random.default_rng(seed)
    models = ["sprism_a", "sprism_b", "bprism_a", "sprism_a", "bprism_b", "sprism_b"][:n]
    x, objs = -25.0, []
    for i, m in enumerate(models):
        objs.append({"id": f"o{i + 1}", "model": m, "x": round(x, 2), "y": round(float(rng.uniform(30, 45)), 2)})
        x += float(rng.uniform(5, 12))
    return parse_scene({"frame": "table", "objects": objs}, "<test scene>")


def _equal(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _run_both(program, actions, n, queries=(), pattern=None, steps=3, seed=0, registry=None, templates=True):
    """Prior, mixed steps (a random action per particle), queries and the applicability matrix on the
    optimised and the plain engine with the same seed; asserts every array is identical. (Whether a
    mixed step runs a template plan or its members' own depends on their sizes, which the
    optimisations change; the tests that compare the two engines fix that choice.)"""
    engines = [VectorEngine(program, actions, registry=registry, optimise=o, templates=templates) for o in (True, False)]
    outs = []
    for eng in engines:
        rng = np.random.default_rng(seed)
        pick = np.random.default_rng(seed + 1)
        ps = eng.prior(n, rng)
        got = [ps.value.copy(), ps.defined.copy()]
        for _ in range(steps):
            ps = eng.step(ps, pick.integers(len(actions), size=n), rng)
            got += [ps.value, ps.defined, ps.log_weights]
            for q in queries:
                got += list(eng.holds(ps, q, rng))
            if pattern is not None:
                names, mat = eng.applicable(ps, pattern, rng)
                got += [np.array(names), mat]
        outs.append(got)
    assert len(outs[0]) == len(outs[1])
    for k, (a, b) in enumerate(zip(*outs)):
        assert _equal(a, b), f"array {k} differs"
    return engines


def _tap_program(seed, n=4):
    p = Program.from_file(FIXTURES / "dc" / "tap_model.dc")
    p.add_scene(_scene(seed, n))
    acts = [f"{k}(o{i},{arm},{d})" for i in range(1, n + 1)
            for k, arm, d in (("tap", "right", 10), ("tap", "left", 10), ("push", "right", 15))]
    return p, acts


@pytest.fixture
def templates_always(monkeypatch):
    """Mixed steps run every group of a template as its template plan, whatever the sizes."""
    import relaff_drake.dc.vectorized as vec
    monkeypatch.setattr(vec, "_run_cost", lambda plan, n: 1.0)


@pytest.mark.parametrize("templates", [True, False])
@pytest.mark.parametrize("n", [200, 6000])  # batched runs / runs on the compiled ops
@pytest.mark.parametrize("seed", [1, 6])
def test_tap_model_same_numbers_optimised_or_not(seed, n, templates, templates_always):
    p, acts = _tap_program(seed)
    opt, plain = _run_both(p, acts, n, queries=("left(o1, o2):t", "occluded(o2):t"), pattern="applicable(A):t",
                           templates=templates)
    # the optimisations did something: the tap plans lost their secondary means (folded into the
    # samplers) and have batched versions
    k = acts.index("tap(o1,right,10)")
    po, pp = opt._plan_step(k, frozenset()), plain._plan_step(k, frozenset())
    assert len(po.ops) < len(pp.ops) and po.small is not None and len(po.small.ops) < len(po.ops)
    assert pp.small is None


def test_paper_planning_domain_same_q_table_optimised_or_not(templates_always):
    from planning.domain import build_domain
    from planning.goals import load_goal
    from planning.planner import plan

    scene = _scene(3, 6)
    domains = []
    for optimise in (True, False):
        d = build_domain(scene, load_goal(4), FIXTURES / "planner" / "paper_model.dc")
        d.engine.optimise = optimise
        d.engine._plans.clear()
        domains.append(d)
    a, b = (plan(d, episodes=200, rng=5, p_goal_all=True) for d in domains)
    assert a.q == b.q and a.p_goal_by_action == b.p_goal_by_action and a.best == b.best


@pytest.mark.parametrize("seed", range(8))
def test_random_ddc_programs_same_numbers_optimised_or_not(seed, templates_always):
    text, query, _ev, actions = ddc_program(np.random.default_rng(1000 + seed))
    _run_both(Program.from_text(text), list(dict.fromkeys(actions)) + ["kick(p)", "kick(q)"], 300,
              queries=(query,))


MEAN_PRIVATE = """x:0 ~ gaussian(0, 1).
x:t+1 ~ gaussian(M, 1) := x:t ~= X, X > 0.5, M is 2 * X + 1.
x:t+1 ~ val(X) := x:t ~= X, X =< 0.5.
"""
# the same mean is also the value of m:t+1, so its ops are needed outside the sampler
MEAN_SHARED = MEAN_PRIVATE + "m:t+1 ~ val(M) := x:t ~= X, M is 2 * X + 1.\n"


def test_sampler_folds_only_parameters_no_one_else_reads():
    ops = {}
    for name, text in (("private", MEAN_PRIVATE), ("shared", MEAN_SHARED)):
        p = Program.from_text(text)
        engines = _run_both(p, ["go"], 500, queries=("x:t ~= X, X > 1",))
        ops[name] = [len(e._plan_step(0, frozenset(), frozenset(range(len(e.state_names)))).ops) for e in engines]
    assert ops["private"][0] == ops["private"][1] - 2  # 2 * X and + 1 run inside the sampler
    assert ops["shared"][0] == ops["shared"][1]  # nothing folded: m:t+1 reads the mean


UPDATE = """x:0 ~ gaussian(0, 1).
d:t ~ gaussian(1, 1) := x:t ~= X, X > 0.5.
x:t+1 ~ val(Y) := x:t ~= X, d:t ~= D, Y is X + D.
x:t+1 ~ val(X) := x:t ~= X, \\+ d:t ~= _.
"""
# the displacement itself is also a state variable: the draw is needed outside the update
UPDATE_SHARED = UPDATE + "last:t+1 ~ val(D) := d:t ~= D.\n"


def test_a_masked_displacement_and_its_frame_rule_become_one_op():
    ops = {}
    for name, text in (("update", UPDATE), ("shared", UPDATE_SHARED)):
        engines = _run_both(Program.from_text(text), ["go"], 500, queries=("x:t ~= X, X > 1",))
        ops[name] = [len(e._plan_step(0, frozenset(), frozenset({0})).ops) for e in engines]
    # X + D and where(X > 0.5, X + D, X) are the sampler's; both drop the unused \+ (X > 0.5)
    # (the frame rule's two masks cover every particle)
    assert ops["update"][0] == ops["update"][1] - 3
    assert ops["shared"][0] == ops["shared"][1] - 1


def test_batching_groups_only_independent_isomorphic_ops():
    # the same comparison for three objects: one batch; a chain of different constants: none
    same = Program.from_text("o(a). o(b). o(c). x(O):0 ~ gaussian(0, 1) := o(O). "
                             "big(O):t := o(O), x(O):t ~= X, X > 0.5.")
    eng = VectorEngine(same)
    rng = np.random.default_rng(0)
    ps = eng.prior(100, rng)
    ok, _ = eng.holds(ps, "big(a):t, big(b):t, big(c):t", rng)
    plan = next(p for k, p in eng._plans.items() if k[0] == "eval")
    assert plan.small is not None and len(plan.small.ops) < len(plan.ops)
    assert _equal(ok, (ps.value[:3] > 0.5).all(axis=0))
    chain = Program.from_text("x:0 ~ gaussian(0, 1). y:0 ~ val(Y) := x:0 ~= X, Y is ((X + 1) * 2 - 3) / 4.")
    eng = VectorEngine(chain)
    assert eng._plan_prior(frozenset()).small is None
    # large runs use the compiled ops: a batch's stacked rows would outgrow the cache
    assert plan.for_n(BATCH_ELEMS) is plan and plan.for_n(1) is plan.small


def test_exact_identities_take_no_op():
    def ops(expr):
        eng = VectorEngine(Program.from_text(f"x:0 ~ gaussian(0, 1). x:t+1 ~ val(Y) := x:t ~= X, Y is {expr}."))
        rng = np.random.default_rng(0)
        ps = eng.step(eng.prior(10, rng), 0 if eng.actions else "go", rng)
        return len(eng._plan_step(0, frozenset(), frozenset({0})).ops), ps.value[0]
    base, _ = ops("X")
    assert ops("X * 1 - 0")[0] == base and ops("1 * X / 1")[0] == base
    assert ops("X + 0")[0] == base + 1  # -0.0 + 0.0 is +0.0: not an identity
    # |B - A| is the register of |A - B|: the second test adds no op
    p = Program.from_text("x(a):0 ~ gaussian(0, 1). x(b):0 ~ gaussian(0, 1).")
    counts = []
    for q in ("x(a):t ~= A, x(b):t ~= B, abs(A - B) < 1", "x(a):t ~= A, x(b):t ~= B, abs(A - B) < 1, abs(B - A) < 1"):
        eng = VectorEngine(p)
        rng = np.random.default_rng(0)
        ps = eng.prior(50, rng)
        ok, _ = eng.holds(ps, q, rng)
        assert _equal(ok, np.abs(ps.value[0] - ps.value[1]) < 1)
        counts.append(len(next(pl for k, pl in eng._plans.items() if k[0] == "eval").ops))
    assert counts[0] == counts[1]


class _Cells:
    """A registered built-in with a preparation: near(Arm, X) == test(Arm, prepare(X))."""

    prepared = (1,)

    def __init__(self):
        self.prepares = 0

    def prepare(self, x):
        self.prepares += 1
        return np.floor(np.asarray(x) * 2)

    def test(self, arm, cells):
        return cells >= 0 if arm == "right" else cells < 0

    def __call__(self, arm, x):
        return self.test(arm, self.prepare(x))


def test_registered_builtin_preparation_is_computed_once_per_plan_run():
    text = ("o(a). o(b). x(O):0 ~ gaussian(0, 1) := o(O). "
            "ok(act(O, A)):t := o(O), x(O):t ~= X, member(A, [left, right, up]), near(A, X).")
    prepared, plain = _Cells(), _Cells()
    results = []
    for fn in (prepared, lambda arm, x: plain.test(arm, plain.prepare(x))):
        reg = PredicateRegistry()
        reg.register("near", 2, fn)
        eng = VectorEngine(Program.from_text(text), registry=reg)
        rng = np.random.default_rng(0)
        ps = eng.prior(1000, rng)
        results.append(eng.applicable(ps, "ok(A):t", rng))
    assert results[0][0] == results[1][0] and _equal(results[0][1], results[1][1])
    assert prepared.prepares == 2 and plain.prepares == 6  # once per object, not once per arm


def test_step_of_grouped_particles_skips_the_permutation_with_the_same_numbers():
    # particles already grouped by action (the planner's first step) run in place; the same particles
    # interleaved (each group keeping its order) are sorted into the same groups, so after undoing
    # the interleaving both steps give the same numbers from the same random stream
    p, acts = _tap_program(6)
    eng = VectorEngine(p, acts)
    ps = eng.prior(3000, np.random.default_rng(0))
    grouped = np.repeat(np.arange(len(acts)), 250)
    mixed = np.argsort(np.tile(np.arange(250), len(acts)), kind="stable")  # round robin over the groups
    order = np.argsort(grouped[mixed], kind="stable")
    assert (mixed[order] == np.arange(3000)).all()  # each group's particles keep their order
    a = eng.step(ps, grouped, np.random.default_rng(7))
    assert "pv" not in eng._buffers  # no permuted copy was made
    b = eng.step(ps.take(mixed), grouped[mixed], np.random.default_rng(7))
    assert "pv" in eng._buffers
    inv = np.argsort(mixed)
    for x, y in ((a.value, b.value[:, inv]), (a.defined, b.defined[:, inv]), (a.log_weights, b.log_weights[inv])):
        assert _equal(x, y)
