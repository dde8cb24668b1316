"""The baseline tables of README.md and docs/baselines.md, generated from runs, never typed.

Each table sits between two marker comments, ``<!-- baselines-table:NAME begin -->`` and
``<!-- baselines-table:NAME end -->``; :func:`regenerate` replaces what is between them.

* ``val`` (README.md and docs/baselines.md): the val split of the ``val``-size benchmark, seed 0,
  each baseline timed as its own ``posetrack-baselines run`` would be (pairwise training included),
  run time in a column of its own: it depends on the machine and its load, the metrics do not.
* ``small`` (docs/baselines.md): the val split of the ``small`` benchmark, seed 0, metrics only, so
  CI can regenerate it and compare it with the committed text (``--check``).

Usage: ``python -m baselines.tables [--size val|small] [--check]`` (``scripts/regen-tables``).
"""

from __future__ import annotations

import argparse
import difflib
import os
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SEED = 0
SPLIT = "val"

LABELS = {
    "argmax": "argmax-only (best candidate per joint in each box)",
    "ljpa": "L-JPA (exact ILP per person box)",
    "bbox-ljpa": "bbox tracking + L-JPA",
    "stgraph": "spatio-temporal graph partitioning",
}
# Which files hold which table.
TARGETS = {
    "val": ("README.md", "docs/baselines.md"),
    "small": ("docs/baselines.md",),
}


def measure(size: str, *, timed: bool, progress: bool = False, benchmark: Path | None = None) -> list[dict]:
    """Synthesize the benchmark (or reuse ``benchmark``, checked to be that size, seed and generator
    version), run and evaluate every baseline on its val split."""
    from evaluator.formats import load_collection

    from .pairwise import train_from_benchmark
    from .reference import benchmark_info, evaluate_baseline
    from .runner import BASELINE_NAMES, run_baseline
    from .synth import GENERATOR_VERSION, generate_benchmark

    rows = []
    with tempfile.TemporaryDirectory(prefix=f"posetrack-tables-{size}-") as tmp:
        if benchmark is None:
            bench = Path(tmp) / "bench"
            generate_benchmark(size, SEED, bench)
        else:
            bench = Path(benchmark)
            found = benchmark_info(bench)
            expected = {"size": size, "seed": SEED, "generator_version": GENERATOR_VERSION}
            if found != expected:
                raise ValueError(f"{bench / 'benchmark.json'}: found {found}; expected {expected} "
                                 f"(posetrack-baselines synth --size {size} --seed {SEED})")
        gt, report = load_collection(bench / SPLIT / "gt", "gt")
        report.raise_if_errors()
        # Untimed runs share one training (the models are the same bits either way).
        shared = None if timed else train_from_benchmark(bench, progress=progress)
        for name in BASELINE_NAMES:
            start = time.perf_counter()
            out = run_baseline(name, bench, SPLIT, Path(tmp) / name, progress=progress, models=shared)
            seconds = time.perf_counter() - start
            load = os.getloadavg()[0]  # the machine's 1-minute load at the end of the run
            metrics = evaluate_baseline(gt, out, protocol="posetrack")
            counts = metrics["pose_tracking"]["counts"]["total"]
            rows.append({
                "name": name,
                "map": metrics["pose_estimation"]["ap"]["total"],
                "mota": metrics["pose_tracking"]["mota"]["total"],
                "precision": metrics["pose_estimation"]["precision"]["total"],
                "misses": counts["misses"],
                "false_positives": counts["false_positives"],
                "switches": counts["switches"],
                "objects": counts["objects"],
                "seconds": seconds if timed else None,
                "load": load if timed else None,
            })
    return rows


def _num(x: float) -> str:
    return f"{x:.2f}".replace("-", "−")


def render(rows: list[dict], *, timed: bool) -> str:
    head = "| baseline | mAP | MOTA | precision | misses | false pos. | ID switches |"
    rule = "|---|---|---|---|---|---|---|"
    if timed:
        head += " run time (this machine, not reproducible) |"
        rule += "---|"
    lines = [head, rule]
    for r in rows:
        line = (f"| {LABELS[r['name']]} | {_num(r['map'])} | {_num(r['mota'])} | {_num(r['precision'])} "
                f"| {r['misses']:,} | {r['false_positives']:,} | {r['switches']:,} |")
        if timed:
            line += f" {r['seconds']:.0f} s |"
        lines.append(line)
    objects = rows[0]["objects"] if rows else 0
    lines.append("")
    lines.extend(findings(rows))
    loads = ""
    if timed and rows:
        low, high = min(r["load"] for r in rows), max(r["load"] for r in rows)
        loads = f"; 1-minute load average {low:.1f}–{high:.1f} at the end of the runs on {os.cpu_count()} cores"
    lines.append(f"({objects:,} annotated joints in the val split; generated by `scripts/regen-tables --size "
                 f"{'val' if timed else 'small'}`{loads}.)")
    return "\n".join(lines) + "\n"


