"""docs/results.md from result folders (issue 7, item 6): the tables, the figures, the machines
and the exact commands, so anyone can rerun what is reported."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

from relaff_drake.errors import UserError
from relaff_drake.evaluation.faults import Faults
from relaff_drake.evaluation.figures import fault_sizes_figure, faults_figure, figure13, goal_success
from relaff_drake.evaluation.provenance import machine_info
from relaff_drake.evaluation.resultdir import ResultDir, load_result_dir
from relaff_drake.evaluation.recognition import confusion_table, recognition_table
from relaff_drake.evaluation.tables import cells_table, objects_label, table8


def _label(d: ResultDir) -> str:
    c = d.config
    faults = Faults.from_dict(c.get("faults", {}))
    planner = {"flat": "flat Monte-Carlo planner (Algorithm 1)", "search": "search planner"}.get(
        c.get("planner", "flat"), c.get("planner"))  # runs from before --planner used Algorithm 1
    return f"{d.world} world, {c.get('perception', '?')} perception, {planner}, faults: {faults}"


def _perfect_world_for(d: ResultDir, models: list[ResultDir]) -> ResultDir | None:
    """The model-world run on the same scene list with the same planner (and seed, if there is one),
    else on the same list, else the first model-world run."""
    same = [m for m in models if m.run.get("scenes_sha256") == d.run.get("scenes_sha256")]
    planner = d.config.get("planner", "flat")
    same_planner = [m for m in same if m.config.get("planner", "flat") == planner]
    same_seed = [m for m in same_planner if _config(m)["seed"] == _config(d)["seed"]]
    return (same_seed or same_planner or same or models or [None])[0]


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    """A markdown table of the header ``head`` and ``rows``."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cols) + " |" for cols in rows]
    return "\n".join(lines) + "\n"


def _success_cols(s: dict, counts: list[int]) -> list[str]:
    """A summary's goal success (%) for each number of objects in ``counts``, then over all goals."""
    return [_pct(v) for v in goal_success(s, counts)]


def _faults_table(rows: list[tuple[str, ResultDir]]) -> str:
    counts = sorted({int(n) for _, d in rows for n in d.summary["by_objects"]})
    head = ["Run", "Faults"] + [objects_label(n) for n in counts] + ["All goals", "Episodes", "Raised", "Timed out"]
    return _md_table(head, [[f"`{name}`", str(Faults.from_dict(d.config.get("faults", {})))]
                            + _success_cols(d.summary, counts)
                            + [str(d.summary["episodes"]), str(d.summary["errors"]), str(d.summary["timeouts"])]
                            for name, d in rows])


def _config(d: ResultDir) -> dict:
    """A run's settings with the defaults of `relaff eval` filled in (runs from before a setting
    existed lack its key: a missing planner was Algorithm 1, a missing seed 0, a missing
    episode_fn the world's own loop)."""
    return {"seed": 0, "planner": "flat", "episode_fn": None, **d.config}


def _settings_key(d: ResultDir, *leave_out: str) -> tuple:
    """What a run's result depends on besides the settings ``leave_out``: the others and the scene list."""
    config = {k: v for k, v in _config(d).items() if k not in leave_out}
    return json.dumps(config, sort_keys=True), d.run.get("scenes_sha256")


def _commits(d: ResultDir) -> set[str]:
    """The commits a run's commands were made at ("?" where one was not recorded)."""
    return {c.get("git") or "?" for c in d.run.get("commands", [])} or {"?"}


def _git(d: ResultDir) -> str:
    return ", ".join(sorted(_commits(d)))


def _scene_list(d: ResultDir) -> str:
    """The --scenes of the run's command, else its scene list's digest (the list itself is in DIR)."""
    for c in d.run.get("commands", []):
        words = shlex.split(c.get("command", ""))
        if "--scenes" in words[:-1]:
            return f"`{words[words.index('--scenes') + 1]}`"
    return f"sha256 {str(d.run.get('scenes_sha256', '?'))[:8]}"


