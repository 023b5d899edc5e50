"""The two engines agree in distribution on many small programs (statistical tests), and evidence
by likelihood weighting matches closed-form posteriors."""

import numpy as np
import pytest

from relaff_drake.dc.query import estimate
from relaff_drake.dc import (DCError, PredicateRegistry, Program, ReferenceEngine, VectorEngine, VectorizeError,
                             expectation, probability)

# (program, query, evidence, actions)
CASES = [
    ("a ~ finite([0.3:red, 0.5:green, 0.2:blue]).", "a ~= green", None, ()),
    ("a ~ uniform([1, 2, 3, 4]). b ~ val(X) := a ~= A, X is A * 2.", "b ~= B, B > 4", None, ()),
    ("c ~ bool(0.3). d ~ gaussian(1, 1) := c ~= true. d ~ gaussian(-1, 4) := c ~= false.",
     "d ~= D, D > 0", None, ()),
    ("x ~ contUniform(0, 10). big := x ~= X, X > 7.", "\\+ big", None, ()),
    ("n ~ poisson(2.5).", "n ~= N, N >= 3", None, ()),
    ("b ~ beta(2, 5). g ~ gamma(2, 1.5).", "b ~= B, g ~= G, B * G > 0.5", None, ()),
    ("obj(a). obj(b). obj(c). w(O) ~ gaussian(0, 1) := obj(O). pos(O) := w(O) ~= W, W > 0.",
     "pos(a), pos(b), \\+ pos(c)", None, ()),
    ("k ~ finite([0.5:1, 0.5:2]). m(1) ~ gaussian(0, 1). m(2) ~ gaussian(5, 1). y ~ val(V) := k ~= K, m(K) ~= V.",
     "y ~= Y, Y > 2", None, ()),
    # between/member/length on static facts inside random clauses
    ("item(I) := between(1, 4, I). s(I) ~ bool(0.5) := item(I), member(I, [2, 3]). l2 := length([a, b], 2).",
     "s(2) ~= true, s(3) ~= true, l2", None, ()),
    # a symbolic random value used where a ground term is needed (split over its finite support)
    ("c ~ uniform([a, b, c]). weight(a, 1). weight(b, 2). weight(c, 5). w ~ val(W) := c ~= C, weight(C, W). "
     "big(C) := weight(C, W), W > 1.", "w ~= W, W >= 2, c ~= C, big(C)", None, ()),
    # continuous evidence that decides which clauses apply, and evidence on a derived variable
    ("x ~ contUniform(0, 10). y ~ gaussian(X, 1) := x ~= X, X > 5. y ~ gaussian(0, 1) := x ~= X, X =< 5.",
     "y ~= Y, Y > 6.5", ["x ~= 7"], ()),
    ("a ~ gaussian(0, 1). b ~ gaussian(A, 1) := a ~= A. c ~ gaussian(B, 0.5) := b ~= B.",
     "a ~= A, A > 0.5", ["c ~= 1.5"], ()),
    # evidence on a discrete variable (weighting)
    ("rain ~ bool(0.2). wet ~ bool(0.9) := rain ~= true. wet ~ bool(0.1) := rain ~= false.",
     "rain ~= true", ["wet ~= true"], ()),
    # a DDC: random walk with a frame rule under an action
    ("p:0 ~ gaussian(0, 1). p:t+1 ~ gaussian(P, 0.5) := p:t ~= P, action(move). "
     "p:t+1 ~ val(P) := p:t ~= P, \\+ action(move).",
     "p:t ~= P, P > 1", None, ("move", "stay", "move")),
    # same-time variables, negation and action-dependent clauses across objects
    ("o(a). o(b). x(O):0 ~ gaussian(0, 1) := o(O). kick(O):t ~ gaussian(2, 1) := action(kick(O)). "
     "x(O):t+1 ~ val(Y) := x(O):t ~= X, kick(O):t ~= K, Y is X + K. "
     "x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ kick(O):t ~= _. ahead:t := x(a):t ~= A, x(b):t ~= B, A > B.",
     "ahead:t", None, ("kick(a)", "kick(b)", "kick(a)")),
    # state variables defined in some particles only (masks that the fully-defined plans skip)
    ("x:0 ~ gaussian(0, 1). x:t+1 ~ val(X) := x:t ~= X. y:t+1 ~ val(1) := x:t ~= X, X > 0. "
     "z:t+1 ~ gaussian(Y, 1) := y:t ~= Y. z:t+1 ~ val(Z) := z:t ~= Z, \\+ y:t ~= _.",
     "z:t ~= Z, Z > 0.5", None, ("go", "go", "go")),
    # each _ in an action pattern is its own variable: action(kick(O, _, _)) matches kick(a, left, 2)
    ("o(a). o(b). x(O):0 ~ val(0) := o(O). kicked(O):t := action(kick(O, _, _)). "
     "x(O):t+1 ~ val(Y) := x(O):t ~= X, kicked(O):t, Y is X + 1. x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ kicked(O):t.",
     "x(a):t ~= 2, x(b):t ~= 0", None, ("kick(a,left,2)", "kick(a,right,10)")),
    # ... and in a transition clause's body beside another _ (footprint(S, W, _))
    ("o(a). o(b). w(a, 4, 8). w(b, 6, 9). x(O):0 ~ val(0) := o(O). "
     "x(O):t+1 ~ val(Y) := action(kick(O, _)), w(O, W, _), x(O):t ~= X, Y is X + W. "
     "x(O):t+1 ~ val(X) := x(O):t ~= X, \\+ action(kick(O, _)).",
     "x(a):t ~= 4, x(b):t ~= 6", None, ("kick(a,left)", "kick(b,2)")),
    # deterministic state facts carried by the transition
    ("flag:0 ~ bool(0.5). moved:t+1 := action(go). seen:t+1 := flag:t ~= true. "
     "flag:t+1 ~ val(F) := flag:t ~= F.", "moved:t, \\+ seen:t", None, ("go",)),
]


