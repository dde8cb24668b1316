"""Evaluation speed at PoseTrack-val scale, as a ratio to parsing the same files with json.load.

    python bench/eval_speed.py [--cache DIR] [--sequences 170] [--repeat 3]

Generates (once, into the cache directory) 170 sequences of 100 frames, 30 of them labeled, with
5-10 people, and noisy tracked predictions on every frame, in the PoseTrack 2018 format and (by
``convert``) the 2017 format; then measures, in the same run, for each format:
  reference  CPU time of json.load of every GT and prediction file
  reader     CPU time of load_collection of the GT and the predictions (target <= 1x)
  process    CPU time of a ``posetrack-eval evaluate --basic`` process, start included (<= 1.1x)
(json.load is also timed with the cyclic GC paused, as the readers parse: for reference only);
the wait for a small case (tests/data/poseval/handcrafted_tiny: ``--help``, ``evaluate --basic``
and a full evaluate) against a bare ``python -c pass``; and, for the 2018 data, a full
in-process evaluation (the official evaluator needs about 57x the parse time) and its peak
memory against the total JSON size.
"""

from __future__ import annotations

import argparse
import gc
import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from evaluator.formats import write_sequence  # noqa: E402
from evaluator.joints import NUM_JOINTS  # noqa: E402
from evaluator.model import Sequence  # noqa: E402

TEMPLATE = np.array(
    [(-10, 120), (-10, 80), (-10, 40), (10, 40), (10, 80), (10, 120), (-40, 40), (-30, 15), (-20, -10),
     (20, -10), (30, 15), (40, 40), (0, -15), (0, -30), (0, -50)], dtype=float,
)


def make_sequence(rng, vid: int, frames: int, labeled: int, noisy: bool, people: int, state) -> Sequence:
    image_ids = 10_000_000_000 + vid * 10_000 + np.arange(frames)
    is_labeled = np.zeros(frames, bool)
    is_labeled[np.linspace(0, frames - 1, labeled).astype(int)] = True
    centres, velocity, scale = state
    frame_idx = np.repeat(np.arange(frames), people)
    track = np.tile(np.arange(people), frames)
    pos = centres[track] + frame_idx[:, None] * velocity[track]
    kp = pos[:, None, :] + TEMPLATE[None] * scale[track][:, None, None]
    if noisy:
        kp = kp + rng.normal(0, 4, kp.shape) * scale[track][:, None, None]
        keep = rng.random(frame_idx.size) < 0.92
        track = np.where(rng.random(frame_idx.size) < 0.02, track + 50, track)
    else:
        keep = is_labeled[frame_idx]
    n = int(keep.sum())
    heads = np.column_stack([pos[:, 0] - 20 * scale[track % people], pos[:, 1] - 65 * scale[track % people],
                             pos[:, 0] + 20 * scale[track % people], pos[:, 1] - 35 * scale[track % people]])
    scores = rng.uniform(0.05, 1.0, (n, NUM_JOINTS)) if noisy else np.full((n, NUM_JOINTS), np.nan)
    return Sequence(
        name=f"{vid:06d}_mpii_test", source="bench",
        image_ids=image_ids, frame_ids=image_ids,
        file_names=tuple(f"images/val/{vid:06d}_mpii_test/{f:06d}.jpg" for f in range(frames)),
        is_labeled=is_labeled, ignore_regions=tuple(() for _ in range(frames)),
        person_frame=frame_idx[keep], track_ids=track[keep].astype(np.int64),
        keypoints=kp[keep], visibility=np.ones((n, NUM_JOINTS), np.int8),
        joint_scores=scores, person_scores=np.full(n, np.nan),
        head_boxes=heads[keep] if not noisy else np.full((n, 4), np.nan), boxes=np.full((n, 4), np.nan),
    )


