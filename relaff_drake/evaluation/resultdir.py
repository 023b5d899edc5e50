"""A result folder of `relaff eval`: what is in it, how it is written and read back.

    DIR/run.json        the settings, the scene list's digest, every command that ran in DIR, the machine
    DIR/scenes.json     the scene list evaluated (so the folder stands alone)
    DIR/episodes.jsonl  one line per finished episode, in the order they finished (resume reads it)
    DIR/results.json    {"run", "episodes" (sorted by scene index), "summary"}
    DIR/table8.md       the paper's Table 8 and the per-cell table
    DIR/figure13.png    the paper's Figure 13
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from relaff_drake.errors import UserError
from relaff_drake.evaluation.figures import figure13
from relaff_drake.evaluation.records import read_records
from relaff_drake.evaluation.runner import EPISODES_FILE, RUN_FILE
from relaff_drake.evaluation.summary import summarize
from relaff_drake.evaluation.tables import cells_table, table8

RESULTS_FILE = "results.json"
TABLE_FILE = "table8.md"
FIGURE_FILE = "figure13.png"


def write_results(out_dir: Path, records: list[dict], perfect_world: dict | None = None) -> dict:
    """Write results.json, table8.md and figure13.png from the run's records; return the summary."""
    out_dir = Path(out_dir)
    run = json.loads((out_dir / RUN_FILE).read_text()) if (out_dir / RUN_FILE).exists() else {}
    summary = summarize(records)
    (out_dir / RESULTS_FILE).write_text(json.dumps({"run": run, "episodes": records, "summary": summary},
                                                   indent=1) + "\n")
    (out_dir / TABLE_FILE).write_text("# Table 8\n\n" + table8(summary, perfect_world)
                                      + "\n## By goal and number of objects\n\n" + cells_table(summary))
    figure13(summary, out_dir / FIGURE_FILE, title=f"{out_dir.name}: performance over goals by number of objects")
    return summary


@dataclass
class ResultDir:
    """A result folder read back: its run.json, its episodes and their summary."""

    path: Path
    run: dict
    records: list[dict]
    summary: dict
    complete: bool  # every scene of the list has a record

    @property
    def config(self) -> dict:
        return self.run.get("config", {})

    @property
    def world(self) -> str:
        return self.config.get("world", "physics")


def load_result_dir(path: str | Path) -> ResultDir:
    """Read a result folder (its episodes.jsonl, so a run still going or interrupted reads too).

    Raises:
        UserError: not a folder, or no run.json / episodes there.
    """
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"{path}: not a result folder (no such directory)")
    if not (path / RUN_FILE).exists():
        raise UserError(f"{path}: not a result folder of `relaff eval` (no {RUN_FILE})")
    run = json.loads((path / RUN_FILE).read_text())
    records = sorted(read_records(path / EPISODES_FILE), key=lambda r: r["scene_index"])
    if not records:
        raise UserError(f"{path}: no finished episodes in {EPISODES_FILE}")
    return ResultDir(path, run, records, summarize(records),
                     complete=len(records) >= int(run.get("n_scenes", len(records))))
