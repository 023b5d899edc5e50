"""Learning on synthetic data from a known LCG: recovery, symmetry, pooling, the written program."""

import re

import numpy as np
import pytest

from relaff_drake.cli import main
from relaff_drake.learning.dcwriter import TRANSITION_DC, num, transition_include, write_program
from relaff_drake.learning.lcg import fit_gaussian, fit_linear_gaussian, required_samples
from relaff_drake.learning.model import MIRROR, OWN, POOL_ALL, POOL_SEC, PRIOR, PRIOR_SEC, learn
from relaff_drake.learning.schema import write_rows
from relaff_drake.learning.synthetic import EQUATION_1, PUSH15, TAP10, synthetic_rows


def test_linear_gaussian_recovers_known_parameters():
    rng = np.random.default_rng(0)
    y = rng.uniform(-10, 10, (5000, 2))
    x = 7.05 + 0.57 * y[:, 0] + 0.02 * y[:, 1] + rng.normal(0, np.sqrt(0.41), 5000)
    fit = fit_linear_gaussian(x, y)
    assert fit.intercept == pytest.approx(7.05, abs=0.03)
    assert fit.weights == pytest.approx((0.57, 0.02), abs=0.005)
    assert fit.variance == pytest.approx(0.41, rel=0.05)  # the variance, not the sd
    g = fit_gaussian(x[:4])
    assert g.variance == pytest.approx(np.var(x[:4]))  # ML: divide by n


def test_too_few_samples_or_a_constant_parent_is_not_fitted():
    assert fit_gaussian([1.0, 2.0, 3.0]) is None  # 2 parameters need 4 samples
    y = np.column_stack([np.arange(7.0), np.arange(7.0) ** 2])
    assert fit_linear_gaussian(np.arange(7.0), y) is None  # 4 parameters need 8
    y = np.column_stack([np.arange(20.0), np.ones(20)])
    assert fit_linear_gaussian(np.arange(20.0), y) is None  # distY never varies: its weight is arbitrary
    assert required_samples(4) == 8


def test_learning_recovers_equation_1_and_its_region():
    rows = synthetic_rows(TAP10, 1500, seed=1)
    model = learn(rows, truth=True)
    am = model.actions[("tap", 10.0, "right")]
    pm = am.pairs[("sprism", "sprism")]
    assert pm.displX.source == OWN
    d = pm.displX.dist
    c0, cx, cy, var = EQUATION_1
    assert d.intercept == pytest.approx(c0, abs=0.25)
    assert d.weights == pytest.approx((cx, cy), abs=0.03)
    assert d.variance == pytest.approx(var, rel=0.15)
    # The true region is the geometric one of the two prisms: DX in (4, 14), DY in +-8.5.
    (lo, hi), (ylo, yhi) = TAP10.region("sprism", "sprism")
    assert pm.region.source == OWN
    assert pm.region.dx == pytest.approx((lo, hi), abs=0.4)
    assert pm.region.dy == pytest.approx((ylo, yhi), abs=0.4)
    fx, fy = am.main["sprism"]
    assert fx.dist.intercept == pytest.approx(TAP10.main_x[0], abs=0.1)
    assert fx.dist.variance == pytest.approx(TAP10.main_x[1], rel=0.15)
    assert fy.dist.intercept == pytest.approx(TAP10.main_y[0], abs=0.1)


def test_left_arm_is_the_mirror_of_the_right():
    model = learn(synthetic_rows(TAP10, 600, seed=2) + synthetic_rows(PUSH15, 300, seed=3, first_episode=600),
                  truth=True)
    for kind, param in (("tap", 10.0), ("push", 15.0)):
        right, left = model.actions[(kind, param, "right")], model.actions[(kind, param, "left")]
        rx, ry = right.pairs[("sprism", "sprism")].displX, right.pairs[("sprism", "sprism")].displY
        lx, ly = left.pairs[("sprism", "sprism")].displX, left.pairs[("sprism", "sprism")].displY
        assert lx.source == MIRROR
        # Mirror: a secondary at (DX, DY) under the left arm moves like one at (-DX, DY) under the
        # right, with displX negated.
        for dx, dy in ((6.0, 1.5), (-3.0, 12.0)):
            assert lx.dist.mean(np.array([[dx, dy]]))[0] == pytest.approx(-rx.dist.mean(np.array([[-dx, dy]]))[0])
            assert ly.dist.mean(np.array([[dx, dy]]))[0] == pytest.approx(ry.dist.mean(np.array([[-dx, dy]]))[0])
        assert lx.dist.variance == rx.dist.variance
        rr, lr = right.pairs[("sprism", "sprism")].region, left.pairs[("sprism", "sprism")].region
        assert lr.dx == (-rr.dx[1], -rr.dx[0]) and lr.dy == rr.dy
        assert left.main["sprism"][0].dist.intercept == -right.main["sprism"][0].dist.intercept
        assert left.main["sprism"][1].dist.intercept == right.main["sprism"][1].dist.intercept
    assert ("push", 15.0, "both") not in model.actions  # nothing two-arm in the data, nothing invented


