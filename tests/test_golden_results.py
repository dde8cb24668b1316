"""The evaluator version cannot lie: its complete output on fixed inputs is recorded per version
(tests/golden/evaluator_results.json), and changing the output without a version bump fails."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

import evaluator

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT / "tests" / "golden"))
import golden_results  # noqa: E402

CHEAP_CASE = "poseval/handcrafted_tiny"


def _bump_module():
    loader = importlib.machinery.SourceFileLoader("bump_evaluator", str(REPO_ROOT / "scripts" / "bump-evaluator"))
    spec = importlib.util.spec_from_loader("bump_evaluator", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def test_golden_file_matches_the_evaluator_and_its_version():
    problems = golden_results.check(golden_results.GOLDEN_FILE, evaluator.__version__)
    assert problems == [], "\n".join(problems)


def test_golden_file_covers_every_conformance_case_both_protocols_and_the_bootstrap():
    import orjson

    golden = orjson.loads(golden_results.GOLDEN_FILE.read_bytes())
    assert golden["evaluator_version"] == evaluator.__version__
    names = {p.name for p in (REPO_ROOT / "tests" / "data" / "poseval").iterdir() if (p / "gt").is_dir()}
    assert {f"poseval/{n}" for n in names} <= set(golden["cases"])
    for name in ("poseval/basic", "synth/tiny-val"):
        for protocol in ("posetrack", "poseval"):
            results = golden["cases"][name]["results"][protocol]
            assert results["ci95"] and results["per_sequence"] and results["pose_tracking"]["mota"]
    assert golden["cases"]["coco/example"]["results"]["stats"]["AP"] > 0


def test_the_version_has_one_source():
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "evaluator.__version__"}
    assert tuple(int(p) for p in evaluator.__version__.split(".")) >= (0, 2, 0)


# A scratch metric change: VOC AP 1 % lower, patched wherever a module holds the function.
SCRATCH = textwrap.dedent("""
    import importlib, pkgutil, sys
    sys.path[:0] = [{repo!r}, {golden!r}]
    import evaluator
    for info in pkgutil.walk_packages(evaluator.__path__, "evaluator."):
        if not info.name.startswith(("evaluator.cli", "evaluator.commands", "evaluator.lazycli")):
            importlib.import_module(info.name)
    from evaluator.metrics import average_precision
    original = average_precision.voc_ap
    def scratch(recall, precision):
        return original(recall, precision) * 0.99
    for module in list(sys.modules.values()):
        if getattr(module, "__name__", "").startswith("evaluator"):
            for key, value in list(vars(module).items()):
                if value is original:
                    setattr(module, key, scratch)
