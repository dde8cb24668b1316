"""``convert`` both ways writes files that read back valid, with identical metrics (issue 16.2).

Over every poseval conformance case (GT and predictions, each direction and the round trip) and
over generated PoseTrack 2017 files with the features real files mix: empty point lists, persons
without joints, joints or persons without scores, person scores, ignore regions, ``is_visible``
present or absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evaluator.cli import cli
from evaluator.evaluate import evaluate
from evaluator.formats import load_collection

CASES = sorted(p for p in (Path(__file__).parent / "data" / "poseval").iterdir() if p.is_dir())
FIELDS = ("image_ids", "is_labeled", "person_frame", "track_ids", "keypoints", "joint_scores", "person_scores",
          "head_boxes", "boxes")


def convert(source: Path, out: Path, target: str, role: str) -> Path:
    result = CliRunner().invoke(cli, ["convert", str(source), str(out), "--to", target, "--role", role])
    assert result.exit_code == 0, result.output
    return out


def validate(path: Path, role: str, gt: Path | None = None) -> None:
    args = ["validate", str(path), "--role", role] + (["--gt", str(gt)] if gt else [])
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output


def metrics(gt: Path, pred: Path, protocol: str) -> dict:
    g, report_g = load_collection(gt, "gt")
    p, report_p = load_collection(pred, "pred")
    assert report_g.ok and report_p.ok, report_g.problems + report_p.problems
    return evaluate(g, p, protocol=protocol, bootstrap=0, extended=protocol == "posetrack")


def same_sequences(a: Path, b: Path, role: str) -> None:
    ca, cb = load_collection(a, role)[0], load_collection(b, role)[0]
    assert sorted(ca) == sorted(cb)
    for name in ca:
        for field in FIELDS:
            if role == "gt" and field in ("joint_scores", "person_scores"):
                continue  # GT scores are not read by the 2018 reader, nor used by any metric
            np.testing.assert_array_equal(getattr(ca[name], field), getattr(cb[name], field), err_msg=f"{name}.{field}")
        assert ca[name].file_names == cb[name].file_names
        # Visibility as the protocols read it: 0 = not annotated; occluded only in files with flags.
        a, b = ca[name], cb[name]
        np.testing.assert_array_equal(a.visibility == 0, b.visibility == 0, err_msg=f"{name}.visibility")
        if uniform_flags(a):
            continue  # not representable in the other format (docs/formats.md, "Conversion")
        assert a.has_occlusion_flags == b.has_occlusion_flags
        if a.has_occlusion_flags:
            np.testing.assert_array_equal(a.visibility == 1, b.visibility == 1, err_msg=f"{name}.occluded")
        for ra, rb in zip(ca[name].ignore_regions, cb[name].ignore_regions):
            assert len(ra) == len(rb) and all(np.array_equal(x, y) for x, y in zip(ra, rb))


def uniform_flags(seq) -> bool:
    """Occlusion flags that are all one value: PoseTrack 2017 GT whose every point is hidden, or
    2018 GT whose every point is v = 2, which the other format's rule reads as "no flags"."""
    present = ~np.isnan(seq.keypoints[:, :, 0])
    values = set(np.unique(seq.visibility[present]).tolist()) - {0}
    return seq.has_occlusion_flags and len(values) < 2


def without_occlusion(result: dict) -> dict:
    return {k: v for k, v in result.items() if "occlusion" not in k}


def other(fmt: str) -> str:
    return "posetrack18" if fmt == "posetrack17" else "posetrack17"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_conformance_case_converts_both_ways_with_identical_metrics(tmp_path, case):
    fmt = next(iter(load_collection(case / "gt", "gt")[0].values())).format
    for role, folder in (("gt", case / "gt"), ("pred", case / "pred")):
        there = convert(folder, tmp_path / f"{role}-1", other(fmt), role)
        back = convert(there, tmp_path / f"{role}-2", fmt, role)
        for path in (there, back):
            validate(path, role)
            if role == "pred":
                validate(path, role, gt=case / "gt")
        same_sequences(folder, back, role)
    for protocol in ("posetrack", "poseval"):
        reference = metrics(case / "gt", case / "pred", protocol)
        assert metrics(tmp_path / "gt-1", tmp_path / "pred-1", protocol) == reference  # the other format
        assert metrics(case / "gt", tmp_path / "pred-2", protocol) == reference  # there and back


# --- generated PoseTrack 2017 files ---------------------------------------------------------

coordinate = st.floats(0, 1000, allow_nan=False).map(lambda v: round(v, 2))
score = st.floats(0, 1, allow_nan=False).map(lambda v: round(v, 3))


