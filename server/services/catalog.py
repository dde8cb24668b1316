"""Challenges, tasks, splits and GT versions; loading GT from a folder into the data directory.

A split's GT is the latest loaded :class:`GtVersion` (``is_current``); its content hash is the
sha256 over the sorted per-sequence file bytes, so loading identical files twice is a no-op.
Test-split GT is never served (``gt_public`` is only set on ``val``).
"""

from __future__ import annotations

import io
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from evaluator.errors import Problem

from .. import filestore, storage
from ..models import PROTOCOLS, SPLIT_NAMES, TASK_KINDS, Challenge, GtVersion, Split, Task
from ..settings import Settings
from . import audit, tasks3d
from .errors import Forbidden, InvalidUpload, NotFound, Unavailable

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SplitRef:
    """A split with its parents' names, as routes address it."""

    split_id: int
    challenge: str
    task: str
    split: str
    gt_public: bool


def list_challenges(session: Session) -> list[dict]:
    challenges = session.scalars(select(Challenge).order_by(Challenge.slug)).all()
    return [
        {
            "slug": c.slug,
            "title": c.title,
            "tasks": [{"task": t.kind, "splits": [s.name for s in t.splits]} for t in c.tasks],
        }
        for c in challenges
    ]


def find_split(session: Session, challenge: str, task: str, split: str) -> SplitRef:
    row = session.execute(
        select(Split.id, Split.gt_public)
        .join(Task, Task.id == Split.task_id)
        .join(Challenge, Challenge.id == Task.challenge_id)
        .where(Challenge.slug == challenge, Task.kind == task, Split.name == split)
    ).first()
    if row is None:
        raise NotFound(f"no split {challenge}/{task}/{split}")
    return SplitRef(row[0], challenge, task, split, row[1])


def split_ref(session: Session, split_id: int) -> SplitRef:
    row = session.execute(
        select(Challenge.slug, Task.kind, Split.name, Split.gt_public)
        .join(Task, Task.id == Split.task_id)
        .join(Challenge, Challenge.id == Task.challenge_id)
        .where(Split.id == split_id)
    ).one()
    return SplitRef(split_id, row[0], row[1], row[2], row[3])


def ensure_split(session: Session, settings: Settings, challenge: str, task: str, split: str, *, title: str | None = None) -> Split:
    """Create the challenge, task and split as needed."""
    if task not in TASK_KINDS:
        raise InvalidUpload("unknown task", [Problem("--task", "", repr(task), f"one of {', '.join(TASK_KINDS)}")])
    if split not in SPLIT_NAMES:
        raise InvalidUpload("unknown split", [Problem("--split", "", repr(split), f"one of {', '.join(SPLIT_NAMES)}")])
    row = session.scalar(select(Challenge).where(Challenge.slug == challenge))
    if row is None:
        row = Challenge(slug=challenge, title=title or challenge, description="")
        session.add(row)
        session.flush()
    elif title:
        row.title = title
    task_row = session.scalar(select(Task).where(Task.challenge_id == row.id, Task.kind == task))
    if task_row is None:
        task_row = Task(challenge_id=row.id, kind=task)
        session.add(task_row)
        session.flush()
    split_row = session.scalar(select(Split).where(Split.task_id == task_row.id, Split.name == split))
    if split_row is None:
        split_row = Split(task_id=task_row.id, name=split, gt_public=(split == "val"),
                          daily_quota=settings.daily_quota, total_quota=settings.total_quota, leaderboard_version=0)
        session.add(split_row)
        session.flush()
    return split_row


def load_gt(session: Session, settings: Settings, challenge: str, task: str, split: str, gt_dir: Path,
            *, protocol: str = "posetrack", title: str | None = None) -> GtVersion:
    """Parse-check ``gt_dir`` with the evaluator, copy it into the data dir, make it current."""
    from evaluator.formats import load_collection

    if protocol not in PROTOCOLS:
        raise InvalidUpload("unknown protocol", [Problem("--protocol", "", repr(protocol), f"one of {', '.join(PROTOCOLS)}")])
    if tasks3d.is_3d(task) and protocol != "posetrack":
        # The 3D metrics have one definition; a stored "poseval" would suggest otherwise.
        raise InvalidUpload("protocol does not apply", [Problem(
            "--protocol", "", repr(protocol), f"the default 'posetrack' (the {task} metrics have no protocol variants)")])
    gt_dir = Path(gt_dir)
    files = storage.sequence_files(gt_dir) if gt_dir.is_dir() else []
    if not files:
        raise InvalidUpload("no GT files", [Problem(str(gt_dir), "", "no .json files", "a folder of per-sequence GT files")])
    if tasks3d.is_3d(task):
        num_sequences = tasks3d.check_gt(task, gt_dir)
    else:
        collection, report = load_collection(gt_dir, role="gt")
        if report.errors:
            raise InvalidUpload(f"{len(report.errors)} problem(s) in the GT", report.errors)
        num_sequences = len(collection)
    split_row = ensure_split(session, settings, challenge, task, split, title=title)
    content_hash = storage.gt_content_hash(gt_dir)
    existing = session.scalar(select(GtVersion).where(
        GtVersion.split_id == split_row.id, GtVersion.content_hash == content_hash, GtVersion.protocol == protocol))
    relative = storage.copy_gt(gt_dir, settings.data_dir, content_hash, protocol)
    try:
        filestore.store_for(settings).publish_folder(relative.as_posix())  # before the row naming it commits
    except filestore.StoreError as exc:
        raise Unavailable(f"the file store is unreachable; the GT was not loaded ({exc})") from exc
    session.execute(update(GtVersion).where(GtVersion.split_id == split_row.id).values(is_current=False))
    if existing is None:
        existing = GtVersion(split_id=split_row.id, content_hash=content_hash, protocol=protocol,
                             storage_dir=str(relative), num_sequences=num_sequences, is_current=True)
        session.add(existing)
    else:
        existing.is_current = True
    session.flush()
    from .evaluation import rescore  # a new current GT: its split's finished submissions are stale

    rescore.plan(session, [split_row.id])
    audit.record(session, None, "gt.load", f"{challenge}/{task}/{split}", content_hash=content_hash,
                 protocol=protocol, sequences=num_sequences)
    return existing


def current_gt(session: Session, split_id: int) -> GtVersion:
    gt = session.scalar(select(GtVersion).where(GtVersion.split_id == split_id, GtVersion.is_current.is_(True)))
    if gt is None:
        raise NotFound("this split has no ground truth loaded yet")
    return gt


def gt_folder(settings: Settings, storage_dir: str) -> Path:
    """The local folder of a GT version (fetched from the file store on first use)."""
    try:
        return filestore.store_for(settings).local_folder(storage_dir)
    except filestore.StoreError as exc:
        log.error("fetching GT %s from the file store failed: %s", storage_dir, exc)
        raise Unavailable("the file store is unreachable (GT not available here yet); retry later",
                          retry_after=30) from exc



def gt_archive(session: Session, settings: Settings, ref: SplitRef) -> bytes:
    """The current GT of a public (val) split as a zip; test-split GT is never served."""
    if not ref.gt_public:
        raise Forbidden(f"ground truth of {ref.challenge}/{ref.task}/{ref.split} is withheld")
    gt = current_gt(session, ref.split_id)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for path in storage.sequence_files(gt_folder(settings, gt.storage_dir)):
            bundle.write(path, path.name)
    return buffer.getvalue()
