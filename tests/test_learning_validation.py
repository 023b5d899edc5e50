"""The written program runs in the DC engine: its samples match the fitted Gaussians; validation."""

import json

import numpy as np
import pytest

from relaff_drake.cli import main
from relaff_drake.learning.dcwriter import write_program
from relaff_drake.learning.model import learn
from relaff_drake.learning.schema import write_rows
from relaff_drake.learning.synthetic import TAP10, synthetic_rows
from relaff_drake.learning.validation import by_action, predict


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    d = tmp_path_factory.mktemp("val")
    rows = synthetic_rows(TAP10, 600, seed=11, perception_sd=0.3)
    model = learn(rows)
    write_program(model, d / "m.dc", "test")
    return d, model


@pytest.mark.parametrize("engine", ["reference", "vectorized"])
def test_samples_of_the_written_program_match_the_fitted_gaussians(learned, engine):
    d, model = learned
    am = model.actions[("tap", 10.0, "right")]
    # A secondary well inside the region, and one far away.
    rows = synthetic_rows(TAP10, 200, seed=12)
    inside = next(r for r in rows if 6 < r.distX < 12 and abs(r.distY) < 4)
    outside = next(r for r in rows if abs(r.distY) > 12.5)
    n = 250 if engine == "reference" else 4000
    pred = predict(d / "m.dc", [inside, outside], n_samples=n, seed=0, engine=engine)
    fx, fy = am.main["sprism"]
    for name, fit in (("displX_main", fx), ("displY_main", fy)):
        s = pred.samples[name][0]
        sd = np.sqrt(fit.variance)
        assert s.mean() == pytest.approx(fit.dist.intercept, abs=4 * sd / np.sqrt(n))
        assert s.var() == pytest.approx(fit.variance, rel=0.25)
    fit = am.pairs[("sprism", "sprism")].displX
    mu = fit.dist.mean(np.array([[inside.distX, inside.distY]]))[0]
    s = pred.samples["displX_sec"][0]
    assert s.mean() == pytest.approx(mu, abs=4 * np.sqrt(fit.variance / n))
    assert s.var() == pytest.approx(fit.variance, rel=0.25)
    # Outside approx_ok no clause defines its displacement: the frame rule keeps it in place.
    assert np.all(pred.samples["displX_sec"][1] == 0) and np.all(pred.samples["displY_sec"][1] == 0)


def test_left_arm_rollout_mirrors_the_right(learned):
    d, _ = learned
    right = synthetic_rows(TAP10, 40, seed=13)
    r = next(r for r in right if 6 < r.distX < 12 and abs(r.distY) < 4)
    from dataclasses import replace
    left = replace(r, arm="left", distX=-r.distX, distX_true=-r.distX_true)
    pred = predict(d / "m.dc", [r, left], n_samples=2000, seed=1)
    for name in ("displX_main", "displX_sec"):
        assert pred.samples[name][1].mean() == pytest.approx(-pred.samples[name][0].mean(), abs=0.1)
    assert pred.samples["displY_sec"][1].mean() == pytest.approx(pred.samples["displY_sec"][0].mean(), abs=0.1)


def test_validate_command_reports_metrics_and_plots(learned, tmp_path, capsys):
    d, _ = learned
    held = tmp_path / "held.csv"
    write_rows(held, synthetic_rows(TAP10, 10, seed=14, perception_sd=0.3))
    assert main(["validate", str(d / "m.dc"), str(held), "--samples", "500",
                 "--json", "--png", str(tmp_path / "png")]) == 0
    out = capsys.readouterr().out
    metrics = json.loads(out[:out.rindex("}") + 1])["metrics"]["all"]
    assert metrics["n"] == 10
    assert metrics["main_rmse"] < 1.5 and metrics["region_accuracy"] >= 0.8
    assert (tmp_path / "png" / "validate_tap_10_right.png").stat().st_size > 1000