@pytest.mark.parametrize("text,query,evidence,actions", CASES, ids=[f"case{i}" for i in range(len(CASES))])
def test_engines_agree(text, query, evidence, actions):
    p = Program.from_text(text)
    pv, nv = estimate(VectorEngine(p), query, evidence, n=40_000, seed=11, actions=actions)
    pr, nr = estimate(ReferenceEngine(p), query, evidence, n=1200, seed=12, actions=actions)
    # binomial standard error with the effective sample sizes of the likelihood weights
    sd = np.sqrt(max(pv * (1 - pv), 0.01) * (1 / nv + 1 / nr))
    assert abs(pv - pr) < 4.5 * sd, (pv, pr)


def test_likelihood_weighting_matches_gaussian_posterior():
    # x ~ N(0, 4), y ~ N(x, 1), y = 2 observed: x | y ~ N(1.6, 0.8)
    p = Program.from_text("x ~ gaussian(0, 4). y ~ gaussian(X, 1) := x ~= X.")
    ev = ["y ~= 2"]
    assert expectation(VectorEngine(p), "x", ev, n=200_000, seed=1) == pytest.approx(1.6, abs=0.02)
    assert expectation(ReferenceEngine(p), "x", ev, n=3000, seed=2) == pytest.approx(1.6, abs=0.1)
    # P(x > 1.6 | y) = 0.5
    assert probability(VectorEngine(p), "x ~= X, X > 1.6", ev, n=200_000, seed=3) == pytest.approx(0.5, abs=0.01)


def test_evidence_on_a_ddc_state_after_actions():
    # p:0 ~ N(0, 1), p:1 = p:0 + N(0, 1); observe p:1 = 2 -> E[p:1] = 2 and defined
    p = Program.from_text("p:0 ~ gaussian(0, 1). p:t+1 ~ gaussian(P, 1) := p:t ~= P, action(go).")
    for eng, n in ((VectorEngine(p), 20_000), (ReferenceEngine(p), 500)):
        assert expectation(eng, "p:t", ["p:t ~= 2"], n=n, seed=0, actions=["go"]) == pytest.approx(2.0)