def seed_groups(runs: list[ResultDir]) -> list[tuple[list[ResultDir], list[ResultDir]]]:
    """Complete runs of the same settings and scene list on two or more seeds, in the given order:
    (the first run of each seed, sorted by seed; the runs left out because their seed is already
    in: pooling them would count those episodes twice)."""
    groups: dict = {}
    for r in runs:
        if r.complete:
            groups.setdefault(_settings_key(r, "seed"), []).append(r)
    out = []
    for g in groups.values():
        by_seed: dict = {}
        for r in g:
            by_seed.setdefault(_config(r)["seed"], r)
        if len(by_seed) >= 2:
            kept = sorted(by_seed.values(), key=lambda r: _config(r)["seed"])
            out.append((kept, [r for r in g if r not in kept]))
    return out


def _count(records: list[dict], objects: int | None = None) -> tuple[int, int]:
    """(successes, episodes), of ``objects`` objects when given; an episode that raised failed."""
    chosen = [r for r in records if objects is None or r["objects"] == objects]
    return sum(bool(r.get("success")) for r in chosen), len(chosen)


def _ratio(k: int, n: int) -> str:
    return "-" if not n else f"{k}/{n} = {100 * k / n:.1f}%"


def _seeds_table(group: list[ResultDir]) -> str:
    """Goal success per seed and pooled over the seeds (counts: the scene lists are balanced, so a
    pooled fraction is also the mean over goals), with the pooled fraction's binomial standard error.
    The pooled row's code column names every commit its runs were made at, so that a pool of two
    codes shows as one."""
    counts = sorted({int(r["objects"]) for d in group for r in d.records})
    head = ["Run", "Seed", "Code (git)"] + [objects_label(n) for n in counts] + ["All goals"]
    rows = [[f"`{d.path.name}`", str(_config(d)["seed"]), _git(d)]
            + [_ratio(*_count(d.records, n)) for n in counts] + [_ratio(*_count(d.records))] for d in group]
    pooled = [r for d in group for r in d.records]
    k, n = _count(pooled)
    se = 100 * (k / n * (1 - k / n) / n) ** 0.5
    codes = ", ".join(sorted(set().union(*map(_commits, group))))
    rows.append(["**pooled**", ", ".join(str(_config(d)["seed"]) for d in group), codes]
                + [_ratio(*_count(pooled, c)) for c in counts] + [f"**{_ratio(k, n)}** (± {se:.1f})"])
    return _md_table(head, rows)


def fault_size_series(runs: list[ResultDir]) -> dict[str, list[tuple[float, ResultDir]]]:
    """Complete physics runs with exactly one fault on, by fault, each beside the clean run whose
    settings and scene list are its own but for the faults (the first such run given) at size 0:
    {fault: [(size, run)]}, sizes ascending. A fault is named by its key, and by its clean run's
    folder too when it has several series. A fault run without a clean one is left out (there is
    nothing to compare it with)."""
    physics = [r for r in runs if r.world == "physics" and r.complete]
    clean = {}
    for r in physics:
        if Faults.from_dict(r.config.get("faults", {})).clean:
            clean.setdefault(_settings_key(r, "faults"), r)
    series: dict = {}
    for r in physics:
        one = Faults.from_dict(r.config.get("faults", {})).single()
        base = clean.get(_settings_key(r, "faults"))
        if one is not None and base is not None:
            series.setdefault((one[0], base.path.name), [(0.0, base)]).append((one[1], r))
    faults = [fault for fault, _base in series]
    return {(fault if faults.count(fault) == 1 else f"{fault} (beside `{base}`)"):
            sorted(points, key=lambda p: p[0]) for (fault, base), points in series.items()}


