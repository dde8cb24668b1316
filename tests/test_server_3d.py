"""The body-3d and hand-3d tasks on the server: GT loading, upload validation (422 naming file and
field, nothing queued), evaluation by the evaluator's ``evaluate_body3d`` / ``evaluate_hand3d``
(embedded worker here; the Celery worker in ``test_celery_*`` below), stored result rows,
leaderboards that rank errors ascending, the board and submission pages, rescoring and withheld GT.
"""

from __future__ import annotations

import csv
import io
import re
import time
import zipfile

import orjson
import pytest
from server_helpers import (
    api_server,
    baseline_3d,
    celery_worker,
    embedded_env,
    evaluation_shape,
    fresh_postgres_database,
    fresh_redis_db,
    normalised,
    run_cli,
    server_env,
    shifted_3d,
    submit,
    synth3d_split,
    wait_status,
    zip_folder,
)
from sqlalchemy import func, select

from evaluator.pose3d.evaluate import evaluate_body3d, evaluate_hand3d
from evaluator.pose3d.skeletons import HAND_KEYPOINT_NAMES, SKELETONS
from server.models import Evaluation, OutboxMessage, ResultRow, Submission
from server.services import evaluation

CHALLENGE = "synth3d"
TASKS = ("body-3d", "hand-3d")
EVALUATE = {"body-3d": evaluate_body3d, "hand-3d": evaluate_hand3d}
SEEDS = {("body-3d", "test"): 1, ("body-3d", "val"): 2, ("hand-3d", "test"): 0, ("hand-3d", "val"): 1}


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Small synthetic val and test splits of both tasks; the baselines' test predictions and a
    copy of them 50 mm worse."""
    root = tmp_path_factory.mktemp("data3d")
    out = {}
    for (task, split), seed in SEEDS.items():
        out[(task, split)] = synth3d_split(task, root / task / split, seed=seed)
    for task in TASKS:
        pred = baseline_3d(task, out[(task, "test")] / "evidence", root / task / "pred")
        out[(task, "pred")] = pred
        out[(task, "worse")] = shifted_3d(task, pred, root / task / "worse", 50.0)
    return out


@pytest.fixture(scope="module")
def env(tmp_path_factory, data):
    gts = [(CHALLENGE, task, split, data[(task, split)] / "gt", "posetrack") for task in TASKS for split in ("val", "test")]
    with embedded_env(tmp_path_factory.mktemp("embedded3d"), gts) as environment:
        yield environment


def counts(env) -> tuple[int, int, int]:
    with env.db.read_session() as session:
        return tuple(session.scalar(select(func.count()).select_from(model))
                     for model in (Submission, Evaluation, OutboxMessage))


def result_rows(env, submission_id: int) -> dict[tuple[str, str], float | None]:
    with env.db.read_session() as session:
        current = session.scalar(select(Submission.current_evaluation_id).where(Submission.id == submission_id))
        rows = session.execute(select(ResultRow.metric, ResultRow.joint, ResultRow.value)
                               .where(ResultRow.evaluation_id == current)).all()
    return {(m, j): v for m, j, v in rows}


def submitted(env, task: str, folder, token=None, **form) -> dict:
    response = submit(env.client, "", token or env.user_token, CHALLENGE, task, "test", zip_folder(folder), **form)
    assert response.status_code == 202, response.text
    body = wait_status(env.client, "", response.json()["id"], token=env.admin_token)
    assert (body["status"], body["error"]) == ("finished", None)
    return body


# --- evaluation ---------------------------------------------------------------------------------

@pytest.mark.parametrize("task", TASKS)
def test_result_equals_the_evaluator_on_the_same_files(env, data, task):
    body = submitted(env, task, data[(task, "pred")], method_name=f"{task} baseline")
    expected = normalised(EVALUATE[task](data[(task, "test")] / "gt", data[(task, "pred")], per_sequence=True))
    assert body["results"] == expected
    assert body["results"]["task"] == task and body["results"]["per_sequence"]


def test_body_result_rows_are_the_evaluator_numbers_per_joint(env, data):
    body = submitted(env, "body-3d", data[("body-3d", "pred")])
    results, rows = body["results"], result_rows(env, body["id"])
    joints = SKELETONS[results["skeleton"]].joint_names
    for metric in ("mpjpe", "mpjpe_root_aligned", "pa_mpjpe", "pck3d_150", "auc3d_0_150"):
        for joint in (*joints, "total"):
            assert rows[(metric, joint)] == results[metric][joint]
    assert rows[("num_poses", "total")] == results["num_poses"] > 0
    assert not any(metric.startswith("per_sequence") or "." in metric for metric, _ in rows)  # per-joint, not dotted
    assert len(rows) == len(evaluation.flatten_results(results, "body-3d"))


def test_hand_result_rows_are_the_evaluator_numbers_per_protocol_and_keypoint(env, data):
    body = submitted(env, "hand-3d", data[("hand-3d", "pred")])
    results, rows = body["results"], result_rows(env, body["id"])
    for metric in ("epe2d_mean", "epe2d_median", "epe3d_mean", "epe3d_median", "auc2d_0_30", "auc3d_20_50"):
        for protocol in ("absolute", "root_relative"):
            for joint in (*HAND_KEYPOINT_NAMES, "total"):
                assert rows[(f"{metric}.{protocol}", joint)] == results[metric][protocol][joint]
    assert rows[("num_hands", "total")] == results["num_hands"] > 0
    assert rows[("epe3d_mean.root_relative", "wrist")] == 0.0  # the root: zero by construction


def test_3d_tasks_never_use_a_chord(data, tmp_path):
    from server_helpers import make_settings

    from server.services.evaluation import Plan, chunks_of

    settings = make_settings(tmp_path, chord_min_sequences=1, chord_chunk_sequences=1)
    for task in TASKS:
        plan = Plan(1, 1, "d", data[(task, "test")] / "gt", data[(task, "pred")], "posetrack", task, 3)
        assert chunks_of(plan, settings) is None


def test_extra_prediction_sequences_are_warnings_naming_the_member_only(env, data, tmp_path):
    import shutil

    folder = tmp_path / "extra"
    shutil.copytree(data[("hand-3d", "pred")], folder)
    shutil.copyfile(folder / "hands_0000.json", folder / "not_in_gt.json")
    body = submitted(env, "hand-3d", folder)
    assert body["results"]["warnings"] == [
        "warning: not_in_gt.json: found a sequence that is not in the GT; expected GT sequence names (ignored)"]
    assert str(env.settings.data_dir) not in orjson.dumps(body["results"]).decode()


# --- validation ---------------------------------------------------------------------------------

def zip_members(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        for name, blob in members.items():
            bundle.writestr(name, blob)
    return buffer.getvalue()


def members_of(folder) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(folder.glob("*.json"))}


def rejected(env, task: str, payload: bytes, filename: str = "pred.zip") -> list[dict]:
    before = counts(env)
    quota = env.client.get(f"/api/v1/challenges/{CHALLENGE}/tasks/{task}/splits/test/quota",
                           headers=auth(env.other_token)).json()
    response = submit(env.client, "", env.other_token, CHALLENGE, task, "test", payload, filename)
    assert response.status_code == 422, response.text
    assert counts(env) == before  # nothing stored, nothing queued
    assert env.client.get(f"/api/v1/challenges/{CHALLENGE}/tasks/{task}/splits/test/quota",
                          headers=auth(env.other_token)).json() == quota
    errors = response.json()["errors"]
    assert errors and all(set(e) == {"file", "path", "found", "expected"} for e in errors)
    assert not any(str(env.settings.data_dir) in e["file"] for e in errors)
    return errors


def test_body_upload_with_bad_fields_gets_every_problem_by_file_and_path(env, data):
    members = members_of(data[("body-3d", "pred")])
    names = sorted(members)
    doc = orjson.loads(members[names[0]])
    doc["frames"][0]["people"][0]["joints_3d"] = doc["frames"][0]["people"][0]["joints_3d"][:5]
    doc["frames"][1]["people"][0]["track_id"] = "one"
    members[names[0]] = orjson.dumps(doc)
    other = orjson.loads(members[names[1]])
    other["skeleton"] = "coco"
    members[names[1]] = orjson.dumps(other)
    errors = rejected(env, "body-3d", zip_members(members))
    by_where = {(e["file"], e["path"]): e for e in errors}
    first = by_where[(names[0], "frames[0].people[0].joints_3d")]
    assert first["found"] == "shape (5, 3)" and first["expected"] == "a list of 17 lists of 3 finite numbers"
    assert by_where[(names[0], "frames[1].people[0].track_id")]["expected"] == "an integer"
    assert by_where[(names[1], "skeleton")]["found"] == "'coco'"


def test_body_upload_missing_a_sequence_and_a_person_names_both(env, data):
    members = members_of(data[("body-3d", "pred")])
    names = sorted(members)
    del members[names[2]]
    doc = orjson.loads(members[names[0]])
    frame_id = doc["frames"][3]["frame_id"]
    doc["frames"][3]["people"] = []
    members[names[0]] = orjson.dumps(doc)
    errors = rejected(env, "body-3d", zip_members(members))
    assert {"file": names[2], "path": "", "found": "no prediction file",
            "expected": f"predictions for GT sequence {names[2][:-5]!r}"} in errors
    assert {"file": names[0], "path": "frames", "found": f"no person for frame {frame_id}, track 1",
            "expected": "a prediction for every GT person"} in errors


def test_body_upload_with_the_wrong_skeleton_is_rejected(env, data, tmp_path):
    """Valid posetrack15 files against h36m17 GT: the evaluator's skeleton rule, before queueing."""
    members = {}
    for name, blob in members_of(data[("body-3d", "pred")]).items():
        doc = orjson.loads(blob)
        doc["skeleton"] = "posetrack15"
        for frame in doc["frames"]:
            for person in frame["people"]:
                person["joints_3d"] = person["joints_3d"][:15]
                person.pop("joints_2d", None)
        members[name] = orjson.dumps(doc)
    errors = rejected(env, "body-3d", zip_members(members))
    assert {(e["file"], e["path"], e["found"], e["expected"]) for e in errors} == {
        (name, "skeleton", "'posetrack15'", "'h36m17' as in the GT") for name in members}


