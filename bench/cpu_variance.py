"""Which outputs depend on the CPU: the synthetic benchmarks and every baseline, re-made with numpy's
and OpenBLAS's CPU-specific kernels swapped for others this CPU can run, compared with the default.

    python bench/cpu_variance.py [--work DIR]

numpy picks its SIMD loops by the CPU (``NPY_DISABLE_CPU_FEATURES`` turns the AVX-512 ones off)
and OpenBLAS its kernels (``OPENBLAS_CORETYPE``: Sandybridge, Haswell, and with AVX-512 SkylakeX
and Cooperlake). Each variant re-runs, in fresh processes: ``synth --size tiny`` and the four 2D
baselines on its val split, ``synth3d`` for both 3D tasks and ``lift3d`` / ``hand25d`` on them.
Prints, per output and variant, ``same`` when every file has the same bytes, else the share of
differing numbers and the largest absolute difference.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import orjson

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _variants() -> dict[str, dict[str, str]]:
    from numpy._core._multiarray_umath import __cpu_features__ as cpu

    variants = {"OpenBLAS Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
                "OpenBLAS Haswell": {"OPENBLAS_CORETYPE": "Haswell"}}
    if cpu.get("AVX512F"):
        avx512 = [name for name, on in cpu.items() if on and (name.startswith("AVX512") or name == "X86_V4")]
        variants["numpy without AVX-512"] = {"NPY_DISABLE_CPU_FEATURES": " ".join(avx512)}
        variants["OpenBLAS SkylakeX"] = {"OPENBLAS_CORETYPE": "SkylakeX"}
        variants["OpenBLAS Cooperlake"] = {"OPENBLAS_CORETYPE": "Cooperlake"}
    return variants


def _run(args: list[str], env: dict[str, str]) -> None:
    done = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({done.returncode}):\n{done.stderr[-2000:]}")


def _outputs(out: Path, extra: dict[str, str]) -> dict[str, Path]:
    env = {**os.environ, **extra}
    _run(["posetrack-baselines", "synth", "--size", "tiny", "--seed", "0", "--out", str(out / "synth"),
          "--no-progress"], env)
    results = {"synth tiny (GT, evidence)": out / "synth"}
    for name in ("argmax", "ljpa", "bbox-ljpa", "stgraph"):
        _run(["posetrack-baselines", "run", name, "--benchmark", str(out / "synth"), "--out", str(out / name),
              "--no-progress"], env)
        results[name] = out / name
    for task, baseline in (("body-3d", "lift3d"), ("hand-3d", "hand25d")):
        _run(["posetrack-baselines", "synth3d", "--task", task, "--out", str(out / task)], env)
        _run(["posetrack-baselines", baseline, str(out / task / "evidence"), str(out / baseline)], env)
        results[f"synth3d {task}"] = out / task
        results[baseline] = out / baseline
    return results


def _numbers(path: Path) -> np.ndarray:
    if path.suffix == ".npz":
        with np.load(path) as arrays:
            return np.concatenate([arrays[k].ravel().astype(np.float64) for k in sorted(arrays.files)] or [[]])
    found: list[float] = []

    def walk(node):
        if isinstance(node, dict):
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)
        elif isinstance(node, (int, float)) and not isinstance(node, bool):
            found.append(float(node))

    walk(orjson.loads(path.read_bytes()))
    return np.asarray(found)


def compare(a: Path, b: Path) -> str:
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    if all((b / f).is_file() and (a / f).read_bytes() == (b / f).read_bytes() for f in files):
        return "same"
    differing = total = 0
    largest = 0.0
    for f in files:
        x, y = _numbers(a / f), _numbers(b / f)
        if x.shape != y.shape:
            return f"{f}: different number of values"
        changed = ~((x == y) | (np.isnan(x) & np.isnan(y)))
        differing += int(changed.sum())
        total += x.size
        if changed.any():
            largest = max(largest, float(np.abs(x - y)[changed].max()))
    return f"{differing / max(total, 1):.2%} of numbers differ, by up to {largest:.1e}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, help="keep the outputs here (default: a temporary folder)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="cpu-variance-") as tmp:
        work = args.work or Path(tmp)
        default = _outputs(work / "default", {})
        variants = {name: _outputs(work / f"v{k}", env) for k, (name, env) in enumerate(_variants().items())}
        width = max(map(len, default))
        print(f"numpy {np.__version__}; compared with the kernels numpy and OpenBLAS pick on this CPU")
        for output, path in default.items():
            for name, outputs in variants.items():
                print(f"{output:{width}s}  {name:22s}  {compare(path, outputs[output])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