def test_equation_1_mirror_is_the_correct_one_not_the_papers_misprint(tmp_path):
    rows = synthetic_rows(TAP10, 1500, seed=1)
    text = write_program(learn(rows, truth=True), tmp_path / "m.dc", "test")
    clause = re.search(r"displX\(S\):t ~ gaussian\(Mu, [^)]*\) := action\(tap\(M, left, 10\)\), shape\(M, sprism\), "
                       r"shape\(S, sprism\),.*?Mu is ([^.]+\.\d+) ([+-]) ([\d.]+) \* DX ([+-]) ([\d.]+) \* DY\.",
                       text, re.S)
    assert clause, "left-arm Equation 1 clause missing"
    c0, sx, cx, sy, cy = clause.groups()
    assert float(c0) == pytest.approx(-7.05, abs=0.25)
    assert sx == "+" and float(cx) == pytest.approx(0.57, abs=0.03)  # +0.57*DX (the paper prints -)
    assert sy == "-"


def test_sparse_configurations_are_pooled_and_say_so(tmp_path):
    # Plenty of sprism-on-sprism data, only 3 rows of sprism-on-bprism, none with a main lbar.
    rows = synthetic_rows(TAP10, 400, seed=4)
    rows += synthetic_rows(TAP10, 3, seed=5, pairs=(("sprism_b", "bprism_a"),), first_episode=400)
    model = learn(rows, truth=True)
    am = model.actions[("tap", 10.0, "right")]
    sparse = am.pairs[("sprism", "bprism")]
    assert sparse.n_own == 3
    assert sparse.displX.source == POOL_SEC and sparse.displX.dist.n >= required_samples(4)
    assert sparse.displX.n_own < sparse.displX.dist.n
    assert sparse.region.source == POOL_SEC
    # Pooled in geometry-normalised coordinates: the region of the pair is shifted by its sizes (a
    # bprism is deeper in y), not copied.
    own = am.pairs[("sprism", "sprism")].region
    assert sparse.region.dx == pytest.approx(own.dx, abs=0.5)
    assert sparse.region.dy[1] > own.dy[1] + 2
    lbar = am.pairs[("lbar", "sprism")]
    assert lbar.n_own == 0 and lbar.displX.source == POOL_ALL
    assert am.main["lbar"][0].source != OWN
    # Every fitted clause, pooled or not, has at least 2 samples per parameter.
    for a in model.actions.values():
        for p in a.pairs.values():
            for f in (p.displX, p.displY):
                assert f is None or f.dist.n >= required_samples(f.dist.n_params)
    text = write_program(model, tmp_path / "m.dc", "test")
    assert "pooled over secondary shapes (this configuration alone: n=" in text
    assert "pooled over all shape pairs" in text


def test_no_interaction_data_falls_back_to_the_geometric_prior():
    # 10 rows, the secondary never inside reach: no region can be learned.
    rows = [r for r in synthetic_rows(TAP10, 200, seed=6) if abs(r.distY_true) > 12][:10]
    model = learn(rows, truth=True)
    pm = model.actions[("tap", 10.0, "right")].pairs[("sprism", "sprism")]
    assert pm.region.source == PRIOR
    travel = model.actions[("tap", 10.0, "right")].main["sprism"][0].dist.intercept
    # The paper's hand-written bounds (4, 14), with the main object's travel for the stroke.
    assert travel == pytest.approx(10.3, abs=0.5)
    assert pm.region.dx == pytest.approx((4.0, 4.0 + travel)) and pm.region.dy == (-8.5, 8.5)
    # ... and a secondary in the way is carried to the end of that travel.
    assert pm.displX.source == PRIOR_SEC
    assert pm.displX.dist.mean(np.array([[6.0, 1.0]]))[0] == pytest.approx(travel - 2.0)
    assert pm.displY.dist.mean(np.array([[6.0, 1.0]]))[0] == 0.0