def generate(cache: Path, sequences: int, seed: int = 0) -> tuple[Path, Path]:
    gt_dir, pred_dir = cache / "gt", cache / "pred"
    marker = cache / f"complete-{sequences}-{seed}"
    if marker.exists():
        return gt_dir, pred_dir
    rng = np.random.default_rng(seed)
    for vid in range(1, sequences + 1):
        people = int(rng.integers(5, 11))
        state = (rng.uniform(100, 1100, (people, 2)), rng.normal(0, 2, (people, 2)), rng.uniform(0.6, 1.6, people))
        write_sequence(make_sequence(rng, vid, 100, 30, False, people, state), gt_dir / f"{vid:06d}_mpii_test.json")
        write_sequence(make_sequence(rng, vid, 100, 30, True, people, state), pred_dir / f"{vid:06d}_mpii_test.json")
    marker.write_text("ok")
    return gt_dir, pred_dir


def cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def time_json_load(files: list[Path], *, gc_paused: bool = False) -> float:
    """json.load of every file; ``gc_paused``: with the cyclic GC paused, as the readers run."""
    gc.collect()
    if gc_paused:
        gc.disable()
    start = cpu()
    for f in files:
        with open(f) as handle:
            json.load(handle)
    elapsed = cpu() - start
    gc.enable()
    return elapsed


def time_evaluate(gt_dir: Path, pred_dir: Path, extra: list[str]) -> float:
    from click.testing import CliRunner

    from evaluator.cli import cli

    gc.collect()
    start = cpu()
    result = CliRunner().invoke(cli, ["evaluate", str(gt_dir), str(pred_dir), "--quiet", *extra])
    elapsed = cpu() - start
    if result.exit_code != 0:
        raise SystemExit(f"evaluate failed: {result.output}")
    return elapsed


def time_readers(gt_dir: Path, pred_dir: Path) -> float:
    from evaluator.formats import load_collection

    gc.collect()
    start = cpu()
    for role, folder in (("gt", gt_dir), ("pred", pred_dir)):
        _, report = load_collection(folder, role)
        if not report.ok:
            raise SystemExit(f"reading {folder} failed: {report.problems[:3]}")
    return cpu() - start


