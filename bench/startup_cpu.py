"""CPU time of starting the server's processes, with the server's garbage-collector thresholds
(``server/__init__.py``) against Python's defaults, in the same run.

    python bench/startup_cpu.py [--repeat 7]

Each sample is a fresh ``python -c`` that imports what ``posetrack-server serve`` and the Celery
worker import (``server.api.app``, ``server.worker.celery_app``); the CPU time (user + system)
of the child is read from ``os.wait4``. Prints the median of each and their ratio.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IMPORTS = "import server.api.app, server.worker.celery_app"
# Python's defaults, set again after `import server` has set the server's thresholds.
DEFAULTS = "import gc, server; gc.set_threshold(700, 10, 10); " + IMPORTS


def _cpu(code: str) -> float:
    process = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"python -c {code!r} failed")
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    server, default = [], []
    for _ in range(args.repeat):  # interleaved, so that the machine's load hits both alike
        server.append(_cpu(IMPORTS))
        default.append(_cpu(DEFAULTS))
    ours, theirs = statistics.median(server), statistics.median(default)
    print(f"start-up imports, median CPU of {args.repeat}: server thresholds {ours:.2f} s, Python defaults "
          f"{theirs:.2f} s, ratio {ours / theirs:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
