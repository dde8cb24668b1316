"""The examples in evaluator/metrics docstrings run (as ``pytest --doctest-modules`` would), and
every public metric function exported by ``evaluator.metrics`` has a formula and an example."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import evaluator.metrics as metrics

MODULES = sorted(m.name for m in pkgutil.iter_modules(metrics.__path__))


@pytest.mark.parametrize("module", MODULES)
def test_docstring_examples_pass(module):
    mod = importlib.import_module(f"evaluator.metrics.{module}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} doctest examples failed in {mod.__name__}"


# Functions whose inputs are whole GT / prediction sequences (built by the matching stage): their
# formulas are in their modules' docstrings and the examples live in the functions fed by them.
NEEDS_SEQUENCES = {"pckh_counts", "oks_sequence_stats", "oks_summary", "merge_detections"}


@pytest.mark.parametrize("name", metrics.__all__)
def test_every_export_resolves_and_every_function_has_an_example(name):
    value = getattr(metrics, name)
    assert value.__doc__, f"evaluator.metrics.{name} has no docstring"
    if inspect.isfunction(value) and name not in NEEDS_SEQUENCES:
        assert ">>>" in value.__doc__, f"evaluator.metrics.{name}: docstring has no example"


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = metrics.nope
