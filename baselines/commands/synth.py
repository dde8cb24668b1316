"""``posetrack-baselines synth``: write the synthetic benchmark (and optionally its statistics)."""

from __future__ import annotations

import time
from pathlib import Path

import click
import orjson


def write_benchmark_stats(out_dir: Path) -> Path:
    """``DIR/stats.json`` and ``DIR/stats.png`` from the GT and evidence files on disk."""
    from evaluator.formats import load_collection

    from ..evidence import evidence_path, read_evidence
    from ..synth.stats import collection_arrays, collection_stats, evidence_stats, write_stats_figure

    meta = orjson.loads((out_dir / "benchmark.json").read_bytes())
    stats: dict = {"size": meta["size"], "seed": meta["seed"], "generator_version": meta["generator_version"], "splits": {}}
    arrays = {}
    for split, names in meta["splits"].items():
        collection, report = load_collection(out_dir / split / "gt", role="gt")
        report.raise_if_errors()
        evidence = [read_evidence(evidence_path(out_dir, split, n)) for n in names]
        stats["splits"][split] = {**collection_stats(collection), "evidence": evidence_stats(evidence)}
        arrays[split] = collection_arrays(collection)
    path = out_dir / "stats.json"
    path.write_bytes(orjson.dumps(stats, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS) + b"\n")
    write_stats_figure(arrays, out_dir / "stats.png")
    return path


@click.command("synth")
@click.option("--size", type=click.Choice(["tiny", "small", "val"]), default="small", show_default=True,
              help="tiny: tests; small: the demo; val: 170 val sequences (PoseTrack-val scale).")
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed, same bytes.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Benchmark folder to write (DIR/{train,val,test}/{gt,evidence}).")
@click.option("--stats", "with_stats", is_flag=True, help="Also write DIR/stats.json and DIR/stats.png.")
@click.option("--progress/--no-progress", default=False, help="Show a progress bar.")
def synth_command(size: str, seed: int, out_dir: Path, with_stats: bool, progress: bool) -> None:
    """Generate the synthetic PoseTrack benchmark: GT, detector evidence, benchmark.json."""
    from ..synth import SIZES, generate_benchmark

    bar = None
    if progress:
        from tqdm import tqdm

        bar = lambda items: tqdm(items, desc=f"synth {size}", unit="seq")  # noqa: E731
    started = time.perf_counter()
    generate_benchmark(size, seed, out_dir, progress=bar)
    elapsed = time.perf_counter() - started
    counts = SIZES[size].counts
    click.echo(
        f"wrote {sum(counts.values())} sequences ({', '.join(f'{k} {v}' for k, v in counts.items())}) "
        f"to {out_dir} in {elapsed:.1f} s"
    )
    if with_stats:
        path = write_benchmark_stats(out_dir)
        click.echo(f"statistics: {path} and {path.with_suffix('.png')}")