def test_same_time_evidence_for_the_filter():
    # an observation z:t ~ N(x:t, 1) of the state weights the particles: E[x | z = 1] with x ~ N(0, 1) is 0.5
    p = Program.from_text("x:0 ~ gaussian(0, 1). z:t ~ gaussian(X, 1) := x:t ~= X.")
    eng = VectorEngine(p)
    rng = np.random.default_rng(0)
    ps = eng.prior(100_000, rng)
    _ok, lw = eng.holds(ps, "true", rng, evidence={"z:t": 1.0})
    x, _ = eng.get(ps, "x:t")
    w = np.exp(lw - lw.max())
    assert np.sum(w * x) / w.sum() == pytest.approx(0.5, abs=0.02)


def test_observe_weights_particles_like_a_filter():
    p = Program.from_text("x:0 ~ gaussian(0, 1). x:t+1 ~ gaussian(X, 1) := x:t ~= X, action(go). "
                          "z:t ~ gaussian(X, 1) := x:t ~= X.")
    eng = VectorEngine(p, actions=["go"])
    rng = np.random.default_rng(1)
    ps = eng.observe(eng.step(eng.prior(200_000, rng), 0, rng), {"z:t": 3.0}, rng)
    x, _ = eng.get(ps, "x:t")
    # x:1 ~ N(0, 2), z ~ N(x, 1), z = 3: posterior mean 3 * 2 / 3 = 2
    assert np.sum(ps.weights() * x) == pytest.approx(2.0, abs=0.03)
    with pytest.raises(DCError, match="not a same-time"):
        eng.observe(ps, {"x:t": 1.0}, rng)


def test_one_clause_two_proofs_with_different_parameters_is_an_error():
    p = Program.from_text("o(1). o(2).\ny ~ gaussian(M, 1) := o(M).\n", "two.dc")
    for make in (VectorEngine, ReferenceEngine):  # the vectorised engine finds it while compiling
        with pytest.raises(DCError, match=r"two\.dc:2: y is defined twice by this clause with different parameters"):
            probability(make(p), "y ~= _", n=50, seed=0)


def test_registered_vectorised_predicate():
    reg = PredicateRegistry()
    calls = []

    def reachable(arm, kind, x, y):
        calls.append(np.shape(x))
        return (np.asarray(x) > 0) if arm == "right" else (np.asarray(x) <= 0)

    reg.register("reachable", 4, reachable)
    p = Program.from_text("o(a). x(a):0 ~ gaussian(0, 1). ok(A):t := o(O), x(O):t ~= X, member(A, [left, right]), "
                          "reachable(A, tap, X, 0).")
    eng = VectorEngine(p, registry=reg)
    rng = np.random.default_rng(0)
    ps = eng.prior(10_000, rng)
    names, m = eng.applicable(ps, "ok(A):t", rng)
    assert names == ["left", "right"] and (m.sum(axis=1) == 1).all()
    # called once per action argument and block of particles, with one value per particle
    assert abs(m[:, 1].mean() - 0.5) < 0.03 and sum(c[0] for c in calls) == 2 * 10_000
    ref = ReferenceEngine(p, registry=reg)
    assert abs(probability(ref, "ok(right):t", n=600, seed=1) - 0.5) < 0.08


def test_conflicting_clauses_are_an_error_naming_both_lines():
    p = Program.from_text("x ~ gaussian(0, 1).\ny ~ val(1) := x ~= X, X > -1.\ny ~ val(2) := x ~= X, X < 1.\n", "c.dc")
    for eng in (VectorEngine(p), ReferenceEngine(p)):
        with pytest.raises(DCError, match=r"c\.dc:3: y is defined by two clauses in one world: c\.dc:2 and c\.dc:3"):
            probability(eng, "y ~= _", n=200, seed=0)


