"""The evaluator's complete output on fixed inputs, recorded per evaluator version.

``evaluator_results.json`` (beside this file) holds, for every case below, the sha256 of its input
files and the evaluator's full JSON document (both 2D protocols, every metric, the bootstrap
intervals with a fixed seed, per-sequence results). ``tests/test_golden_results.py`` recomputes it:
a difference without a version bump fails and names the one command that bumps the version,
records a CHANGELOG line and rewrites this file (``scripts/bump-evaluator``).

Cases: every conformance case in ``tests/data/poseval``, the COCO case, a ``posetrack-baselines
synth --size tiny`` val split with predictions derived from its GT by seeded noise, and a small
seeded body-3d and hand-3d split with shifted predictions. The generated inputs depend on
generators outside the evaluator; their input hash tells such a change apart from an evaluator
change (re-record with ``--write``, no bump).

Run: ``python tests/golden/golden_results.py --check`` (or ``--write``).
"""

from __future__ import annotations

import hashlib
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import orjson

TESTS = Path(__file__).resolve().parent.parent
REPO_ROOT = TESTS.parent
DATA = TESTS / "data"
GOLDEN_FILE = Path(__file__).resolve().parent / "evaluator_results.json"
BOOTSTRAP = 100  # resamples: every code path of the intervals, cheaper than the default 1000
SEED = 0
PROTOCOLS_2D = ("posetrack", "poseval")
BUMP_COMMAND = 'scripts/bump-evaluator {patch|minor|major} "what changed"'
RECORD_COMMAND = "python tests/golden/golden_results.py --write"


def _inputs_hash(*folders_or_files: Path) -> str:
    digest = hashlib.sha256()
    for root in folders_or_files:
        paths = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
        for path in paths:
            digest.update(path.relative_to(root.parent).as_posix().encode() + b"\0")
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _normalised(document: dict) -> dict:
    """The JSON as stored (orjson: NaN -> null, numpy -> lists)."""
    return orjson.loads(orjson.dumps(document, option=orjson.OPT_SERIALIZE_NUMPY))


def _evaluate_2d(gt_dir: Path, pred_dir: Path) -> dict:
    from evaluator.evaluate import evaluate
    from evaluator.formats import load_collection

    gt, gt_report = load_collection(gt_dir, "gt")
    pred, pred_report = load_collection(pred_dir, "pred")
    gt_report.raise_if_errors()
    pred_report.raise_if_errors()
    return {protocol: _normalised(evaluate(gt, pred, protocol=protocol, per_sequence=True,
                                           bootstrap=BOOTSTRAP, seed=SEED))
            for protocol in PROTOCOLS_2D}


def _poseval_case(name: str):
    case = DATA / "poseval" / name
    return _inputs_hash(case / "gt", case / "pred"), _evaluate_2d(case / "gt", case / "pred")


def _coco_case():
    from evaluator.errors import Report
    from evaluator.formats.coco import read_coco_ground_truth, read_coco_results
    from evaluator.metrics.oks import COCO_SIGMAS, coco_keypoint_eval

    gt_path, results_path = DATA / "coco" / "example_coco_val.json", DATA / "coco" / "example_coco_preds.json"
    report = Report()
    gt = read_coco_ground_truth(gt_path, report)
    detections = read_coco_results(results_path, gt, report)
    report.raise_if_errors()
    return _inputs_hash(gt_path, results_path), _normalised({"stats": coco_keypoint_eval(gt, detections, COCO_SIGMAS).stats})