""")


def _run(code: str) -> subprocess.CompletedProcess:
    prelude = SCRATCH.format(repo=str(REPO_ROOT), golden=str(REPO_ROOT / "tests" / "golden"))
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


def test_guard_fails_on_a_scratch_metric_change_without_a_bump_and_names_the_command():
    done = _run(f"""
        import golden_results
        problems = golden_results.check(golden_results.GOLDEN_FILE, evaluator.__version__, [{CHEAP_CASE!r}])
        print("\\n".join(problems))
        sys.exit(1 if problems else 0)
    """)
    assert done.returncode == 1, done.stdout + done.stderr
    assert f"still {evaluator.__version__}" in done.stdout
    assert 'scripts/bump-evaluator {patch|minor|major} "what changed"' in done.stdout
    assert "pose_estimation/ap" in done.stdout  # the difference is shown where it is


def test_guard_passes_after_the_bump_command(tmp_path):
    root = tmp_path / "repo"
    (root / "evaluator").mkdir(parents=True)
    shutil.copyfile(REPO_ROOT / "evaluator" / "__init__.py", root / "evaluator" / "__init__.py")
    (root / "tests" / "golden").mkdir(parents=True)
    shutil.copyfile(golden_results.GOLDEN_FILE, root / "tests" / "golden" / golden_results.GOLDEN_FILE.name)
    bump = REPO_ROOT / "scripts" / "bump-evaluator"
    done = _run(f"""
        import runpy
        sys.argv = [{str(bump)!r}, "minor", "VOC AP scaled (scratch change)", "--root", {str(root)!r},
                    "--cases", {CHEAP_CASE!r}]
        try:
            runpy.run_path({str(bump)!r}, run_name="__main__")
        except SystemExit as exit:
            assert not exit.code, exit.code
        import golden_results
        import re
        new = re.search(r'__version__ = "(.*)"', open({str(root / "evaluator" / "__init__.py")!r}).read()).group(1)
        problems = golden_results.check(golden_results.Path({str(root)!r}) / "tests/golden/evaluator_results.json",
                                        new, [{CHEAP_CASE!r}])
        print("\\n".join(problems) or "passes at " + new)
        sys.exit(1 if problems else 0)
    """)
    assert done.returncode == 0, done.stdout + done.stderr
    major, minor, _ = (int(p) for p in evaluator.__version__.split("."))
    assert f"passes at {major}.{minor + 1}.0" in done.stdout
    assert f'__version__ = "{major}.{minor + 1}.0"' in (root / "evaluator" / "__init__.py").read_text()
    changelog = (root / "CHANGELOG.md").read_text()
    assert changelog.startswith("# Changelog") and "## [Unreleased]" in changelog
    assert f"- {major}.{minor + 1}.0 (minor, " in changelog and "VOC AP scaled (scratch change)" in changelog
    # The unchanged evaluator no longer matches the bumped record: the record holds the scratch output.
    problems = golden_results.check(root / "tests" / "golden" / "evaluator_results.json", f"{major}.{minor + 1}.0",
                                    [CHEAP_CASE])
    assert problems and "pose_estimation/ap" in "\n".join(problems)


def test_a_version_edited_by_hand_without_recording_fails():
    problems = golden_results.check(golden_results.GOLDEN_FILE, "99.0.0", [CHEAP_CASE])
    assert problems and "keyed by evaluator" in problems[0] and golden_results.RECORD_COMMAND in problems[0]


def test_changed_inputs_are_told_apart_from_an_evaluator_change(tmp_path):
    import orjson

    golden = orjson.loads(golden_results.GOLDEN_FILE.read_bytes())
    golden["cases"][CHEAP_CASE]["inputs_sha256"] = "0" * 64
    path = tmp_path / "golden.json"
    path.write_bytes(orjson.dumps(golden))
    problems = golden_results.check(path, evaluator.__version__, [CHEAP_CASE])
    assert len(problems) == 1 and "input files changed" in problems[0]


@pytest.mark.parametrize("before", ["", "# Changelog\n\nintro\n\n## [0.1.0] - 2026-12-01\n\n- first\n",
                                    "# Changelog\n\n## [Unreleased]\n\n### Added\n\n- a thing\n\n## [0.1.0]\n\n- x\n"])
def test_changelog_line_goes_into_the_unreleased_evaluator_list(before):
    bump = _bump_module()
    once = bump.changelog_with(before, "- 0.2.0 (minor, 2026-12-19): one")
    twice = bump.changelog_with(once, "- 0.2.1 (patch, 2026-12-19): two")
    unreleased = twice.split("## [Unreleased]")[1].split("\n## ")[0]
    assert "### Evaluator\n\n- 0.2.0 (minor, 2026-12-19): one\n- 0.2.1 (patch, 2026-12-19): two" in unreleased
    assert twice.count("## [Unreleased]") == 1
    for kept in ("- first", "- a thing", "- x"):
        assert (kept in before) == (kept in twice)
    if not before:
        assert twice.startswith("# Changelog") and "keepachangelog.com" in twice


def test_bump_parts():
    bump = _bump_module()
    assert [bump.bumped((1, 4, 2), part) for part in ("patch", "minor", "major")] == ["1.4.3", "1.5.0", "2.0.0"]