def test_hand_upload_without_3d_keypoints_names_each_hand(env, data):
    members = members_of(data[("hand-3d", "pred")])
    name = sorted(members)[0]
    doc = orjson.loads(members[name])
    del doc["frames"][0]["hands"][0]["keypoints_3d"]
    doc["frames"][2]["hands"][0]["side"] = "both"
    members[name] = orjson.dumps(doc)
    errors = rejected(env, "hand-3d", zip_members(members))
    assert {"file": name, "path": "frames[0].hands[0].keypoints_3d", "found": "nothing",
            "expected": "21 x 3 numbers (required here)"} in errors
    assert {"file": name, "path": "frames[2].hands[0].side", "found": "'both'",
            "expected": '"left" or "right"'} in errors


def test_hand_upload_of_invalid_json_and_a_2d_file_are_rejected(env, data):
    errors = rejected(env, "hand-3d", b"{not json", "hands_0000.json")
    # Reported together: the unreadable file and the GT sequences the upload has no file for.
    assert errors[0]["file"] == "hands_0000.json" and "invalid JSON" in errors[0]["found"]
    gt_names = sorted(p.name for p in (data[("hand-3d", "test")] / "gt").glob("*.json"))
    assert sorted(e["file"] for e in errors[1:] if e["found"] == "no prediction file") == \
        [n for n in gt_names if n != "hands_0000.json"]
    posetrack = orjson.dumps({"images": [], "annotations": []})
    errors = rejected(env, "hand-3d", zip_members({"hands_0000.json": posetrack}))
    assert any(e["file"] == "hands_0000.json" and e["path"] == "frames" for e in errors)