def test_vectorised_refuses_what_it_cannot_do_and_reference_runs_it():
    progs = [
        ("o(a). o(b). v(O) ~ gaussian(0, 1) := o(O). "
         "all(L) := findall(O, (v(O) ~= X, X > 0), L). n(N) := all(L), length(L, N).", "n(2)"),
        ("m ~ gaussian([0, 0], [1, 0, 0, 1]).", "m ~= _"),
    ]
    for text, q in progs:
        p = Program.from_text(text)
        with pytest.raises(VectorizeError):
            probability(VectorEngine(p), q, n=100, seed=0)
        assert 0.0 <= probability(ReferenceEngine(p), q, n=200, seed=0) <= 1.0


def test_bad_distributions():
    bad = {
        "x ~ gaussian(0, -1).": "variance must be >= 0",
        "x ~ finite([0.5:a, 0.4:b]).": "sum to 0.9, not 1",
        "x ~ contUniform(3, 1).": "needs A < B",
        "y ~ gaussian(0, 1). x ~ gaussian(0, V) := y ~= V.": "variance must be >= 0",
    }
    for text, msg in bad.items():
        p = Program.from_text(text, "d.dc")
        for make in (VectorEngine, ReferenceEngine):
            with pytest.raises(DCError, match=msg):
                probability(make(p), "x ~= _", n=500, seed=0)


def _random_scene(rng):
    """Three objects in a row with random gaps, so that taps push neighbours (approx_ok) or not."""
    from relaff_drake.scene import parse_scene
    models = ["sprism_a", "sprism_b", "bprism_a"]
    rng.shuffle(models)
    x, objs = -20.0, []
    for i, m in enumerate(models):
        objs.append({"id": f"o{i + 1}", "model": m, "x": round(x, 2), "y": round(float(rng.uniform(30, 45)), 2)})
        x += float(rng.uniform(5, 12))
    return parse_scene({"frame": "table", "objects": objs}, "<random scene>")


@pytest.mark.parametrize("seed", [1, 5, 6])  # secondary pushes, a threshold crossed by chance, pushes
def test_engines_agree_on_random_tap_scenes(seed):
    # the paper-style model on random scenes and random two-action sequences: E[coordX] of every object
    # and P(left(o1, o2):t) agree between the engines
    from pathlib import Path
    rng = np.random.default_rng(seed)
    p = Program.from_file(Path(__file__).parent / "fixtures" / "dc" / "tap_model.dc")
    p.add_scene(_random_scene(rng))
    kinds = ["tap({},right,10)", "tap({},left,10)", "push({},right,15)"]
    acts = [kinds[int(rng.integers(3))].format(f"o{int(rng.integers(1, 4))}") for _ in range(2)]
    vec, ref = VectorEngine(p), ReferenceEngine(p)
    nv, nr = 20_000, 200
    r = np.random.default_rng(seed + 100)
    vp = vec.prior(nv, r)
    for a in acts:
        vp = vec.step(vp, a, r)
    rp = ref.prior(nr, r)
    for a in acts:
        rp = ref.step(rp, a, r)
    for o in ("o1", "o2", "o3"):
        xv, dv, _ = vec.value(vp, f"coordX({o}):t", r)
        xr, dr, _ = ref.value(rp, f"coordX({o}):t", r)
        assert dv.all() and dr.all()
        tol = 4.5 * max(xv.std(), 1e-9) * np.sqrt(1 / nv + 1 / nr) + 1e-9
        assert abs(xv.mean() - xr.mean()) < tol, (o, acts, xv.mean(), xr.mean())
    pv = vec.holds(vp, "left(o1, o2):t", r)[0].mean()
    pr = ref.holds(rp, "left(o1, o2):t", r)[0].mean()
    assert abs(pv - pr) < 4.5 * np.sqrt(max(pv * (1 - pv), 0.01) * (1 / nv + 1 / nr)), (acts, pv, pr)


