"""Fuzzing: the evaluator's readers (hypothesis) never raise on arbitrary JSON, bytes or
mutations of a valid document -- they return a sequence or report an error naming the file --
and the API (schemathesis, against the app's own /openapi.json) never answers 5xx nor anything its
document does not declare (status, content type, body schema)."""

from __future__ import annotations

import copy
import json

import pytest
from conftest import data_path
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evaluator.errors import Report
from evaluator.formats import load_collection, read_sequence_document

FILE = "fuzz/000100_mpii_test.json"

json_scalars = st.none() | st.booleans() | st.integers(-2**70, 2**70) | \
    st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20)
json_values = st.recursive(json_scalars, lambda children: st.lists(children, max_size=5) |
                           st.dictionaries(st.text(max_size=12), children, max_size=5), max_leaves=30)
# Documents that look like PoseTrack: the right top-level keys with arbitrary contents.
posetrack_like = st.fixed_dictionaries(
    {"images": st.lists(st.dictionaries(st.sampled_from(["id", "file_name", "frame_id", "vid_id", "nframes",
                                                         "is_labeled", "ignore_regions_x", "ignore_regions_y"]),
                                        json_values, max_size=8), max_size=4),
     "annotations": st.lists(st.dictionaries(st.sampled_from(["image_id", "track_id", "keypoints", "scores", "score",
                                                              "bbox_head", "bbox", "id"]),
                                             json_values | st.lists(st.floats(), min_size=51, max_size=51),
                                             max_size=8), max_size=4)},
    optional={"categories": json_values})
posetrack17_like = st.fixed_dictionaries({"annolist": st.lists(json_values, max_size=4)})


def read(doc, role: str):
    report = Report()
    seq = read_sequence_document(doc, FILE, "000100_mpii_test", report, role=role)
    if seq is None:
        assert report.errors, "a rejected document must come with an error"
    for problem in report.errors:
        assert problem.file.startswith(FILE)
        assert problem.expected
    return seq, report


@pytest.mark.parametrize("role", ["gt", "pred"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=json_values | posetrack_like | posetrack17_like)
def test_reader_reports_instead_of_raising_on_arbitrary_json(doc, role):
    read(doc, role)


@pytest.fixture(scope="module")
def valid_doc():
    return json.loads((data_path("poseval", "basic", "pred") / "000100_mpii_test.json").read_text())


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node[:3]):  # the first elements stand for the rest
            yield from _paths(value, (*prefix, index))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_reader_reports_instead_of_raising_on_one_mutated_field(valid_doc, data):
    paths = [p for p in _paths(valid_doc) if p]
    path = data.draw(st.sampled_from(paths))
    doc = copy.deepcopy(valid_doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if data.draw(st.booleans()):
        node[path[-1]] = data.draw(json_values)
    else:
        del node[path[-1]]
    read(doc, "pred")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=300) | st.text(max_size=200).map(str.encode))
def test_loading_arbitrary_bytes_reports_the_file(tmp_path, blob):
    path = tmp_path / "000100_mpii_test.json"
    path.write_bytes(blob)
    collection, report = load_collection(path, role="pred")
    if not collection:
        assert report.errors and all(str(path) in p.file for p in report.errors)


@pytest.mark.parametrize(("key", "value"), [("image_id", [1]), ("image_id", {"id": 1}), ("track_id", [1, 2])])
def test_container_id_is_reported_not_raised(valid_doc, key, value):
    doc = copy.deepcopy(valid_doc)
    doc["annotations"][0][key] = value
    report = Report()
    read_sequence_document(doc, FILE, "000100_mpii_test", report, role="pred")
    assert any(key in p.path for p in report.errors)


def test_valid_document_reads_without_errors(valid_doc):
    seq, report = read(valid_doc, "pred")
    assert seq is not None and report.errors == []


# --- schemathesis ---------------------------------------------------------------------------------

import schemathesis  # noqa: E402 - the schemathesis part of the file


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    from server_helpers import embedded_env

    gt = data_path("poseval", "basic", "gt")
    with embedded_env(tmp_path_factory.mktemp("schemathesis"), [("s", "pose-tracking", "test", gt, "posetrack"),
                                                               ("s", "pose-tracking", "val", gt, "posetrack")],
                      start_worker=False) as env:
        yield env


@pytest.fixture(scope="module")
def api_schema(api):
    return schemathesis.openapi.from_asgi("/openapi.json", api.client.app)


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_api_operation_answers_5xx_or_off_its_declared_responses(case, api):
    """No 5xx, and every answer is one the operation declares: its status, its content type and a
    body that validates against the declared schema (the response models of server/api/schemas.py)."""
    from schemathesis.checks import (
        content_type_conformance,
        not_a_server_error,
        response_schema_conformance,
        status_code_conformance,
    )

    # As an admin: every handler is reached past authentication.
    response = case.call(headers={"Authorization": f"Bearer {api.admin_token}"})
    case.validate_response(response, checks=(not_a_server_error, status_code_conformance, content_type_conformance,
                                             response_schema_conformance))