def test_single_json_upload_is_the_one_sequence_its_file_name_says(env, data, tmp_path):
    """One .json file is one sequence (its file name): the other GT sequences are then missing."""
    path = sorted(data[("hand-3d", "pred")].glob("*.json"))[0]
    errors = rejected(env, "hand-3d", path.read_bytes(), path.name)
    missing = sorted(e["file"] for e in errors)
    gt_names = sorted(p.name for p in (data[("hand-3d", "test")] / "gt").glob("*.json"))
    assert missing == [n for n in gt_names if n != path.name]
    assert all(e["found"] == "no prediction file" for e in errors)


# --- GT -----------------------------------------------------------------------------------------

def test_loading_a_broken_3d_gt_names_file_and_field_and_changes_nothing(env, data, tmp_path):
    from server.models import GtVersion
    from server.services import catalog
    from server.services.errors import InvalidUpload

    folder = tmp_path / "broken"
    folder.mkdir()
    source = sorted((data[("body-3d", "test")] / "gt").glob("*.json"))[0]
    doc = orjson.loads(source.read_bytes())
    doc["frames"][0]["people"][0]["joints_3d"][2] = [1.0, "x", 3.0]
    (folder / source.name).write_bytes(orjson.dumps(doc))
    with env.db.read_session() as session:
        versions = session.scalar(select(func.count()).select_from(GtVersion))
    with pytest.raises(InvalidUpload) as caught, env.db.session() as session:
        catalog.load_gt(session, env.settings, CHALLENGE, "body-3d", "test", folder)
    assert [(p.file, p.path, p.found) for p in caught.value.errors] == [
        (str(folder / source.name), "frames[0].people[0].joints_3d", "non-numeric or ragged entries")]
    with pytest.raises(InvalidUpload) as caught, env.db.session() as session:
        catalog.load_gt(session, env.settings, CHALLENGE, "hand-3d", "test", data[("body-3d", "test")] / "gt")
    paths = {p.path for p in caught.value.errors}
    assert {"frames[0].hands", "frames[0].camera"} <= paths
    with pytest.raises(InvalidUpload) as caught, env.db.session() as session:
        catalog.load_gt(session, env.settings, CHALLENGE, "body-3d", "test", data[("body-3d", "test")] / "gt",
                        protocol="poseval")
    assert caught.value.errors[0].file == "--protocol"
    with env.db.read_session() as session:
        assert session.scalar(select(func.count()).select_from(GtVersion)) == versions