def _signed(x: float) -> str:
    return ("+" if x >= 0 else "−") + f"{abs(x):.2f}"


def findings(rows: list[dict]) -> list[str]:
    """The thesis's two orderings, computed from the rows (so the prose never types a number)."""
    by = {r["name"]: r for r in rows}
    out = []
    if {"argmax", "ljpa"} <= by.keys():
        a, b = by["argmax"], by["ljpa"]
        fewer = 100.0 * (1 - b["false_positives"] / a["false_positives"]) if a["false_positives"] else 0.0
        out.append(f"L-JPA − argmax-only: mAP {_signed(b['map'] - a['map'])}, "
                   f"{fewer:.0f} % fewer false positives.")
    if {"bbox-ljpa", "stgraph"} <= by.keys():
        a, b = by["bbox-ljpa"], by["stgraph"]
        out.append(f"Spatio-temporal graph − box tracking: MOTA {_signed(b['mota'] - a['mota'])}, "
                   f"mAP {_signed(b['map'] - a['map'])}, false positives ×{b['false_positives'] / max(a['false_positives'], 1):.2f}, "
                   f"ID switches ×{b['switches'] / max(a['switches'], 1):.2f}, misses {b['misses'] - a['misses']:+,}.")
    return [f"- {line}" for line in out] + ([""] if out else [])


def _markers(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- baselines-table:{name} begin -->\n)(.*?)(<!-- baselines-table:{name} end -->)", re.S)


def replace_table(text: str, name: str, table: str, path: str) -> str:
    pattern = _markers(name)
    found = len(pattern.findall(text))
    if found != 1:
        raise ValueError(f"{path}: found {found} '<!-- baselines-table:{name} begin/end -->' marker pairs; "
                         "expected exactly one")
    return pattern.sub(lambda m: m.group(1) + table + m.group(3), text)


def committed_table(name: str, path: Path) -> str:
    text = path.read_text()
    m = _markers(name).search(text)
    if m is None:
        raise ValueError(f"{path}: found no '<!-- baselines-table:{name} begin/end -->' markers")
    return m.group(2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/regen-tables", description=__doc__.split("\n")[0])
    parser.add_argument("--size", choices=sorted(TARGETS), action="append",
                        help="which table(s) to regenerate (default: all; repeatable)")
    parser.add_argument("--check", action="store_true",
                        help="regenerate the small table and exit 1 if the committed one differs (CI)")
    parser.add_argument("--benchmark", type=Path, default=None,
                        help="reuse this benchmark folder (from 'posetrack-baselines synth --size SIZE --seed 0') "
                             "instead of generating one; only with one --size")
    parser.add_argument("--progress", action="store_true")
    args = parser.parse_args(argv)
    if args.check:
        fresh = render(measure("small", timed=False, progress=args.progress), timed=False)
        stale = 0
        for rel in TARGETS["small"]:
            old = committed_table("small", ROOT / rel)
            if old != fresh:
                stale += 1
                sys.stdout.writelines(difflib.unified_diff(
                    old.splitlines(True), fresh.splitlines(True), f"{rel} (committed)", "regenerated"))
        if stale:
            print("the committed small-size table is not what the code produces: run scripts/regen-tables --size small")
            return 1
        print("small-size table matches the code")
        return 0
    sizes = args.size or sorted(TARGETS)
    if args.benchmark is not None and len(sizes) != 1:
        parser.error("--benchmark needs exactly one --size")
    for size in sizes:
        timed = size == "val"
        table = render(measure(size, timed=timed, progress=args.progress, benchmark=args.benchmark), timed=timed)
        for rel in TARGETS[size]:
            path = ROOT / rel
            path.write_text(replace_table(path.read_text(), size, table, rel))
            print(f"{rel}: {size} table regenerated")
        sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