@st.composite
def point(draw, joint, visibility_flags):
    p = {"id": [joint], "x": [draw(coordinate)], "y": [draw(coordinate)]}
    if draw(st.sampled_from(["score", "score", "none"])) == "score":
        p["score"] = [draw(score)]
    if visibility_flags:
        p["is_visible"] = [draw(st.sampled_from([0, 1]))]
    return p


@st.composite
def rect(draw, track_id, is_gt, visibility_flags):
    joints = draw(st.lists(st.integers(0, 14), unique=True, max_size=15))
    kind = draw(st.sampled_from(["points", "points", "empty", "no annopoints"]))
    r = {"track_id": [track_id]}
    x1, y1 = draw(coordinate), draw(coordinate)
    r.update(x1=[x1], y1=[y1], x2=[x1 + 30], y2=[y1 + 40])
    if kind == "points":
        r["annopoints"] = [{"point": [draw(point(j, visibility_flags)) for j in joints]}]
    elif kind == "empty":
        r["annopoints"] = [{"point": []}]
    if not is_gt and draw(st.booleans()):
        r["score"] = [draw(score)]
    return r


@st.composite
def sequence17(draw, is_gt):
    frames = draw(st.integers(1, 4))
    visibility_flags = draw(st.booleans())
    annolist = []
    for f in range(frames):
        people = draw(st.integers(0, 3))
        frame = {"image": [{"name": f"images/val/000007_mpii_test/{f:06d}.jpg"}], "imgnum": [f + 1],
                 "annorect": [draw(rect(t, is_gt, visibility_flags)) for t in range(people)]}
        if draw(st.booleans()):
            frame["is_labeled"] = [int(draw(st.booleans()))]
        if draw(st.integers(0, 3)) == 0:
            frame["ignore_regions"] = [{"point": [{"x": [x], "y": [y]} for x, y in ((0, 0), (500, 0), (500, 300), (0, 300))]}]
        annolist.append(frame)
    return {"annolist": annolist}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gt=sequence17(True), pred=sequence17(False))
def test_generated_2017_files_convert_both_ways_with_identical_metrics(tmp_path_factory, gt, pred):
    tmp = tmp_path_factory.mktemp("gen")
    for role, doc in (("gt", gt), ("pred", pred)):
        (tmp / role).mkdir()
        (tmp / role / "000007_mpii_test.json").write_text(json.dumps(doc))
    g, report = load_collection(tmp / "gt", "gt")
    p, report_p = load_collection(tmp / "pred", "pred")
    if not (report.ok and report_p.ok):
        return  # a generated GT the reader refuses (e.g. a head box missing) is not a conversion case
    for role in ("gt", "pred"):
        there = convert(tmp / role, tmp / f"{role}-1", "posetrack18", role)
        back = convert(there, tmp / f"{role}-2", "posetrack17", role)
        for path in (there, back):
            validate(path, role)
        same_sequences(tmp / role, back, role)
    for protocol in ("posetrack", "poseval"):
        if protocol == "poseval" and g["000007_mpii_test"].num_frames != p["000007_mpii_test"].num_frames:
            continue
        reference = metrics(tmp / "gt", tmp / "pred", protocol)
        for step in ("1", "2"):
            got = metrics(tmp / f"gt-{step}", tmp / f"pred-{step}", protocol)
            if uniform_flags(g["000007_mpii_test"]):
                got, reference = without_occlusion(got), without_occlusion(reference)
            assert got == reference


def test_a_partly_scored_2017_person_converts_with_null_scores(tmp_path):
    # The case: a scored person beside one with "annopoints": [{"point": []}], and a
    # person whose points are partly scored.
    def point(j, s=None):
        return {"id": [j], "x": [100.0 + j], "y": [200.0 + j], **({"score": [s]} if s is not None else {})}
    doc = {"annolist": [{"image": [{"name": "images/val/000009_mpii_test/000000.jpg"}], "annorect": [
        {"track_id": [0], "annopoints": [{"point": [point(j, 0.5) for j in range(15)]}]},
        {"track_id": [1], "annopoints": [{"point": []}]},
        {"track_id": [2], "annopoints": [{"point": [point(0, 0.25), point(1)]}]},
    ]}]}
    (tmp_path / "p17").mkdir()
    (tmp_path / "p17" / "000009_mpii_test.json").write_text(json.dumps(doc))
    out = convert(tmp_path / "p17", tmp_path / "p18", "posetrack18", "pred")
    written = json.loads((out / "000009_mpii_test.json").read_text())["annotations"]
    assert written[1]["scores"] == [] and written[2]["scores"].count(None) == 1
    validate(out, "pred")
    same_sequences(tmp_path / "p17", convert(out, tmp_path / "back", "posetrack17", "pred"), "pred")