def _fault_sizes_table(series: dict[str, list[tuple[float, ResultDir]]]) -> str:
    counts = sorted({int(r["objects"]) for points in series.values() for _, d in points for r in d.records})
    head = ["Fault", "Size", "Run", "Code (git)"] + [objects_label(n) for n in counts] + ["All goals", "Actions (mean)"]
    return _md_table(head, [[fault, f"{size:g}", f"`{d.path.name}`", _git(d)] + _success_cols(d.summary, counts)
                            + [f"{d.summary['all_goals']['actions']['mean']:.2f}"]
                            for fault, points in series.items() for size, d in points])


def _runs_table(runs: list[ResultDir]) -> str:
    """One row per run: its settings and goal success by number of objects (the sections below
    have the rest)."""
    counts = sorted({int(n) for r in runs for n in r.summary["by_objects"]})
    head = ["Run", "Scenes", "World", "Perception", "Planner", "Faults", "Seed"] + [objects_label(n) for n in counts]
    head += ["All goals", "Episodes", "Code (git)"]
    rows = []
    for r in runs:
        c = _config(r)  # a run from before a setting was recorded shows the default it ran with
        rows.append([f"`{r.path.name}`", _scene_list(r), r.world, str(c.get("perception", "?")),
                     str(c["planner"]), str(Faults.from_dict(c.get("faults", {}))), str(c["seed"])]
                    + _success_cols(r.summary, counts)
                    + [str(r.summary["episodes"]) + ("" if r.complete else f" of {r.run.get('n_scenes')}"), _git(r)])
    return _md_table(head, rows)


def _machine(m: dict | None) -> str:
    if not m:
        return "not recorded"
    return f"{m.get('cpu')}, {m.get('cores')} cores, {m.get('platform')}, Python {m.get('python')}"


