"""baselines.fpmath is the C library's function on every element, and the synthetic benchmark and
the baselines call nothing else for the functions whose numpy loop depends on the CPU."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from baselines import fpmath

BASELINES = Path(fpmath.__file__).resolve().parent
# numpy's float64 functions with AVX-512 (SVML-derived) loops, and np.angle, which calls arctan2;
# bench/fpmath_cpu.py measures the ones the baselines used.
CPU_DEPENDENT = {"exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "power", "float_power", "arctan2",
                 "arctan", "arcsin", "arccos", "arcsinh", "arccosh", "arctanh", "sinh", "cosh", "tan", "cbrt",
                 "angle", "logaddexp", "logaddexp2"}


def _sample(rng, n=20_000):
    return np.concatenate([rng.uniform(-30, 30, n), rng.normal(0, 1e-3, n), [0.0, -0.0, 1.0, -1.0, 700.0, -750.0]])


@pytest.mark.parametrize(("name", "reference", "domain"), [
    ("exp", math.exp, lambda x: x),
    ("log", math.log, lambda x: np.abs(x) + 1e-300),
    ("log1p", math.log1p, lambda x: np.abs(x) - 0.999),
    ("wrapped_angle", lambda a: math.atan2(math.sin(a), math.cos(a)), lambda x: x),
])
def test_unary_functions_are_the_c_librarys_bits(name, reference, domain):
    x = domain(_sample(np.random.default_rng(1)))
    got = getattr(fpmath, name)(x)
    expected = np.array([reference(v) for v in x])
    assert got.dtype == np.float64 and got.shape == x.shape
    assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))


@pytest.mark.parametrize(("name", "reference", "second"), [
    ("arctan2", math.atan2, lambda rng, n: rng.uniform(-30, 30, n)),
    ("power", math.pow, lambda rng, n: rng.choice([3.0, 1.7, -0.5, 0.0, 12.0], n)),
])
def test_binary_functions_are_the_c_librarys_bits(name, reference, second):
    rng = np.random.default_rng(2)
    x = np.abs(_sample(rng)) if name == "power" else _sample(rng)
    y = second(rng, x.size)
    got = getattr(fpmath, name)(x, y)
    expected = np.array([reference(a, b) for a, b in zip(x, y)])
    assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))


def test_outside_the_domain_gives_numpys_values_not_an_exception():
    with np.errstate(all="ignore"):
        assert np.array_equal(fpmath.log(np.array([0.0, -1.0])), np.log(np.array([0.0, -1.0])), equal_nan=True)
        assert np.array_equal(fpmath.log1p(np.array([-1.0, -2.0])), np.log1p(np.array([-1.0, -2.0])), equal_nan=True)
        assert np.isnan(fpmath.power(np.array([-2.0]), np.array([0.5])))[0]
        assert fpmath.exp(np.array([1000.0]))[0] == math.inf
    assert fpmath.power(np.array([-2.0]), np.array([3.0]))[0] == -8.0


def _cpu_dependent_calls(path: Path, root: Path = BASELINES.parent) -> list[str]:
    """``np.<f>(...)`` calls of a CPU-dependent f, and ``a ** b`` with a non-constant side and an
    exponent other than 2 (numpy's only exact fast path) in one module."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in {"np", "numpy"}
                and node.attr in CPU_DEPENDENT):
            found.append(f"{path.relative_to(root)}:{node.lineno}: np.{node.attr}")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            constants = isinstance(node.left, ast.Constant) and isinstance(node.right, ast.Constant)
            squared = isinstance(node.right, ast.Constant) and node.right.value == 2
            if not constants and not squared:
                found.append(f"{path.relative_to(root)}:{node.lineno}: ** {ast.unparse(node.right)}")
    return found


def test_the_baselines_call_no_cpu_dependent_numpy_function():
    modules = [p for p in sorted(BASELINES.rglob("*.py")) if p.name != "fpmath.py"]
    assert len(modules) > 30
    found = [hit for path in modules for hit in _cpu_dependent_calls(path)]
    assert found == [], "use baselines.fpmath (same bits on every CPU) instead of:\n" + "\n".join(found)


def test_the_scan_finds_what_it_forbids(tmp_path):
    module = tmp_path / "sample.py"
    module.write_text("import numpy as np\ny = np.exp(x) + np.angle(z)\nw = v ** 3\nok = v ** 2 + 2 ** 31\n")
    hits = _cpu_dependent_calls(module, tmp_path)
    assert sorted(h.split(": ", 1)[1] for h in hits) == ["** 3", "np.angle", "np.exp"]