def test_load_gt_cli_rejects_a_gt_of_people_without_3d_joints(tmp_path, data):
    """The CLI path (exit 2, every problem printed): evidence files lack the joints_3d the GT needs."""
    env = server_env(tmp_path)
    done = run_cli(["load-gt", "--embedded", "--challenge", "c", "--task", "body-3d", "--split", "test",
                    str(data[("body-3d", "test")] / "evidence")], env)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "people[0].joints_3d: found nothing; expected 17 x 3 numbers (required here)" in done.stderr
    ok = run_cli(["load-gt", "--embedded", "--challenge", "c", "--task", "body-3d", "--split", "test",
                  str(data[("body-3d", "test")] / "gt")], env)
    assert ok.returncode == 0, ok.stderr
    assert "c/body-3d/test: GT" in ok.stdout and "(3 sequences" in ok.stdout


@pytest.mark.parametrize("task", TASKS)
def test_test_gt_is_withheld_and_val_gt_is_served(env, data, task):
    base = f"/api/v1/challenges/{CHALLENGE}/tasks/{task}/splits"
    assert env.client.get(f"{base}/test/gt", headers=auth(env.admin_token)).status_code == 403
    response = env.client.get(f"{base}/val/gt")
    assert response.status_code == 200
    with zipfile.ZipFile(io.BytesIO(response.content)) as bundle:
        assert {n: bundle.read(n) for n in bundle.namelist()} == members_of(data[(task, "val")] / "gt")


# --- leaderboards and pages ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def boards(env, data):
    """On each 3D task: team b's worse copy first, then team a's baseline predictions."""
    ids = {}
    for task in TASKS:
        ids[(task, "worse")] = submitted(env, task, data[(task, "worse")], env.other_token, method_name="worse")["id"]
        ids[(task, "baseline")] = submitted(env, task, data[(task, "pred")], method_name="baseline")["id"]
    return ids