def test_written_program_has_the_dialect_and_a_comment_per_clause(tmp_path):
    rows = synthetic_rows(TAP10, 200, seed=7) + synthetic_rows(PUSH15, 100, seed=8, first_episode=200)
    text = write_program(learn(rows), tmp_path / "x" / "learned.dc", "relaff learn x.csv")
    lines = text.splitlines()
    assert "% Produced by: relaff learn x.csv" in lines
    # Written outside models/affordances/: transition.dc is copied in, so the file stands alone.
    assert "slideX(O):t ~ val(X) := coordX(O):t ~= X, \\+ displX(O):t ~= _." in lines
    clause_starts = [i for i, l in enumerate(lines) if re.match(r"(displ[XY]|approx_ok)\(", l)]
    assert clause_starts
    for i in clause_starts:
        assert lines[i - 1].startswith("% ") and ("n=" in lines[i - 1] or "prior" in lines[i - 1]
                                                 or MIRROR in lines[i - 1]), lines[i - 1]
    assert "gaussian(Mu, " in text and "+ -" not in text and "- -" not in text
    nextto = "\n".join(transition_include(TRANSITION_DC.parent / "default.dc"))
    assert ":- include('transition.dc')." in nextto


def test_numbers_print_as_dc_literals():
    assert [num(v) for v in (7.0, -0.00001, 0.41, -7.05, 12.34567)] == ["7", "0", "0.41", "-7.05", "12.3457"]


