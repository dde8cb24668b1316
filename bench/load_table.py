"""A markdown table of ``bench/load.py --json`` runs, for docs/reliability.md.

Usage: python bench/load_table.py LABEL=run.json [LABEL=run.json ...]

One row per run, in the order given: leaderboard p50 / p99 under load, the same reads on the idle
server (the open-loop reference of the target) and the ratio, how late the client itself sent
(p99), the reads over 50 ms, upload request p50 / p99, upload -> finished p99, and whether the
target (p99 <= 50 ms and <= 5x the idle open-loop p99) held. Older JSON files without the
idle open-loop figures show "-" there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def row(label: str, s: dict) -> str:
    paced = s.get("board_idle_paced_p99_ms")
    ratio = s["board_p99_ms"] / paced if paced else None
    slow = sum(n for _, n, _ in s.get("board_over_50ms_by_second", []))
    met = s["board_p99_ms"] <= 50 and ratio is not None and ratio <= 5
    late = s.get("board_send_late_p99_ms")
    cells = [label,
             f"{s['board_p50_ms']:.1f} / {s['board_p99_ms']:.1f} ms",
             f"{s['board_idle_paced_p50_ms']:.1f} / {paced:.1f} ms" if paced else "-",
             f"{ratio:.1f}x" if ratio is not None else "-",
             f"{late:.1f} ms" if late is not None else "-",
             str(slow),
             f"{s['upload_p50_s']:.2f} / {s['upload_p99_s']:.2f} s",
             f"{s['finished_p99_s']:.1f} s",
             "met" if met else "not met"]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str]) -> None:
    if not argv or any("=" not in a for a in argv):
        sys.exit(__doc__.split("\n\n")[1])
    print("| run | leaderboard p50 / p99 | idle, same reads: p50 / p99 | p99 ratio | client sent late, p99 "
          "| reads > 50 ms | upload request p50 / p99 | upload -> finished p99 | target |")
    print("|---|---|---|---|---|---|---|---|---|")
    for item in argv:
        label, path = item.split("=", 1)
        print(row(label, json.loads(Path(path).read_text())))


if __name__ == "__main__":
    main(sys.argv[1:])