def board(env, task, **params):
    response = env.client.get(f"/api/v1/challenges/{CHALLENGE}/leaderboard",
                              params={"task": task, "split": "test", **params})
    assert response.status_code == 200, response.text
    return response


@pytest.mark.parametrize("task,metric,stored", [("body-3d", "mpjpe", ("mpjpe",)),
                                                ("hand-3d", "epe3d_mean", ("epe3d_mean", "root_relative"))])
def test_leaderboard_ranks_lower_errors_first_by_default(env, boards, task, metric, stored):
    body = board(env, task).json()
    assert body["sort"] == f"{metric}:asc" and metric in body["lower_is_better"]
    mine = [r for r in body["rows"] if r["submission_id"] in (boards[(task, "worse")], boards[(task, "baseline")])]
    assert [r["method_name"] for r in mine] == ["baseline", "worse"]
    values = [r["metrics"][metric] for r in body["rows"]]
    assert values == sorted(values) and body["rows"][0]["rank"] == 1
    results = env.client.get(f"/api/v1/submissions/{boards[(task, 'baseline')]}").json()["results"]
    node = results
    for key in stored:
        node = node[key]
    assert mine[0]["metrics"][metric] == node["total"]
    descending = board(env, task, sort=f"{metric}:desc").json()
    assert [r["metrics"][metric] for r in descending["rows"]] == sorted(values, reverse=True)


def test_higher_is_better_3d_metrics_still_sort_descending(env, boards):
    body = board(env, "body-3d", sort="pck3d_150").json()
    assert body["sort"] == "pck3d_150:desc"
    values = [r["metrics"]["pck3d_150"] for r in body["rows"]]
    assert values == sorted(values, reverse=True)


def test_leaderboard_headlines_and_per_joint_columns(env, boards):
    body = board(env, "body-3d").json()
    assert body["headline"] == ["mpjpe", "mpjpe_root_aligned", "pa_mpjpe", "pck3d_150", "auc3d_0_150"]
    row = body["rows"][0]
    assert list(row["per_joint"]["mpjpe"]) == list(SKELETONS["h36m17"].joint_names)
    hand = board(env, "hand-3d").json()
    assert hand["headline"] == ["epe3d_mean", "epe3d_median", "auc3d_20_50", "epe3d_mean_absolute", "epe2d_mean"]
    assert list(hand["rows"][0]["per_joint"]["epe3d_mean"]) == list(HAND_KEYPOINT_NAMES)
    table = list(csv.reader(io.StringIO(board(env, "body-3d", format="csv").text)))
    header = table[0]
    assert header[header.index("mpjpe"):header.index("mpjpe") + 5] == body["headline"]
    assert "mpjpe.pelvis" in header and "mpjpe.right_wrist" in header
    assert float(table[1][header.index("mpjpe")]) == row["metrics"]["mpjpe"]
    assert float(table[1][header.index("mpjpe.pelvis")]) == row["per_joint"]["mpjpe"]["pelvis"]


def fresh_board_page(env, task, timeout: float = 10.0):
    """The board page once its rebuild is done: right after the submissions finished, the page may
    still serve the previous board marked ``data-fresh="false"`` (docs/web.md)."""
    deadline = time.monotonic() + timeout
    while True:
        page = env.client.get(f"/challenges/{CHALLENGE}", params={"task": task, "split": "test"})
        if 'data-fresh="false"' not in page.text or time.monotonic() > deadline:
            return page
        time.sleep(0.05)


