"""Files shaped like what real tools write (tests/data/mmpose_posetrack18: mmpose's PoseTrack18
test layout, written here with own numbers): read, validated, converted and evaluated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from evaluator.cli import cli

MMPOSE = Path(__file__).parent / "data" / "mmpose_posetrack18" / "val"
DECLARED = {"003418_mpii_test": 149, "009473_mpii_test": 101, "012834_mpii_test": 140}


def nframes_warnings(output: str) -> dict[str, str]:
    lines = [line for line in output.splitlines() if "nframes says" in line]
    return {name: line for name in DECLARED for line in lines if f"{name}.json" in line}


def assert_warned_with_both_counts(output: str) -> None:
    found = nframes_warnings(output)
    assert set(found) == set(DECLARED), output
    for name, line in found.items():
        assert line.startswith("warning: ") and "1 frame(s) listed" in line and f"nframes says {DECLARED[name]}" in line


def test_the_data_has_the_real_files_disagreement():
    for name, count in DECLARED.items():
        doc = json.loads((MMPOSE / f"{name}.json").read_text())
        assert len(doc["images"]) == 1 and doc["images"][0]["nframes"] == count


@pytest.mark.parametrize("protocol", ["posetrack", "poseval"])
def test_mmpose_files_evaluate_with_a_warning(tmp_path, protocol):
    out = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["evaluate", str(MMPOSE), str(MMPOSE), "--protocol", protocol, "--basic",
                                      "--output-json", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert_warned_with_both_counts(result.output)
    ap = json.loads(out.read_text())["pose_estimation"]["ap"]
    assert set(ap.values()) == {100.0}  # GT as prediction (what mmpose's own test expects; poseval agrees)


@pytest.mark.parametrize("role", ["gt", "pred"])
def test_mmpose_files_validate_with_a_warning(role):
    result = CliRunner().invoke(cli, ["validate", str(MMPOSE), "--role", role])
    assert result.exit_code == 0, result.output
    assert_warned_with_both_counts(result.output)
    assert "valid: 3 sequence(s), 3 frame(s), 6 person(s)" in result.output


def test_mmpose_files_validate_against_themselves_as_gt():
    result = CliRunner().invoke(cli, ["validate", str(MMPOSE), "--gt", str(MMPOSE), "--protocol", "poseval"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("target", ["posetrack17", "posetrack18"])
def test_mmpose_files_convert_and_the_result_evaluates_alike(tmp_path, target):
    result = CliRunner().invoke(cli, ["convert", str(MMPOSE), str(tmp_path / "c"), "--to", target, "--role", "gt"])
    assert result.exit_code == 0, result.output
    assert_warned_with_both_counts(result.output)
    for protocol in ("posetrack", "poseval"):
        runs = []
        for gt in (MMPOSE, tmp_path / "c"):
            out = tmp_path / f"{protocol}-{gt.name}.json"
            r = CliRunner().invoke(cli, ["evaluate", str(gt), str(tmp_path / "c"), "--protocol", protocol,
                                         "--basic", "--output-json", str(out), "-q"])
            assert r.exit_code == 0, r.output
            doc = json.loads(out.read_text())
            runs.append((doc["pose_estimation"], doc["pose_tracking"]))
        assert runs[0] == runs[1]


def test_merged_mmpose_style_file_splits_into_its_sequences(tmp_path):
    # mmpose also ships the three sequences merged into one file (test_posetrack18_val.json).
    docs = [json.loads((MMPOSE / f"{name}.json").read_text()) for name in sorted(DECLARED)]
    merged = {"categories": docs[0]["categories"], "images": [i for d in docs for i in d["images"]],
              "annotations": [a for d in docs for a in d["annotations"]]}
    path = tmp_path / "test_posetrack18_val.json"
    path.write_text(json.dumps(merged))
    out = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["evaluate", str(path), str(MMPOSE), "--basic", "--output-json", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["num_sequences"] == 3
    assert "nframes says 149" in result.output
