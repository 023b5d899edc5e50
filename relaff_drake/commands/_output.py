"""Output files of the commands that write one at the end of their work (act, run, demo: --record;
reach: --png; scenes, learn, report: --out): the file's folder is made before the work, so a long
run never ends in a traceback when it comes to write.
"""

from __future__ import annotations

import os
from pathlib import Path

from relaff_drake.errors import UserError


def prepare_output(path: str | Path, option: str) -> Path:
    """Make the folder of the output file ``path`` (given with ``option``, e.g. "--record") and
    check that the file can be written there.

    Raises:
        UserError: naming the option, the file and the reason (the folder cannot be made or
            written, or the path is a folder).
    """
    p = Path(path)
    existing = next((a for a in p.parents if a.exists()), None)
    if existing is not None and not existing.is_dir():
        raise UserError(f"{option} {path}: {existing} is a file, not a folder")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"{option} {path}: cannot make the folder {p.parent}: {e.strerror or e}") from None
    if p.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    if not os.access(p.parent, os.W_OK):
        raise UserError(f"{option} {path}: the folder {p.parent} is not writable")
    return p