def test_plot_draws_a_prediction_whose_mean_lies_outside_its_interval(tmp_path):
    # A secondary that moves 10 cm in 2% of the samples and stays put otherwise: its mean (0.2)
    # lies above its 95% interval [0, 0]. Error bars about the mean cannot draw that (matplotlib
    # refused: the shipped program's validation crashed on such a held-out row).
    from relaff_drake.learning.validation import EFFECTS, Predictions, plot

    row = synthetic_rows(TAP10, 1, seed=16)[0]
    two_regions = np.where(np.arange(1000) < 20, 10.0, 0.0)[None, :]
    samples = {e: (two_regions if e == "displX_sec" else np.zeros((1, 1000))) for e in EFFECTS}
    pred = Predictions([row], samples, {e: np.zeros(1) for e in EFFECTS})
    (path,) = plot(pred, tmp_path)
    assert path.name == "validate_tap_10_right.png" and path.stat().st_size > 1000


def test_metrics_flag_a_wrong_model(learned, tmp_path):
    # A model learned from other data (displacements doubled) must score worse on the same rows.
    d, _ = learned
    from dataclasses import replace
    rows = synthetic_rows(TAP10, 600, seed=15, perception_sd=0.3)
    wrong = [replace(r, displX_main=2 * r.displX_main) for r in rows]
    write_program(learn(wrong), tmp_path / "wrong.dc", "test")
    held = synthetic_rows(TAP10, 6, seed=16, perception_sd=0.3)
    good = by_action(predict(d / "m.dc", held, 500, 0), 1.5)["all"]
    bad = by_action(predict(tmp_path / "wrong.dc", held, 500, 0), 1.5)["all"]
    assert good["main_rmse"] < 1.5 < 5 < bad["main_rmse"]
    assert good["main_coverage95"] > bad["main_coverage95"]


def test_an_action_the_program_does_not_model_is_named(learned, tmp_path, capsys):
    d, _ = learned
    from relaff_drake.learning.synthetic import PUSH15

    held = tmp_path / "push.csv"
    write_rows(held, synthetic_rows(PUSH15, 4, seed=17))
    assert main(["validate", str(d / "m.dc"), str(held), "--samples", "50"]) == 0
    assert "defines no effect of push(15, right): its objects are predicted to stay" in capsys.readouterr().err


def test_validate_reports_the_rows_it_does_not_use(learned, tmp_path, capsys):
    # Rows whose action was outside the action space have no effect to compare with: they are
    # counted, as `relaff learn` counts them, so the numbers add up to the file's rows.
    d, _ = learned
    from dataclasses import replace

    rows = synthetic_rows(TAP10, 8, seed=18, perception_sd=0.3)
    effects = ("displX_main", "displY_main", "displX_sec", "displY_sec")
    outside = {c + s: None for c in effects for s in ("", "_true")}
    rows[:3] = [replace(r, in_action_space=False, **outside) for r in rows[:3]]
    held = tmp_path / "held.csv"
    write_rows(held, rows)
    assert main(["validate", str(d / "m.dc"), str(held), "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "on 5 held-out actions" in out
    assert "3 row(s) not used: action not in the action space, or an object not perceived" in out
    assert main(["validate", str(d / "m.dc"), str(held), "--samples", "20", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rows"] == 8 and report["rows_not_used"] == 3 and report["metrics"]["all"]["n"] == 5


@pytest.mark.parametrize("program, words", [
    # no transition.dc: nothing says where an action leaves the objects
    ("displ(Obj) ~ gaussian(3, 1) := push(Obj).\npush(o1).\n", ["defines no coordX(O):t+1", "transition.dc"]),
    # a transition that covers pushes only
    ("coordX(O):t+1 ~ val(X) := coordX(O):t ~= X, action(push(_, _, _)).\n"
     "coordY(O):t+1 ~ val(Y) := coordY(O):t ~= Y.\n", ["coordX(o1):t+1 is undefined after tap(o1,right,10)"]),
])
def test_validate_a_program_without_a_transition_is_one_clear_line(tmp_path, capsys, program, words):
    model = tmp_path / "no_transition.dc"
    model.write_text(program)
    held = tmp_path / "held.csv"
    write_rows(held, synthetic_rows(TAP10, 3, seed=19))
    assert main(["validate", str(model), str(held), "--samples", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and str(model) in err
    for w in words:
        assert w in err