def time_process(gt_dir: Path, pred_dir: Path, extra: list[str]) -> float:
    """CPU time of a whole ``posetrack-eval evaluate`` process (interpreter start included)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    cmd = [sys.executable, "-m", "evaluator.cli", "evaluate", str(gt_dir), str(pred_dir), "--quiet", *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"evaluate failed: {done.stderr[-2000:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def time_small_case(repeat: int) -> dict[str, tuple[float, float]]:
    """Best-of-repeat (wall, CPU) of small-case processes: a bare interpreter, ``--help`` and
    ``evaluate`` of tests/data/poseval/handcrafted_tiny (--basic and everything)."""
    import time

    case = ROOT / "tests" / "data" / "poseval" / "handcrafted_tiny"
    evaluate = [sys.executable, "-m", "evaluator.cli", "evaluate", str(case / "gt"), str(case / "pred"), "--quiet"]
    commands = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "posetrack-eval --help": [sys.executable, "-m", "evaluator.cli", "--help"],
        "evaluate --basic": [*evaluate, "--basic"],
        "evaluate (everything, 1000 resamples)": evaluate,
    }
    runs: dict[str, tuple[float, float]] = {}
    for label, cmd in commands.items():
        for _ in range(repeat):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu_time = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            best = runs.get(label)
            runs[label] = (min(best[0], wall), min(best[1], cpu_time)) if best else (wall, cpu_time)
    return runs


def as_posetrack17(cache: Path, gt_dir: Path, pred_dir: Path) -> tuple[Path, Path]:
    """The same data in the 2017 annolist format (converted once, next to the 2018 files)."""
    from evaluator.formats import load_collection

    out = cache / "pt17"
    marker = out / f"complete-{len(list(gt_dir.glob('*.json')))}"
    if not marker.exists():
        for role, folder in (("gt", gt_dir), ("pred", pred_dir)):
            collection, _report = load_collection(folder, role)
            for name, seq in collection.items():
                write_sequence(seq, out / role / f"{name}.json", format="posetrack17")
        marker.write_text("ok")
    return out / "gt", out / "pred"


def peak_memory(gt_dir: Path, pred_dir: Path, extra: list[str]) -> int:
    """Peak RSS (bytes) of a fresh evaluation process above that of the interpreter with the
    evaluator imported. Read from /proc (VmHWM), since ru_maxrss survives exec on Linux."""
    code = (
        "import re;from click.testing import CliRunner;from evaluator.cli import cli;"
        "import evaluator.commands.evaluate, evaluator.results;"
        "hwm=lambda: int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1));"
        "base=hwm();"
        f"r=CliRunner().invoke(cli,['evaluate',{str(gt_dir)!r},{str(pred_dir)!r},'--quiet',*{extra!r}]);"
        "print(base, hwm(), r.exit_code)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout.split()
    return (int(out[1]) - int(out[0])) * 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", type=Path, default=ROOT / ".cache" / "bench_eval_speed")
    parser.add_argument("--sequences", type=int, default=170)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--protocol", default="posetrack")
    parser.add_argument("--scale", type=int, default=0, help="instead: N x the data against 1 x (bench/scale.py)")
    args = parser.parse_args()
    if args.scale:
        from scale import run as run_scale

        return run_scale(args.scale, args.cache / "scale")
    gt_dir, pred_dir = generate(args.cache, args.sequences)
    core = ["--protocol", args.protocol, "--basic"]
    full = ["--protocol", args.protocol, "--bootstrap", "1000"]
    formats = {"posetrack18": (gt_dir, pred_dir), "posetrack17": as_posetrack17(args.cache, gt_dir, pred_dir)}
    for name, (gt, pred) in formats.items():
        files = sorted(gt.glob("*.json")) + sorted(pred.glob("*.json"))
        size = sum(f.stat().st_size for f in files)
        ref = min(time_json_load(files) for _ in range(args.repeat))
        ref_paused = min(time_json_load(files, gc_paused=True) for _ in range(args.repeat))
        read = min(time_readers(gt, pred) for _ in range(args.repeat))
        proc = min(time_process(gt, pred, core) for _ in range(args.repeat))
        print(f"{name}: {args.sequences} sequences, {len(files)} files, {size / 1e6:.1f} MB JSON; "
              f"json.load (reference) {ref:.3f} s CPU ({ref_paused:.3f} s with the GC paused, as the readers run)")
        print(f"  readers (load_collection, GT + predictions): {read:.3f} s CPU, ratio {read / ref:.2f}x (target <= 1x)")
        print(f"  posetrack-eval evaluate --basic process, start included: {proc:.3f} s CPU, "
              f"ratio {proc / ref:.2f}x (target <= 1.1x)")
    print("small case (tests/data/poseval/handcrafted_tiny), whole processes, best of "
          f"{max(args.repeat, 5)}:")
    for label, (wall, cpu_time) in time_small_case(max(args.repeat, 5)).items():
        print(f"  {label}: {wall:.3f} s wall, {cpu_time:.3f} s CPU")
    files = sorted(gt_dir.glob("*.json")) + sorted(pred_dir.glob("*.json"))
    size = sum(f.stat().st_size for f in files)
    ref = min(time_json_load(files) for _ in range(args.repeat))
    ours_core = min(time_evaluate(gt_dir, pred_dir, core) for _ in range(args.repeat))
    ours_full = min(time_evaluate(gt_dir, pred_dir, full) for _ in range(args.repeat))
    peak = peak_memory(gt_dir, pred_dir, full)
    print(f"posetrack18 in-process: evaluate --basic (mAP + CLEAR MOT, both tasks): {ours_core:.3f} s CPU, "
          f"ratio {ours_core / ref:.2f}x (official poseval ~57x)")
    print(f"evaluate, everything (+ OKS-AP, PCKh, MT/ML/FM, MOTA sweep, HOTA, IDF1, 1000 bootstrap resamples): "
          f"{ours_full:.3f} s CPU, ratio {ours_full / ref:.2f}x (target <= 2.0x)")
    print(f"peak memory above interpreter (everything): {peak / 1e6:.0f} MB = {peak / size:.2f}x the JSON size (target < 3x)")

if __name__ == "__main__":
    main()
