"""Start-up cost of the Drake-free core: a fresh process importing ``relaff_drake.dc`` and running a
small ``relaff query``, with and without ``scipy.special`` imported first.

    .venv/bin/python benchmarks/bench_startup.py [--repeats 7]

"with scipy.special" is what every start paid while relaff_drake/dc/builtins.py imported it at
module level; now only a poisson/beta/gamma density imports it. Each row is the median wall time of
``--repeats`` fresh interpreters, measured in this one run, so the ratio is comparable.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = ROOT / "tests" / "fixtures" / "dc" / "tap_model.dc"
QUERY = ("from relaff_drake.cli import main; "
         f"main(['query', {str(PROGRAM)!r}, '--query', 'true', '--samples', '100'])")
CASES = {
    "import relaff_drake.dc": "import relaff_drake.dc",
    "relaff query (100 samples)": QUERY,
}


def wall(code: str, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"median of {args.repeats} fresh processes")
    print(f"{'case':<28} {'now (s)':>8} {'with scipy.special (s)':>23} {'ratio':>6}")
    for name, code in CASES.items():
        now = wall(code, args.repeats)
        before = wall("import scipy.special; " + code, args.repeats)
        print(f"{name:<28} {now:8.3f} {before:23.3f} {before / now:6.2f}")


if __name__ == "__main__":
    main()