def synthetic_predictions(gt_dir: Path, out: Path, seed: int = SEED) -> Path:
    """Predictions made from GT by a seeded perturbation: 15 % of the people dropped, keypoint
    noise (sigma 4 px), random scores, and two tracks' ids swapped from each sequence's middle on."""
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    for path in sorted(gt_dir.glob("*.json")):
        doc = orjson.loads(path.read_bytes())
        frames = sorted({a["image_id"] for a in doc["annotations"]})
        middle = frames[len(frames) // 2] if frames else 0
        annotations = []
        for ann in doc["annotations"]:
            keypoints = np.asarray(ann["keypoints"], float).reshape(-1, 3)
            visible = keypoints[:, 2] > 0
            if not visible.any() or rng.random() < 0.15:
                continue
            keypoints[:, :2] += rng.normal(0.0, 4.0, (len(keypoints), 2))
            keypoints[~visible] = 0.0
            keypoints[visible, 2] = 1.0
            track = ann["track_id"]
            if ann["image_id"] >= middle and track in (0, 1):
                track = 1 - track
            scores = np.where(visible, rng.uniform(0.05, 1.0, len(keypoints)), 0.0)
            annotations.append({"image_id": ann["image_id"], "track_id": track, "category_id": 1,
                                "id": ann["id"], "keypoints": keypoints.ravel().tolist(),
                                "scores": scores.tolist(), "score": float(scores[visible].mean())})
        (out / path.name).write_bytes(orjson.dumps({"images": doc["images"], "annotations": annotations,
                                                    "categories": doc["categories"]}))
    return out


def _synth_case_cli():
    import subprocess

    with tempfile.TemporaryDirectory(prefix="golden-synth-") as tmp:
        root = Path(tmp) / "bench"
        done = subprocess.run([sys.executable, "-m", "baselines.cli", "synth", "--size", "tiny", "--seed", str(SEED),
                               "--out", str(root), "--no-progress"], cwd=REPO_ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"posetrack-baselines synth --size tiny failed:\n{done.stderr}")
        gt_dir = root / "val" / "gt"
        pred_dir = synthetic_predictions(gt_dir, Path(tmp) / "pred")
        return _inputs_hash(gt_dir, pred_dir), _evaluate_2d(gt_dir, pred_dir)


def _case_3d(task: str):
    sys.path.insert(0, str(TESTS))
    from server_helpers import shifted_3d, synth3d_split

    from evaluator.pose3d.evaluate import evaluate_body3d, evaluate_hand3d

    with tempfile.TemporaryDirectory(prefix=f"golden-{task}-") as tmp:
        split = synth3d_split(task, Path(tmp) / "split", seed=SEED)
        pred = shifted_3d(task, split / "gt", Path(tmp) / "pred", 7.5)
        evaluate = evaluate_body3d if task == "body-3d" else evaluate_hand3d
        return _inputs_hash(split / "gt", pred), _normalised(evaluate(split / "gt", pred, per_sequence=True))


def case_names() -> list[str]:
    cases = sorted(p.name for p in (DATA / "poseval").iterdir() if (p / "gt").is_dir())
    return [f"poseval/{name}" for name in cases] + ["coco/example", "synth/tiny-val", "synth3d/body-3d",
                                                     "synth3d/hand-3d"]


def compute_case(name: str) -> dict:
    kind, _, case = name.partition("/")
    if kind == "poseval":
        inputs, results = _poseval_case(case)
    elif kind == "coco":
        inputs, results = _coco_case()
    elif kind == "synth":
        inputs, results = _synth_case_cli()
    elif kind == "synth3d":
        inputs, results = _case_3d(case)
    else:
        raise ValueError(f"unknown golden case {name!r}; expected one of {', '.join(case_names())}")
    return {"inputs_sha256": inputs, "results": results}


def compute(cases: list[str] | None = None) -> dict:
    return {name: compute_case(name) for name in (cases or case_names())}


def document(version: str, cases: dict) -> dict:
    return {"evaluator_version": version,
            "note": f"written by {RECORD_COMMAND} (via scripts/bump-evaluator); do not edit by hand",
            "bootstrap": BOOTSTRAP, "seed": SEED, "cases": cases}


def _with_version(node, version: str):
    # Computed in a process that still has the old version: the stored documents name the new one.
    if isinstance(node, dict):
        return {k: (version if k == "evaluator_version" else _with_version(v, version)) for k, v in node.items()}
    if isinstance(node, list):
        return [_with_version(v, version) for v in node]
    return node


def write(path: Path, version: str, cases: dict) -> None:
    """One line per case and protocol: reviewable as a diff, half the size of a fully indented file."""
    data = document(version, _with_version(cases, version))
    compact = orjson.OPT_SORT_KEYS | orjson.OPT_SERIALIZE_NUMPY

    def block(node: dict, depth: int, indent: str) -> bytes:
        if depth == 0 or not isinstance(node, dict):
            return orjson.dumps(node, option=compact)
        inner = indent + "  "
        items = [inner.encode() + orjson.dumps(key) + b": " + block(node[key], depth - 1, inner) for key in sorted(node)]
        return b"{\n" + b",\n".join(items) + b"\n" + indent.encode() + b"}"

    # document > cases > case > results > protocol: compact from the protocol's document down.
    path.write_bytes(block(data, 4, "") + b"\n")


def _without_versions(node):
    # The result documents name their evaluator version; the version is compared on its own.
    if isinstance(node, dict):
        return {k: _without_versions(v) for k, v in node.items() if k != "evaluator_version"}
    if isinstance(node, list):
        return [_without_versions(v) for v in node]
    return node


def differences(expected, actual, path: str = "", limit: int = 10) -> list[str]:
    """Where two JSON trees differ (numbers within 1e-9 relative / 1e-12 absolute are equal:
    the last bits of a float sum may differ between CPUs)."""
    found: list[str] = []

    def walk(a, b, where):
        if len(found) >= limit:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b)):
                if key not in a or key not in b:
                    found.append(f"{where}/{key}: {'added' if key not in a else 'removed'}")
                else:
                    walk(a[key], b[key], f"{where}/{key}")
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{where}[{i}]")
        elif (isinstance(a, (int, float)) and isinstance(b, (int, float))
              and not isinstance(a, bool) and not isinstance(b, bool)):
            if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
                found.append(f"{where}: {a!r} -> {b!r}")
        elif a != b:
            found.append(f"{where}: {str(a)[:60]} -> {str(b)[:60]}")

    walk(_without_versions(expected), _without_versions(actual), path)
    return found


