"""The exploration CSV: round trip, and malformed files refused with the line and column named."""

import pytest

from relaff_drake.learning.schema import (COLUMNS, CsvError, append_row, read_exploration_csv,
                                          repair_partial_line, write_header, write_rows)
from relaff_drake.learning.synthetic import TAP10, synthetic_rows


def _write(tmp_path, rows):
    path = tmp_path / "data.csv"
    write_rows(path, rows)
    return path


def test_round_trip(tmp_path):
    rows = synthetic_rows(TAP10, 5, seed=1, perception_sd=0.5)
    back = read_exploration_csv(_write(tmp_path, rows))
    assert [r.episode for r in back] == [0, 1, 2, 3, 4]
    assert back[2].distX == pytest.approx(rows[2].distX, abs=1e-4)
    assert back[2].config == ("tap", 10.0, "right", "sprism", "sprism")
    assert back[0].observed()["displX_main"] == pytest.approx(rows[0].displX_main, abs=1e-4)


def _edit(path, line_no, column, value):
    lines = path.read_text().splitlines()
    cells = lines[line_no - 1].split(",")
    cells[COLUMNS.index(column)] = value
    lines[line_no - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("column, value, message", [
    ("distX_true", "abc", "line 3, column 'distX_true': 'abc' is not a number"),
    ("displX_sec_true", "", "line 3, column 'displX_sec_true': empty, but a number is required"),
    ("main_model", "cube", "line 3, column 'main_model': unknown model 'cube'"),
    ("main_shape", "lbar", "line 3, column 'main_shape': 'lbar' is not the shape of model"),
    ("arm", "both", "line 3, column 'arm': tap takes arm left or right"),
    ("in_action_space", "yes", "line 3, column 'in_action_space': 'yes' is not 0 or 1"),
    ("episode", "0", "line 3, column 'episode': episode 0 repeats (first on line 2)"),
    ("param", "nan", "line 3, column 'param': 'nan' is not a finite number"),
])
def test_bad_cell_is_refused_with_line_and_column(tmp_path, column, value, message):
    path = _write(tmp_path, synthetic_rows(TAP10, 4, seed=2))
    _edit(path, 3, column, value)
    with pytest.raises(CsvError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_exploration_csv(path)


def test_missing_column_and_short_rows(tmp_path):
    path = _write(tmp_path, synthetic_rows(TAP10, 3, seed=3))
    lines = path.read_text().splitlines()
    i = COLUMNS.index("distY")
    path.write_text("\n".join(",".join(c for k, c in enumerate(l.split(",")) if k != i) for l in lines) + "\n")
    with pytest.raises(CsvError, match=r"line 1 \(header\): missing column\(s\) distY"):
        read_exploration_csv(path)
    path = _write(tmp_path, synthetic_rows(TAP10, 3, seed=3))
    lines = path.read_text().splitlines()
    lines[2] = ",".join(lines[2].split(",")[:10])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(CsvError, match=r"line 3: column 'param' is missing"):
        read_exploration_csv(path)


def test_unexecuted_action_has_no_effects(tmp_path):
    path = _write(tmp_path, synthetic_rows(TAP10, 2, seed=4))
    _edit(path, 2, "in_action_space", "0")
    with pytest.raises(CsvError, match="line 2, column 'displX_main_true': has a value but in_action_space is 0"):
        read_exploration_csv(path)


def test_partial_last_line_is_cut(tmp_path):
    path = tmp_path / "d.csv"
    write_header(path)
    rows = synthetic_rows(TAP10, 2, seed=5)
    with path.open("a", newline="") as f:
        append_row(f, rows[0])
        f.write("1,5,o1,spri")  # interrupted mid-row
    assert repair_partial_line(path)
    assert not repair_partial_line(path)
    assert [r.episode for r in read_exploration_csv(path)] == [0]


def test_writing_what_was_read_gives_the_same_text(tmp_path):
    from dataclasses import replace

    rows = synthetic_rows(TAP10, 3, seed=6, perception_sd=0.5)
    rows[0] = replace(rows[0], displX_sec_true=-0.00001, displY_sec_true=2.99999)
    path = _write(tmp_path, rows)
    again = tmp_path / "again.csv"
    write_rows(again, read_exploration_csv(path))
    assert again.read_text() == path.read_text()
    assert ",0,3," in path.read_text().splitlines()[1] + ","
