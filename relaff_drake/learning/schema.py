"""The exploration CSV: one row per exploratory action, the paper's Table 1 plus ground truth.

Columns (table frame, centimetres; "secondary minus main" for distances):

    episode, seed                 which episode of which run (the episode's RNG is seeded by both)
    main_id, main_model, main_shape, sec_id, sec_model, sec_shape
    action, arm, param            e.g. tap, right, 10 (arm: left | right | both)
    main_x, main_y, sec_x, sec_y  true centres before the action
    distX, distY                  perceived before the action (empty if perception missed an object)
    distX_true, distY_true
    in_action_space               1 if the arm(s) had IK solutions and the action ran, else 0
    displX_main, displY_main, displX_sec, displY_sec              perceived (empty if not executed
                                                                  or an object was not perceived)
    displX_main_true, displY_main_true, displX_sec_true, displY_sec_true   (empty if not executed)
    exec_note                     what the executor reported besides success (a force stop, a
                                  stroke cut short by reach, no IK solution), else empty

A row that breaks this is refused with the file, the line and the column named.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

from relaff_drake.actions import ARMS
from relaff_drake.catalogue import CATALOGUE, SHAPES
from relaff_drake.errors import UserError

COLUMNS = (
    "episode", "seed",
    "main_id", "main_model", "main_shape", "sec_id", "sec_model", "sec_shape",
    "action", "arm", "param",
    "main_x", "main_y", "sec_x", "sec_y",
    "distX", "distY", "distX_true", "distY_true",
    "in_action_space",
    "displX_main", "displY_main", "displX_sec", "displY_sec",
    "displX_main_true", "displY_main_true", "displX_sec_true", "displY_sec_true",
    "exec_note",
)
# Numeric columns that may be empty, and when.
_PERCEIVED = ("distX", "distY", "displX_main", "displY_main", "displX_sec", "displY_sec")
_TRUE_EFFECTS = ("displX_main_true", "displY_main_true", "displX_sec_true", "displY_sec_true")
_REQUIRED_FLOATS = ("param", "main_x", "main_y", "sec_x", "sec_y", "distX_true", "distY_true")


class CsvError(UserError, ValueError):
    """An exploration CSV that breaks the schema."""


@dataclass(frozen=True)
class ExplorationRow:
    """One exploratory action. Optional floats are None where the schema allows an empty cell."""

    episode: int
    seed: int
    main_id: str
    main_model: str
    main_shape: str
    sec_id: str
    sec_model: str
    sec_shape: str
    action: str
    arm: str
    param: float
    main_x: float
    main_y: float
    sec_x: float
    sec_y: float
    distX: float | None
    distY: float | None
    distX_true: float
    distY_true: float
    in_action_space: bool
    displX_main: float | None = None
    displY_main: float | None = None
    displX_sec: float | None = None
    displY_sec: float | None = None
    displX_main_true: float | None = None
    displY_main_true: float | None = None
    displX_sec_true: float | None = None
    displY_sec_true: float | None = None
    exec_note: str = ""

    @property
    def config(self) -> tuple[str, float, str, str, str]:
        """The discrete configuration (action, param, arm, shape of main, shape of secondary)."""
        return (self.action, self.param, self.arm, self.main_shape, self.sec_shape)

    def observed(self, truth: bool = False) -> dict[str, float] | None:
        """distX/distY and the four displacements, perceived (default) or true; None if any is missing
        or the action did not run."""
        if not self.in_action_space:
            return None
        s = "_true" if truth else ""
        out = {
            "distX": getattr(self, "distX" + s), "distY": getattr(self, "distY" + s),
            "displX_main": getattr(self, "displX_main" + s), "displY_main": getattr(self, "displY_main" + s),
            "displX_sec": getattr(self, "displX_sec" + s), "displY_sec": getattr(self, "displY_sec" + s),
        }
        return None if any(v is None for v in out.values()) else out

    def to_csv_dict(self) -> dict[str, str]:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                out[f.name] = ""
            elif isinstance(v, bool):
                out[f.name] = "1" if v else "0"
            elif isinstance(v, float):
                out[f.name] = format_number(v)
            else:
                out[f.name] = str(v)
        return out


def format_number(v: float) -> str:
    """Floats as written in the CSV: 4 decimals (0.1 mm), integers without a fraction. Rounded
    first, so that reading and writing a file again gives the same text (resume rewrites it)."""
    v = round(float(v), 4) + 0.0  # + 0.0 turns -0.0 into 0.0
    return str(int(v)) if v.is_integer() else f"{v:.4f}"


def _parse_float(text: str, where: str, column: str, optional: bool) -> float | None:
    if text == "":
        if optional:
            return None
        raise CsvError(f"{where}, column {column!r}: empty, but a number is required")
    try:
        v = float(text)
    except ValueError:
        raise CsvError(f"{where}, column {column!r}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise CsvError(f"{where}, column {column!r}: {text!r} is not a finite number")
    return v


def _parse_int(text: str, where: str, column: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise CsvError(f"{where}, column {column!r}: {text!r} is not an integer") from None


def parse_row(raw: dict[str, str], where: str) -> ExplorationRow:
    """An ExplorationRow from one CSV record; CsvError names ``where`` and the column."""
    for c in COLUMNS:
        if raw.get(c) is None:
            raise CsvError(f"{where}: column {c!r} is missing (the row is too short)")
    v = {c: raw[c].strip() for c in COLUMNS}
    for key in ("main", "sec"):
        m = v[f"{key}_model"]
        if m not in CATALOGUE:
            raise CsvError(f"{where}, column '{key}_model': unknown model {m!r}; known: {', '.join(CATALOGUE)}")
        if v[f"{key}_shape"] != CATALOGUE[m].shape:
            raise CsvError(
                f"{where}, column '{key}_shape': {v[f'{key}_shape']!r} is not the shape of model {m!r} "
                f"({CATALOGUE[m].shape}); shapes: {', '.join(SHAPES)}"
            )
    if v["action"] not in ARMS:
        raise CsvError(f"{where}, column 'action': unknown action {v['action']!r}; known: {', '.join(ARMS)}")
    if v["arm"] not in ARMS[v["action"]]:
        raise CsvError(f"{where}, column 'arm': {v['action']} takes arm {' or '.join(ARMS[v['action']])}, "
                       f"not {v['arm']!r}")
    if v["in_action_space"] not in ("0", "1"):
        raise CsvError(f"{where}, column 'in_action_space': {v['in_action_space']!r} is not 0 or 1")
    ran = v["in_action_space"] == "1"
    kw: dict = {
        "episode": _parse_int(v["episode"], where, "episode"),
        "seed": _parse_int(v["seed"], where, "seed"),
        "in_action_space": ran,
    }
    for c in ("main_id", "main_model", "main_shape", "sec_id", "sec_model", "sec_shape", "action", "arm",
              "exec_note"):
        kw[c] = v[c]
    for c in _REQUIRED_FLOATS:
        kw[c] = _parse_float(v[c], where, c, optional=False)
    for c in _PERCEIVED:
        kw[c] = _parse_float(v[c], where, c, optional=True)
    for c in _TRUE_EFFECTS:
        # True effects exist exactly when the action ran.
        kw[c] = _parse_float(v[c], where, c, optional=not ran)
        if not ran and kw[c] is not None:
            raise CsvError(f"{where}, column {c!r}: has a value but in_action_space is 0 (nothing ran)")
    return ExplorationRow(**kw)


def read_exploration_csv(path: str | Path) -> list[ExplorationRow]:
    """Read and check an exploration CSV. CsvError names the file, line and column of a bad cell."""
    path = Path(path)
    try:
        f = path.open(newline="")
    except OSError as e:
        raise CsvError(f"{path}: cannot read: {e.strerror}") from None
    with f:
        reader = csv.DictReader(f)
        header = reader.fieldnames
        if not header:
            raise CsvError(f"{path}: empty file (expected a header line with {', '.join(COLUMNS)})")
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise CsvError(f"{path}, line 1 (header): missing column(s) {', '.join(missing)}")
        rows, seen = [], {}
        for raw in reader:
            where = f"{path}, line {reader.line_num}"
            if None in raw:
                raise CsvError(f"{where}: {len(header) + len(raw[None])} cells, but the header has {len(header)}")
            row = parse_row(raw, where)
            if row.episode in seen:
                raise CsvError(f"{where}, column 'episode': episode {row.episode} repeats (first on line {seen[row.episode]})")
            seen[row.episode] = reader.line_num
            rows.append(row)
    return rows


def write_header(path: str | Path) -> None:
    with Path(path).open("w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerow(COLUMNS)


def append_row(f, row: ExplorationRow) -> None:
    """Append one row to an open text file as one write, then flush to disk, so an interruption leaves
    at most one partial last line (which ``repair_partial_line`` removes on resume)."""
    import io

    buf = io.StringIO()
    csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n").writerow(row.to_csv_dict())
    f.write(buf.getvalue())
    f.flush()
    os.fsync(f.fileno())


def repair_partial_line(path: str | Path) -> bool:
    """Cut a partial last line (no newline: the writer was interrupted mid-row). Returns True if cut."""
    path = Path(path)
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return False
    cut = data.rfind(b"\n") + 1
    with path.open("r+b") as f:
        f.truncate(cut)
    return True


def write_rows(path: str | Path, rows: list[ExplorationRow]) -> None:
    """Write a whole CSV (header and rows in the given order), atomically replacing ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow(r.to_csv_dict())
    os.replace(tmp, path)