def test_board_page_renders_a_3d_board_in_ascending_error_order(env, boards):
    from tests.test_web_pages import check_html

    for task, label in (("body-3d", "PA-MPJPE"), ("hand-3d", "EPE3D median")):
        page = fresh_board_page(env, task)
        assert page.status_code == 200
        assert check_html(page.text).verdict() == []
        assert label in page.text and "lower is better" in page.text
        order = [int(i) for i in re.findall(r'data-submission="(\d+)"', page.text)]
        api = [r["submission_id"] for r in board(env, task).json()["rows"]]
        assert order == api
        assert order.index(boards[(task, "baseline")]) < order.index(boards[(task, "worse")])
        assert 'aria-sort="ascending"' in page.text and 'data-descending="false"' in page.text
        assert 'id="plot-joints"' in page.text and 'id="plot-difficulty"' in page.text
    flipped = env.client.get(f"/challenges/{CHALLENGE}", params={"task": "body-3d", "split": "test",
                                                                 "sort": "mpjpe:desc"})
    order = [int(i) for i in re.findall(r'data-submission="(\d+)"', flipped.text)]
    assert order.index(boards[("body-3d", "worse")]) < order.index(boards[("body-3d", "baseline")])


@pytest.mark.parametrize("task,metric,joint", [("body-3d", "MPJPE", "pelvis"), ("hand-3d", "EPE3D_MEAN.ROOT_RELATIVE", "wrist")])
def test_submission_page_shows_the_3d_tables(env, boards, task, metric, joint):
    from tests.test_web_pages import check_html

    page = env.client.get(f"/submissions/{boards[(task, 'baseline')]}")
    assert page.status_code == 200
    assert check_html(page.text).verdict() == []
    assert 'id="per-joint"' in page.text and 'id="per-sequence"' in page.text
    assert f"<th scope=\"row\">{metric}</th>" in page.text and joint.replace("_", " ") in page.text


# --- rescoring ----------------------------------------------------------------------------------

def test_rescore_against_a_new_gt_version_uses_the_evaluator_on_it(env, data, tmp_path):
    import shutil

    from server.services import catalog

    task = "body-3d"
    body = submitted(env, task, data[(task, "pred")], method_name="rescored")
    first = body["results"]
    smaller = tmp_path / "gt2"
    smaller.mkdir()
    for path in sorted((data[(task, "test")] / "gt").glob("*.json"))[:2]:
        shutil.copyfile(path, smaller / path.name)
    with env.db.session() as session:
        catalog.load_gt(session, env.settings, CHALLENGE, task, "test", smaller)
    try:
        response = env.client.post(f"/api/v1/admin/submissions/{body['id']}/reevaluate", headers=auth(env.admin_token))
        assert response.status_code == 202 and response.json()["queued"] is True
        deadline = time.monotonic() + 60
        while True:
            rescored = env.client.get(f"/api/v1/submissions/{body['id']}", headers=auth(env.admin_token)).json()
            if rescored["results"]["num_sequences"] == 2 or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        expected = normalised(evaluate_body3d(smaller, data[(task, "pred")], per_sequence=True))
        assert {k: v for k, v in rescored["results"].items() if k != "warnings"} == \
            {k: v for k, v in expected.items() if k != "warnings"}
        assert rescored["results"]["warnings"] == [
            f"warning: {name}: found a sequence that is not in the GT; expected GT sequence names (ignored)"
            for name in sorted(p.name for p in data[(task, "pred")].glob("*.json"))[2:]]
        assert rescored["results"]["mpjpe"] != first["mpjpe"]
        rows = result_rows(env, body["id"])
        assert rows[("num_sequences", "total")] == 2 and rows[("mpjpe", "total")] == expected["mpjpe"]["total"]
        # Forced again: the same numbers, rows replaced and not duplicated.
        forced = env.client.post(f"/api/v1/admin/submissions/{body['id']}/reevaluate?force=true",
                                 headers=auth(env.admin_token))
        assert forced.status_code == 202
        again = wait_status(env.client, "", body["id"], token=env.admin_token)
        assert again["results"] == rescored["results"] and result_rows(env, body["id"]) == rows
    finally:
        with env.db.session() as session:  # the other tests' GT again
            catalog.load_gt(session, env.settings, CHALLENGE, task, "test", data[(task, "test")] / "gt")


