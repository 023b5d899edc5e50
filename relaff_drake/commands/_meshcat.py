"""Meshcat plumbing shared by the commands that show a run (act, run, demo): one place that opens
the viewer for --meshcat / --record and one loop that keeps its server alive until Ctrl-C.

Drake is imported inside the functions, so importing this module stays Drake-free.
"""

from __future__ import annotations

import sys
import time


def open_meshcat(show: bool, record: str | None):
    """A Meshcat when the run is shown live (``show``) or recorded (``record``), else None.

    Args:
        show: the user asked to watch live: the URL is printed on stderr.
        record: the replay file the user asked for (a recording needs a Meshcat too).
    Returns:
        pydrake.geometry.Meshcat or None.
    """
    if not (show or record):
        return None
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    if show:
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    return meshcat


def serve_until_interrupted() -> None:
    """Keep the process, and so its Meshcat server, alive until the user presses Ctrl-C."""
    print("serving Meshcat; Ctrl-C to stop", file=sys.stderr)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:  # the way to stop serving: not an error
        pass
