"""What the 3D server tests share: the synthetic splits of both tasks and their baselines'
predictions (the module-scoped ``data`` fixture, imported by each test module), and upload helpers."""

from __future__ import annotations

import io
import zipfile

import pytest
from server_helpers import baseline_3d, shifted_3d, submit, synth3d_split
from sqlalchemy import func, select

from evaluator.pose3d.evaluate import evaluate_body3d, evaluate_hand3d
from server.models import Evaluation, OutboxMessage, Submission

CHALLENGE = "synth3d"
TASKS = ("body-3d", "hand-3d")
EVALUATE = {"body-3d": evaluate_body3d, "hand-3d": evaluate_hand3d}
SEEDS = {("body-3d", "test"): 1, ("body-3d", "val"): 2, ("hand-3d", "test"): 0, ("hand-3d", "val"): 1}


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture(scope="module", name="data")
def data_3d(tmp_path_factory):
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


def zip_members(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        for name, blob in members.items():
            bundle.writestr(name, blob)
    return buffer.getvalue()


def members_of(folder) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(folder.glob("*.json"))}


def counts(env) -> tuple[int, int, int]:
    with env.db.read_session() as session:
        return tuple(session.scalar(select(func.count()).select_from(model))
                     for model in (Submission, Evaluation, OutboxMessage))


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