# --- the Celery worker ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stack(tmp_path_factory, data):
    """PostgreSQL, Redis, a real ``celery worker`` and ``posetrack-server serve``; GT loaded with
    the CLI; chords would start at 1 sequence (the 3D tasks must still run as one task)."""
    data_dir = tmp_path_factory.mktemp("celery3d")
    with fresh_postgres_database() as database_url, fresh_redis_db() as broker:
        env = server_env(data_dir, database_url, broker, chord_min_sequences=1, chord_chunk_sequences=1,
                         daily_quota=100, write_rate_per_minute=0)
        assert run_cli(["migrate"], env).returncode == 0
        tokens = {}
        for name, extra in (("carol", []), ("root", ["--admin"])):
            created = run_cli(["create-user", name, "--team", f"team-{name}", *extra], env)
            assert created.returncode == 0, created.stderr
            tokens[name] = created.stdout.strip().splitlines()[-1]
        for task in TASKS:
            loaded = run_cli(["load-gt", "--challenge", CHALLENGE, "--task", task, "--split", "test",
                              str(data[(task, "test")] / "gt")], env)
            assert loaded.returncode == 0, loaded.stderr
        with celery_worker(env, data_dir / "worker.log") as worker, \
                api_server(env, data_dir / "api.log", embedded=False) as base:
            import httpx

            with httpx.Client(timeout=30) as client:
                yield {"base": base, "tokens": tokens, "client": client, "worker": worker, "env": env}


@pytest.mark.services
@pytest.mark.parametrize("task", TASKS)
def test_celery_result_equals_the_evaluator_as_one_task(stack, data, task):
    token = stack["tokens"]["carol"]
    response = submit(stack["client"], stack["base"], token, CHALLENGE, task, "test", zip_folder(data[(task, "pred")]))
    assert response.status_code == 202, response.text
    body = wait_status(stack["client"], stack["base"], response.json()["id"], token=token)
    assert (body["status"], body["error"]) == ("finished", None)
    assert body["results"] == normalised(EVALUATE[task](data[(task, "test")] / "gt", data[(task, "pred")]))
    assert evaluation_shape(stack["env"], response.json()["id"]) == ("finished", None, 0)  # one task, no chord


@pytest.mark.services
def test_celery_invalid_3d_upload_is_422_and_never_reaches_the_worker(stack, data):
    token = stack["tokens"]["carol"]
    members = members_of(data[("hand-3d", "pred")])
    name = sorted(members)[1]
    doc = orjson.loads(members[name])
    doc["frames"][1]["camera"]["fx"] = -1
    members[name] = orjson.dumps(doc)
    response = submit(stack["client"], stack["base"], token, CHALLENGE, "hand-3d", "test", zip_members(members))
    assert response.status_code == 422
    assert {"file": name, "path": "frames[1].camera.fx", "found": "-1", "expected": "a finite number > 0"} \
        in response.json()["errors"]


@pytest.mark.services
def test_celery_leaderboard_and_forced_rescore(stack, data):
    carol, root = stack["tokens"]["carol"], stack["tokens"]["root"]
    client, base = stack["client"], stack["base"]
    worse = submit(client, base, carol, CHALLENGE, "body-3d", "test", zip_folder(data[("body-3d", "worse")]),
                   method_name="worse").json()["id"]
    better = submit(client, base, carol, CHALLENGE, "body-3d", "test", zip_folder(data[("body-3d", "pred")]),
                    method_name="baseline").json()["id"]
    finished = wait_status(client, base, worse, token=carol)
    assert finished["status"] == "finished"
    assert wait_status(client, base, better, token=carol)["status"] == "finished"
    rows = client.get(f"{base}/api/v1/challenges/{CHALLENGE}/leaderboard", params={"task": "body-3d"}).json()["rows"]
    values = [r["metrics"]["mpjpe"] for r in rows]
    assert len(rows) >= 2 and values == sorted(values) and rows[-1]["submission_id"] == worse
    response = client.post(f"{base}/api/v1/admin/submissions/{worse}/reevaluate?force=true", headers=auth(root))
    assert response.status_code == 202 and response.json()["queued"] is True
    again = wait_status(client, base, worse, token=carol)
    assert again["status"] == "finished" and again["results"] == finished["results"]
