"""Where and how a run was made: the machine and the exact commands, kept in DIR/run.json."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
from pathlib import Path

RUN_FILE = "run.json"


def machine_info() -> dict:
    """The machine a run was measured on: platform, CPU model, cores, Python."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"platform": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
            "python": platform.python_version()}


def git_commit() -> str | None:
    """The short commit of the code that is running, or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def record_command(out_dir: Path, argv: list[str]) -> None:
    """Add the command that is running in ``out_dir`` (and this machine) to its run.json."""
    path = Path(out_dir) / RUN_FILE
    run = json.loads(path.read_text()) if path.exists() else {}
    run.setdefault("commands", []).append({
        "command": shlex.join(argv),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cwd": os.getcwd(),
        "git": git_commit(),
    })
    run["machine"] = machine_info()
    path.write_text(json.dumps(run, indent=2) + "\n")