def test_learn_command_writes_a_program(tmp_path, capsys):
    csv = tmp_path / "data.csv"
    write_rows(csv, synthetic_rows(TAP10, 120, seed=9, perception_sd=0.3))
    out = tmp_path / "learned.dc"
    assert main(["learn", str(csv), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "mirrored 1 for the left arm" in said and str(out) in said
    assert "action(tap(M, left, 10))" in out.read_text()
    assert main(["learn", str(tmp_path / "missing.csv")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_one_mislabelled_sample_does_not_stretch_the_region():
    # (Nor does one real but odd one: an arm sweeping a box on its way; region.PRIOR_WEIGHT.)
    from dataclasses import replace

    rows = synthetic_rows(TAP10, 300, seed=21)
    far = next(i for i, r in enumerate(rows) if r.distY_true < -13 and r.displX_sec_true == 0)
    clean = learn(rows, truth=True).actions[("tap", 10.0, "right")].pairs[("sprism", "sprism")].region
    rows[far] = replace(rows[far], displX_sec_true=2.0)  # perception noise above the moved threshold
    noisy = learn(rows, truth=True).actions[("tap", 10.0, "right")].pairs[("sprism", "sprism")].region
    assert noisy.dy == pytest.approx(clean.dy, abs=0.5) and noisy.dx == pytest.approx(clean.dx, abs=0.5)
    assert noisy.dy[0] > -10


def test_region_is_not_an_empty_sliver_when_the_still_samples_lie_further_along():
    # Issue 7: tap(10) of a small prism with a big prism beyond it, from our exploration: 4 moved
    # near the main object, 6 still further along inside the prior. Moving one face at a time took
    # the near face past the moved samples (u > 6.99); the two faces of an axis now move together.
    from relaff_drake.learning import region as rg

    u = np.array([-24.28, -0.01, 0.68, 1.46, 3.53, 3.65, 4.39, 4.45, 4.96, 5.42, 6.15, 6.37, 6.9, 7.08,
                  7.73, 8.96, 9.12, 9.46, 9.98, 10.78])
    v = np.array([-0.44, -0.66, -0.01, 1.22, -0.94, 0.35, 1.12, -0.63, 0.98, 1.0, 0.81, -0.6, 0.8, 0.07,
                  0.57, 0.33, 0.15, 1.3, 0.04, 0.18])
    moved = np.zeros(20, bool)
    moved[[1, 2, 5, 7]] = True
    box = rg.learn_box(u, v, moved, rg.prior_box(7.29))
    assert box.contains(u[[2, 5, 7]], v[[2, 5, 7]]).all()
    assert 4.45 < box.u_hi < 6.15 and box.u_lo == 0.0 and (box.v_lo, box.v_hi) == (-1.0, 1.0)
    assert rg.accuracy(box, u, v, moved) == pytest.approx(0.9)


def test_rows_without_a_stroke_are_left_out_unless_asked():
    from dataclasses import replace

    rows = synthetic_rows(TAP10, 100, seed=22)
    rows[:10] = [replace(r, displX_main_true=0.0, exec_note="force stop on approach") for r in rows[:10]]
    model = learn(rows, truth=True)
    assert model.n_used == 90 and any("10 row(s) with a force stop" in n for n in model.notes)
    assert model.actions[("tap", 10.0, "right")].main["sprism"][0].dist.intercept > 9.5
    kept = learn(rows, truth=True, keep_failed=True)
    assert kept.n_used == 100
    assert kept.actions[("tap", 10.0, "right")].main["sprism"][0].dist.intercept < 9.5


def test_written_variance_is_predictive_and_shrinks_small_samples():
    from relaff_drake.learning.lcg import LinearGaussian, predictive_variance

    tiny = LinearGaussian(8.0, (), 0.01, 5)  # five nearly equal samples
    assert predictive_variance(tiny, 0.5) == pytest.approx((4 * 0.5 + 5 * 0.01) / 9 * (1 + 1 / 5))
    big = LinearGaussian(8.0, (0.5, 0.0), 0.41, 2000)
    assert predictive_variance(big, 5.0) == pytest.approx(0.41, rel=0.03)  # data dominates
    model = learn(synthetic_rows(TAP10, 600, seed=23), truth=True)
    fit = model.actions[("tap", 10.0, "right")].pairs[("sprism", "sprism")].displX
    assert fit.variance > fit.dist.variance and fit.variance == pytest.approx(fit.dist.variance, rel=0.1)


def _pooled_coverage(reps: int) -> dict:
    """Per configuration: the share of fresh samples inside the 95% interval of its learned clause,
    over ``reps`` sparse data sets (14 rows a pair, about 7 inside the region, so the secondary's
    clauses are pooled) from four pairs whose secondary really differs (Equation 1 with intercepts
    5.5 to 8.6 cm: pooled, they disagree by up to 3 cm, several residual sds)."""
    from dataclasses import replace

    from relaff_drake.catalogue import CATALOGUE
    from relaff_drake.learning.model import OWN, PRIOR_SEC

    intercepts = {("sprism_a", "sprism_a"): 7.05, ("sprism_a", "bprism_a"): 5.5,
                  ("bprism_a", "sprism_a"): 8.6, ("bprism_a", "bprism_a"): 6.3}
    truths = {pair: replace(TAP10, sec_x=(c0, *TAP10.sec_x[1:])) for pair, c0 in intercepts.items()}
    inside = {pair: [] for pair in truths}
    for rep in range(reps):
        rows = []
        for j, (pair, t) in enumerate(truths.items()):
            rows += synthetic_rows(t, 14, seed=[31, rep, j], pairs=(pair,), first_episode=100 * j)
        am = learn(rows, truth=True).actions[("tap", 10.0, "right")]
        rng = np.random.default_rng([32, rep])
        for pair, t in truths.items():
            shapes = (CATALOGUE[pair[0]].shape, CATALOGUE[pair[1]].shape)
            fit = am.pairs[shapes].displX
            if fit.source in (OWN, PRIOR_SEC):
                continue
            (x_lo, x_hi), (y_lo, y_hi) = t.region(*shapes)
            dx, dy = rng.uniform(x_lo, x_hi, 50), rng.uniform(y_lo, y_hi, 50)
            fresh = rng.normal(t.sec_x[0] + t.sec_x[1] * dx + t.sec_x[2] * dy, np.sqrt(t.sec_x[3]))
            mean = fit.dist.intercept + fit.dist.weights[0] * dx + fit.dist.weights[1] * dy
            inside[pair].append(np.abs(fresh - mean) <= 1.96 * np.sqrt(fit.variance))
    return {pair: float(np.mean(np.concatenate(v))) for pair, v in inside.items()}


def test_pooled_clauses_cover_95_percent_of_each_differing_configuration():
    # The pooled residual variance holds the pairs' spread, so the pair farthest from the pool's
    # mean is the one at risk: it must be near 95%, the others not far above. (The former written
    # variance, ML x (1 + p/n), covered that pair 86%.)
    coverage = _pooled_coverage(120)
    assert 0.92 <= min(coverage.values()) <= 0.98, coverage
    assert max(coverage.values()) <= 0.99, coverage


def test_interval_variance_is_the_student_t_predictive_interval():
    from scipy.stats import norm, t

    from relaff_drake.learning.lcg import LinearGaussian, degrees_of_freedom, interval_variance

    few = LinearGaussian(7.0, (0.5, 0.0), 0.4, 8)  # Equation 1's form on 8 samples: 5 residual dof
    assert degrees_of_freedom(few, None) == 5
    want = 0.4 * 8 / 5 * (1 + 3 / 8) * (t.ppf(0.975, 5) / norm.ppf(0.975)) ** 2
    assert interval_variance(few, None) == pytest.approx(want)
    # Shrunk towards a prior: 4 more dof, (4 s0^2 + RSS) / (4 + n - p).
    assert degrees_of_freedom(few, 1.0) == 9
    want = (4 * 1.0 + 8 * 0.4) / 9 * (1 + 3 / 8) * (t.ppf(0.975, 9) / norm.ppf(0.975)) ** 2
    assert interval_variance(few, 1.0) == pytest.approx(want)
    many = LinearGaussian(7.0, (0.5, 0.0), 0.4, 5000)
    assert interval_variance(many, None) == pytest.approx(0.4, rel=0.01)  # the ML variance


def test_secondary_clause_variance_grows_with_the_leverage_of_its_point(tmp_path):
    from relaff_drake.dc.parser import parse_single
    from relaff_drake.learning.validation import make_engine
    from relaff_drake.scene import Scene, SceneObject

    rng = np.random.default_rng(41)
    y = rng.uniform(-5, 5, (12, 2))
    fit = fit_linear_gaussian(1.0 + y @ [0.5, -0.2] + rng.normal(0, 0.3, 12), y)
    design = np.column_stack([np.ones(12), y])
    far = np.array([[20.0, 0.0]])
    want = np.array([1.0, 20.0, 0.0]) @ np.linalg.inv(design.T @ design) @ np.array([1.0, 20.0, 0.0])
    assert fit.leverage(far)[0] == pytest.approx(want)
    assert np.mean(fit.leverage(y)) == pytest.approx(3 / 12)  # the average leverage is p/n

    # A sparse pair's clause, written and run: its samples' variance is noise x (1 + leverage).
    rows = synthetic_rows(TAP10, 40, seed=42)
    model = learn(rows, truth=True)
    text = write_program(model, tmp_path / "m.dc", "test")
    assert "Var is " in text
    right = model.actions[("tap", 10.0, "right")].pairs[("sprism", "sprism")].displX
    left = model.actions[("tap", 10.0, "left")].pairs[("sprism", "sprism")].displX
    assert left.dist.leverage(np.array([[-6.0, 2.0]])) == pytest.approx(right.dist.leverage(np.array([[6.0, 2.0]])))
    from relaff_drake.dc.program import Program

    levs = []
    # o2 5 cm aside: inside the pair's region, but neither centre is across the other's face, so
    # transition.dc's contact rule leaves its coordinate to the clause
    for dx in (5.0, 13.0):  # the region's two ends
        program = Program.from_file(tmp_path / "m.dc")
        program.add_scene(Scene((SceneObject("o1", "sprism_a", 0.0, 40.0),
                                 SceneObject("o2", "sprism_a", dx, 45.0)), source="test"))
        eng = make_engine(program, "vectorized", "tap(o1,right,10)")
        parts = eng.step(eng.prior(8000, np.random.default_rng(43)), "tap(o1,right,10)", np.random.default_rng(44))
        vals, _, _ = eng.value(parts, parse_single("coordX(o2):t", "term"), np.random.default_rng(45))
        h = right.dist.leverage(np.array([[dx, 5.0]]))[0]
        assert np.var(vals) == pytest.approx(right.noise_variance * (1 + h), rel=0.07)  # 4 sd of 8000
        levs.append(1 + h)
    assert max(levs) > 1.2 * min(levs)  # so the check above tells the leverage from a constant (1.07 / 0.93)