def check(path: Path, version: str, cases: list[str] | None = None) -> list[str]:
    """Problems (empty when the golden file is right for this evaluator version)."""
    if not path.is_file():
        return [f"{path}: missing; record it with {RECORD_COMMAND}"]
    golden = orjson.loads(path.read_bytes())
    names = cases or case_names()
    missing = [name for name in names if name not in golden["cases"]]
    if missing:
        return [f"{path}: no golden results for {', '.join(missing)}; record them with {RECORD_COMMAND}"]
    problems: list[str] = []
    changed: list[str] = []
    for name in names:
        recorded = golden["cases"][name]
        current = compute_case(name)
        if current["inputs_sha256"] != recorded["inputs_sha256"]:
            problems.append(f"{name}: the input files changed (their generator, not the evaluator?); if the evaluator "
                            f"did not change, re-record with {RECORD_COMMAND}")
            continue
        diff = differences(recorded["results"], current["results"], name)
        if diff:
            changed.append(name)
            problems.extend(diff)
    if changed and golden["evaluator_version"] == version:
        problems.insert(0, f"the evaluator's output changed on {len(changed)} case(s) ({', '.join(changed)}) but its "
                           f"version is still {version}. Bump it (docs/versioning.md says which part), which also "
                           f"records a CHANGELOG.md line and rewrites {path.name}:\n    {BUMP_COMMAND}")
    elif changed:
        problems.insert(0, f"the evaluator is {version} but {path.name} holds {golden['evaluator_version']}'s output "
                           f"(version edited by hand?); record it with {RECORD_COMMAND}")
    elif golden["evaluator_version"] != version:
        problems.append(f"{path.name} is keyed by evaluator {golden['evaluator_version']}, the evaluator is {version}; "
                        f"record it with {RECORD_COMMAND}")
    return problems


def main(argv: list[str]) -> int:
    import evaluator

    if argv[:1] == ["--write"]:
        write(GOLDEN_FILE, evaluator.__version__, compute())
        print(f"wrote {GOLDEN_FILE} for evaluator {evaluator.__version__}")
        return 0
    if argv[:1] == ["--check"]:
        problems = check(GOLDEN_FILE, evaluator.__version__)
        print("\n".join(problems) or f"golden results match evaluator {evaluator.__version__}")
        return 1 if problems else 0
    print(f"usage: {Path(__file__).name} --check | --write", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.path.insert(0, str(REPO_ROOT))
    sys.exit(main(sys.argv[1:]))