def write_results_doc(dirs: list[str | Path], out: str | Path, argv: list[str] | None = None) -> Path:
    """Write the results page ``out`` for the result folders ``dirs``; figures go to
    ``<out stem>_figures/`` beside it. Returns the page's path.

    Raises:
        UserError: a folder that is not a result folder, or two folders with the same name.
    """
    recognition = [Path(p) for p in dirs if (Path(p) / "recognition.json").exists()]
    runs = [load_result_dir(p) for p in dirs if Path(p) not in recognition]
    names = [r.path.name for r in runs] + [p.name for p in recognition]
    if len(set(names)) != len(names):
        raise UserError(f"result folders must have distinct names, got {names}")
    out = Path(out)
    fig_dir = out.parent / f"{out.stem}_figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    models = [r for r in runs if r.world == "model"]

    parts = ["# Evaluation results\n",
             "Generated from result folders of `relaff eval`; do not edit by hand, regenerate with:\n",
             f"    {shlex.join(argv) if argv else 'relaff report ' + ' '.join(map(str, dirs))}\n",
             f"Report written on: {_machine(machine_info())}.\n",
             "Criteria as in the paper's section 6.3: goal success; motor skills success (every "
             "action's effect within what exploration observed); perceptual skills success (every "
             "perceived centre and size within ±2 cm of the truth). Standard deviations are over the "
             "goal means, as in the paper's Table 8.\n"]
    if runs:
        parts.append("## The runs at a glance: goal success (%)\n")
        parts.append(_runs_table(runs))
    for r in runs:
        parts.append(f"## `{r.path.name}`: {_label(r)}\n")
        if not r.complete:
            parts.append(f"**Incomplete run**: {len(r.records)} of {r.run.get('n_scenes')} episodes finished.\n")
        pw = _perfect_world_for(r, models) if r.world == "physics" else None
        parts.append(table8(r.summary, pw.summary if pw else None))
        if pw:
            parts.append(f"\nPerfect world row from `{pw.path.name}`.\n")
        parts.append("\n" + cells_table(r.summary))
        fig = figure13(r.summary, fig_dir / f"{r.path.name}_figure13.png",
                       title=f"{r.path.name}: {_label(r)}")
        parts.append(f"\n![Figure 13, {r.path.name}]({fig.relative_to(out.parent).as_posix()})\n")
        plan = r.summary["plan_seconds"]["all"]
        if plan["count"]:
            parts.append(f"Planning steps: {plan['count']}, median {plan['median']:.3g} s, max {plan['max']:.3g} s. ")
        parts.append(f"Episode wall time: {r.summary['episode_seconds']['total']:.1f} s in total.\n")
        parts.append(f"Measured on: {_machine(r.run.get('machine'))}.\n\nCommands run in this folder:\n")
        for c in r.run.get("commands", []) or [{"command": "not recorded"}]:
            parts.append(f"    {c['command']}" + (f"    # {c['started_utc']}, git {c.get('git')}" if "started_utc" in c else ""))
        parts.append("")

    faulted = [r for r in runs if not Faults.from_dict(r.config.get("faults", {})).clean]
    sizes = fault_size_series(runs)
    if faulted:
        # the clean baselines: physics runs on a scene list some fault run was made on
        lists = {r.run.get("scenes_sha256") for r in faulted}
        clean = [r for r in runs if r.world == "physics" and r not in faulted and r.run.get("scenes_sha256") in lists]
        rows = [(r.path.name, r) for r in clean + faulted]
        parts.append("## Goal success under faults, beside the clean run\n")
        parts.append(_faults_table(rows))
        # the figure leaves the single faults of the next section to their own figure
        single = {id(d) for points in sizes.values() for size, d in points if size}
        fig = faults_figure([(f"{n} ({Faults.from_dict(r.config.get('faults', {}))})", r.summary)
                             for n, r in rows if id(r) not in single], fig_dir / "faults.png")
        parts.append(f"\n![Goal success under faults]({fig.relative_to(out.parent).as_posix()})\n")
    if sizes:
        parts.append("## Goal success against the size of one fault\n")
        parts.append("Runs with one fault alone, beside the clean run of the same settings and scene list "
                     "(size 0). The code column says where a difference may be the code's, not the fault's.\n")
        parts.append(_fault_sizes_table(sizes))
        fig = fault_sizes_figure({f: [(v, d.summary) for v, d in pts] for f, pts in sizes.items()},
                                 fig_dir / "fault_sizes.png")
        parts.append(f"\n![Goal success against fault size]({fig.relative_to(out.parent).as_posix()})\n")
    groups = seed_groups(runs)
    if groups:
        parts.append("## The same settings on several seeds\n")
        parts.append("Runs whose settings and scene list agree but for `--seed`: goal success per seed "
                     "and pooled, with the pooled figure's binomial standard error in points.\n")
        for kept, left_out in groups:
            parts.append(f"### {_label(kept[0])}, scenes {_scene_list(kept[0])}\n")
            parts.append(_seeds_table(kept))
            if left_out:
                parts.append("\nNot pooled, their seed being in already: "
                             + ", ".join(f"`{d.path.name}` (seed {_config(d)['seed']})" for d in left_out) + ".\n")
    for path in recognition:
        data = json.loads((path / "recognition.json").read_text())
        parts.append(f"## `{path.name}`: action recognition (the paper's Tables 5 and 6)\n")
        parts.append(recognition_table(data["summary"]))
        if data["summary"].get("action_confusion"):
            parts.append("\nConfusion of actions (executed rows, predicted columns; p = push, t = tap, L/R/B = left, "
                         "right, both arms):\n")
            parts.append(confusion_table(data["summary"]))
        s = data["summary"]
        parts.append(f"\n{s['recognised']} of {s['settings']} settings recognised ({s['skipped']} skipped: no "
                     f"executable candidate); {s['candidates_mean']:.1f} candidate (action, object) pairs on average.\n")
        parts.append(f"Measured on: {_machine(data.get('machine'))}; code (git): {data.get('git') or '?'}."
                     f"\n\n    {data['command']}\n")
    out.write_text("\n".join(parts) + "\n")
    return out
