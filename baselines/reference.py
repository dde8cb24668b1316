"""Reference scores: every baseline run on a split, evaluated, collected into one JSON document.

Shape (``baselines/reference_scores.json`` is this, made on the ``tiny`` benchmark, seed 0)::

    {"evaluator_version": "...", "protocol": "posetrack", "split": "test",
     "benchmark": {"size": "tiny", "seed": 0, "generator_version": "1"},
     "baselines": {"argmax": {<evaluate() result>}, "ljpa": {...}, ...}}

``posetrack-eval check --reference A --results B`` compares two such documents.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import orjson

from evaluator import __version__ as evaluator_version
from evaluator.evaluate import evaluate
from evaluator.formats import load_collection
from evaluator.validation import validate_submission

from .multicut import DEFAULT_SOLVER
from .pairwise import train_from_benchmark
from .runner import BASELINE_NAMES, run_baseline


def benchmark_info(benchmark_dir: Path) -> dict:
    meta = orjson.loads((Path(benchmark_dir) / "benchmark.json").read_bytes())
    return {"size": meta.get("size"), "seed": meta.get("seed"), "generator_version": meta.get("generator_version")}


def evaluate_baseline(gt, pred_dir: Path, *, protocol: str) -> dict:
    """Read and validate one baseline's predictions, then evaluate them (both tasks)."""
    pred, read_report = load_collection(pred_dir, "pred")
    read_report.raise_if_errors()
    validate_submission(gt, pred, protocol=protocol, pred_root=str(pred_dir), read_report=read_report).raise_if_errors()
    return evaluate(gt, pred, protocol=protocol)


def reference_scores(
    benchmark_dir: Path,
    *,
    split: str = "test",
    protocol: str = "posetrack",
    names: tuple[str, ...] = BASELINE_NAMES,
    predictions_dir: Path | None = None,
    solver: str = DEFAULT_SOLVER,
    progress: bool = False,
) -> dict:
    """Run ``names`` on ``split``, evaluate each against the split's GT, return the document.

    Predictions go to ``predictions_dir/<name>`` when given, else to a temporary folder.
    """
    benchmark_dir = Path(benchmark_dir)
    gt, report = load_collection(benchmark_dir / split / "gt", "gt")
    report.raise_if_errors()
    models = train_from_benchmark(benchmark_dir, progress=progress)
    results = {}
    with tempfile.TemporaryDirectory(prefix="posetrack-reference-") as tmp:
        root = Path(predictions_dir) if predictions_dir is not None else Path(tmp)
        for name in names:
            out = run_baseline(name, benchmark_dir, split, root / name, progress=progress, models=models,
                               solver=solver)
            results[name] = evaluate_baseline(gt, out, protocol=protocol)
    return {
        "evaluator_version": evaluator_version,
        "protocol": protocol,
        "split": split,
        "benchmark": benchmark_info(benchmark_dir),
        "baselines": results,
    }