def test_vectorised_refuses_a_head_with_a_continuous_argument():
    p = Program.from_text("x ~ gaussian(0, 1). y(X) ~ val(1) := x ~= X. h(X) := x ~= X.")
    with pytest.raises(VectorizeError, match="continuous random values where a ground term is needed"):
        VectorEngine(p)
    # a deterministic predicate may return a random value: no grounding needed
    q = Program.from_text("x ~ gaussian(0, 1). h(X) := x ~= X.")
    assert abs(probability(VectorEngine(q), "h(X), X > 0", n=20_000, seed=0) - 0.5) < 0.02


def test_parameters_are_checked_only_where_the_clause_applies():
    # v is -1 where c is false, but the gaussian's variance is only read where c is true
    p = Program.from_text("c ~ bool(0.5). v ~ val(2) := c ~= true. v ~ val(-1) := c ~= false. "
                          "x ~ gaussian(0, V) := c ~= true, v ~= V.")
    for eng, n in ((VectorEngine(p), 20_000), (ReferenceEngine(p), 400)):
        assert abs(probability(eng, "x ~= _", n=n, seed=0) - 0.5) < 0.08


from dc_random_programs import random_cases  # noqa: E402

RANDOM = random_cases(seed=7, n=12)


@pytest.mark.parametrize("text,query,evidence,actions", RANDOM, ids=[f"random{i}" for i in range(len(RANDOM))])
def test_engines_agree_on_random_programs(text, query, evidence, actions):
    # generated programs: mixed distributions, exclusive clauses, negation, evidence, DDC frame rules
    p = Program.from_text(text)
    pv, nv = estimate(VectorEngine(p), query, evidence, n=40_000, seed=3, actions=actions)
    pr, nr = estimate(ReferenceEngine(p), query, evidence, n=600, seed=4, actions=actions)
    sd = np.sqrt(max(pv * (1 - pv), 0.01) * (1 / nv + 1 / nr))
    assert abs(pv - pr) < 4.5 * sd, (pv, pr, text, query)


def test_recursion_static_runs_on_both_and_random_recursion_only_on_the_reference():
    # a recursive predicate over static facts is answered once by the prover (both engines)
    static = Program.from_text("e(a, b). e(b, c). e(c, d). path(X, Y) := e(X, Y). path(X, Y) := e(X, Z), path(Z, Y). "
                               "w ~ gaussian(0, 1) := path(a, d).")
    for eng in (VectorEngine(static), ReferenceEngine(static)):
        assert probability(eng, "w ~= _, \\+ path(d, a)", n=50, seed=0) == 1.0
    # recursion through random values: the vectorised engine refuses, naming the predicate
    rnd = Program.from_text("n(1). n(2). n(3). v(N) ~ bool(0.5) := n(N). "
                            "up(N) := v(N) ~= true. up(N) := n(N), M is N + 1, n(M), up(M).")
    with pytest.raises(VectorizeError, match="up/1 is recursive"):
        probability(VectorEngine(rnd), "up(1)", n=10, seed=0)
    # P(up(1)) = 1 - P(all false) = 7/8
    assert abs(probability(ReferenceEngine(rnd), "up(1)", n=800, seed=0) - 0.875) < 0.05


def test_step_takes_indices_texts_or_one_action():
    p = Program.from_text("x:0 ~ val(0). x:t+1 ~ val(Y) := x:t ~= X, action(add(D)), Y is X + D.")
    eng = VectorEngine(p, actions=["add(1)", "add(10)"])
    rng = np.random.default_rng(0)
    ps = eng.prior(4, rng)
    by_index = eng.get(eng.step(ps, np.array([0, 1, 1, 0]), rng), "x:t")[0]
    by_text = eng.get(eng.step(ps, ["add(1)", "add(10)", "add(10)", "add(1)"], rng), "x:t")[0]
    assert by_index.tolist() == by_text.tolist() == [1, 10, 10, 1]
    assert eng.get(eng.step(ps, "add(5)", rng), "x:t")[0].tolist() == [5] * 4  # a new action term
    assert eng.action_names == ["add(1)", "add(10)", "add(5)"]
    with pytest.raises(DCError, match="indices into the 3 action terms"):
        eng.step(ps, np.array([0, 1, 2, 3]), rng)
