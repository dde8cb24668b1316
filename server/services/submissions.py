"""Submitting, reading and cancelling submissions.

Upload order (nothing is queued and no quota is spent before the upload is valid):
quota pre-check (cheap 429) -> store and unpack (413 / 422 on the archive) -> parse with the
evaluator and ``validate_submission`` against the current GT (422 with every problem) ->
one transaction: quota re-check under a team lock, submission + evaluation + outbox rows ->
commit -> publish the outbox message (in the background: ``publisher.after_commit``).

After the COMMIT the answer is 202 with the id, whatever happens next (the outbox row guarantees
the publish). An ``Idempotency-Key`` (unique per team, kept with the submission) makes a retry
return the existing submission instead of storing a second one: the retry of an upload whose
answer was lost, or whose COMMIT's outcome is unknown because the connection broke during it.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from dataclasses import dataclass
from typing import BinaryIO
from urllib.parse import urlparse

import orjson
from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError, InterfaceError, OperationalError

from evaluator.errors import Problem

from .. import filestore, storage
from ..db import Database, is_sqlite
from ..models import ACTIVE_STATUSES, Evaluation, Submission, Team, as_utc, utcnow
from ..settings import Settings
from . import audit, evaluation, publisher, quotas, upload_validation, validation_pool
from .accounts import Principal
from .catalog import SplitRef, current_gt, gt_folder, split_ref
from .errors import Conflict, Forbidden, InvalidUpload, NotFound, Unavailable

log = logging.getLogger(__name__)

# SQLite has no row locks; one process-wide lock serialises quota re-check + insert instead.
_SQLITE_QUOTA_LOCK = threading.Lock()


@dataclass(frozen=True)
class MethodCard:
    method_name: str
    description: str = ""
    paper_url: str = ""
    code_url: str = ""
    extra_data: str = ""
    public: bool = True

    def problems(self) -> list[Problem]:
        found = []
        for field in ("method_name", "description", "paper_url", "code_url", "extra_data"):
            if bad := control_characters(getattr(self, field), allow_newlines=field in ("description", "extra_data")):
                found.append(Problem("form", field, f"control character(s) {bad}", "printable text"))
        if found:
            return found
        if not self.method_name.strip():
            found.append(Problem("form", "method_name", "an empty name", "a method name (1-200 characters)"))
        elif len(self.method_name) > 200:
            found.append(Problem("form", "method_name", f"{len(self.method_name)} characters", "at most 200"))
        for field in ("paper_url", "code_url"):
            value = getattr(self, field)
            if value and urlparse(value).scheme not in ("http", "https"):
                found.append(Problem("form", field, repr(value), "an http(s) URL or nothing"))
            elif len(value) > 500:
                found.append(Problem("form", field, f"{len(value)} characters", "at most 500"))
        return found


def control_characters(value: str, *, allow_newlines: bool = False) -> str:
    """The control characters (C0, DEL) in ``value`` as ``\\x00`` escapes, or "" (PostgreSQL
    text cannot hold NUL; none of them belongs in a form field)."""
    allowed = "\t\n\r" if allow_newlines else ""
    found = sorted({c for c in value if (c < " " or c == "\x7f") and c not in allowed})
    return ", ".join(repr(c).strip("'") for c in found)


MAX_KEY_LENGTH = 200


def _check_key(key: str | None) -> str | None:
    if key is None:
        return None
    if not (0 < len(key) <= MAX_KEY_LENGTH) or any(not (" " < c < "\x7f") for c in key):
        raise InvalidUpload("invalid Idempotency-Key header", [Problem(
            "header", "Idempotency-Key", f"{len(key)} characters" if key.isprintable() else "control characters",
            f"1-{MAX_KEY_LENGTH} printable ASCII characters without spaces (e.g. a UUID)")])
    return key


@dataclass(frozen=True)
class Accepted:
    """The answer to an upload: its submission, and whether an earlier upload with the same
    Idempotency-Key created it (``replayed``; ``status`` is then its current status)."""

    id: int
    status: str = "queued"
    replayed: bool = False


def _upload_sha256(upload: BinaryIO) -> str:
    digest = hashlib.sha256()
    while chunk := upload.read(storage.CHUNK):
        digest.update(chunk)
    upload.seek(0)
    return digest.hexdigest()


def _replay(db: Database, principal: Principal, ref: SplitRef, key: str, sha256: str) -> Accepted | None:
    """The submission an earlier upload with this key created, or None."""
    with db.read_session() as session:
        found = session.execute(select(Submission.id, Submission.split_id, Submission.upload_sha256, Submission.status)
                                .where(Submission.team_id == principal.team_id,
                                       Submission.idempotency_key == key)).first()
    if found is None:
        return None
    submission_id, split_id, stored_sha, status = found
    if split_id != ref.split_id or stored_sha != sha256:
        raise Conflict(f"Idempotency-Key {key!r} was used for submission {submission_id} with "
                       f"{'another split' if split_id != ref.split_id else 'a different file'}; "
                       "use a new key for a new upload")
    return Accepted(submission_id, status, replayed=True)


def _limits(settings: Settings) -> storage.UploadLimits:
    return storage.UploadLimits(settings.max_upload_bytes, settings.max_zip_members,
                                settings.max_uncompressed_bytes, settings.max_compression_ratio)


def _discard(settings: Settings, stored: storage.StoredUpload) -> None:
    """Remove an upload that was not committed, here and (if published) from the file store."""
    storage.discard(stored.upload_path, stored.files_dir)
    store = filestore.store_for(settings)
    if store.name != "local":
        try:
            for path in (stored.files_dir, stored.upload_path):
                store.discard(path.relative_to(settings.data_dir).as_posix())
        except filestore.StoreError as exc:  # an orphan in the bucket is harmless
            log.warning("removing the uncommitted upload %s from the store failed: %s", stored.files_dir.name, exc)


def _publish(settings: Settings, stored: storage.StoredUpload) -> None:
    """Put the validated upload where every worker reads it, before the row naming it commits."""
    store = filestore.store_for(settings)
    try:
        store.publish_folder(stored.files_dir.relative_to(settings.data_dir).as_posix())
        store.publish_file(stored.upload_path.relative_to(settings.data_dir).as_posix())
    except filestore.StoreError as exc:
        log.error("publishing upload %s to the file store failed: %s", stored.files_dir.name, exc)
        raise Unavailable("the file store is unreachable; the upload was not stored (retry later)", retry_after=30) from exc


def create_submission(db: Database, settings: Settings, dispatcher, principal: Principal, ref: SplitRef,
                      upload: BinaryIO, filename: str, card: MethodCard, *, is_baseline: bool = False) -> int:
    """Validate, store and queue a submission; returns its id."""
    return accept_upload(db, settings, dispatcher, principal, ref, upload, filename, card, is_baseline=is_baseline).id


def accept_upload(db: Database, settings: Settings, dispatcher, principal: Principal, ref: SplitRef,
                  upload: BinaryIO, filename: str, card: MethodCard, *, is_baseline: bool = False,
                  idempotency_key: str | None = None) -> Accepted:
    """Validate, store and queue a submission, or return the one an earlier upload with the same
    ``idempotency_key`` created (before any quota check: the retry of an accepted upload must
    not be refused because that upload used the last slot)."""
    key = _check_key(idempotency_key)
    if problems := card.problems():
        raise InvalidUpload(f"{len(problems)} problem(s) in the method card", problems)
    if is_baseline and not principal.is_admin:
        raise Forbidden("only admins can submit baselines")
    if key is not None and (earlier := _replay(db, principal, ref, key, _upload_sha256(upload))) is not None:
        return earlier
    with db.read_session() as session:
        quotas.check_quota(session, principal.team_id, ref.split_id)
        gt = current_gt(session, ref.split_id)
    stored = storage.store_upload(upload, filename, settings.data_dir, _limits(settings))
    committing = False
    try:
        gt_dir = gt_folder(settings, gt.storage_dir)
        if settings.validation_processes > 0:
            num_sequences = validation_pool.check(settings.validation_processes, ref.task, gt_dir,
                                                  stored.files_dir, gt.protocol)
        else:
            num_sequences, pred = upload_validation.validate(ref.task, gt_dir, stored.files_dir, gt.protocol)
            if pred is not None and getattr(dispatcher, "name", "") == "embedded":
                # Hand the parsed predictions to the in-process worker, which then skips re-parsing.
                evaluation.COLLECTIONS.put(stored.files_dir, "pred", pred)
        _publish(settings, stored)
        lock = _SQLITE_QUOTA_LOCK if is_sqlite(db.engine) else None
        if lock:
            lock.acquire()
        try:
            with db.session() as session:
                session.execute(select(Team.id).where(Team.id == principal.team_id).with_for_update())
                quotas.check_quota(session, principal.team_id, ref.split_id)
                submission = Submission(
                    split_id=ref.split_id, team_id=principal.team_id, user_id=principal.user_id,
                    method_name=card.method_name.strip(), description=card.description, paper_url=card.paper_url,
                    code_url=card.code_url, extra_data=card.extra_data, is_baseline=is_baseline,
                    is_public=card.public, hidden=False, status="queued",
                    upload_dir=str(stored.files_dir.relative_to(settings.data_dir)),
                    upload_sha256=stored.sha256, num_sequences=num_sequences, idempotency_key=key)
                session.add(submission)
                session.flush()
                message = evaluation.enqueue(session, submission, gt)
                audit.record(session, principal.user_id, "submission.create", f"submission:{submission.id}",
                             split=f"{ref.challenge}/{ref.task}/{ref.split}", sha256=stored.sha256, bytes=stored.size)
                submission_id, message_id = submission.id, message.id
                committing = True  # what fails from here on failed in the COMMIT itself
        finally:
            if lock:
                lock.release()
    except IntegrityError:
        _discard(settings, stored)
        if key is not None and (earlier := _replay(db, principal, ref, key, stored.sha256)) is not None:
            return earlier  # a concurrent upload with the same key committed first
        raise
    except (OperationalError, InterfaceError) as exc:
        if not committing:
            _discard(settings, stored)
            raise
        # The connection broke during the COMMIT: it may have been applied. Keep the files (an
        # orphan is harmless, a submission without its files is not) and say what a retry does.
        log.warning("the COMMIT of an upload (%s) had no answer: %s", stored.files_dir.name, exc)
        raise Unavailable("the database connection broke while the submission was being committed; it may have "
                          "been stored. Retry with the same Idempotency-Key to get its id without a duplicate",
                          retry_after=5) from exc
    except BaseException:
        _discard(settings, stored)
        raise
    # Committed: from here on the answer is 202 (the outbox row guarantees the publish).
    publisher.after_commit(db, dispatcher, [message_id])
    return Accepted(submission_id)


def _visible(submission: Submission, principal: Principal | None) -> bool:
    if principal is not None and (principal.is_admin or principal.team_id == submission.team_id):
        return True
    return submission.is_public and not submission.hidden


def submission_view(db: Database, submission_id: int, principal: Principal | None) -> dict:
    """``{"id", "status", "error", "results", ...}``; results once finished (the evaluator's JSON)."""
    with db.read_session() as session:
        submission = evaluation.get_submission(session, submission_id)
        if submission is None or not _visible(submission, principal):
            raise NotFound(f"no submission {submission_id}")
        results = None
        if submission.current_evaluation_id is not None:
            results_json = session.scalar(select(Evaluation.results_json).where(Evaluation.id == submission.current_evaluation_id))
            results = orjson.loads(results_json) if results_json else None
        ref = split_ref(session, submission.split_id)
        return {
            "id": submission.id,
            "status": submission.status,
            "error": submission.error,
            "results": results,  # during a rescore: the previous results until the new ones finish
            "challenge": ref.challenge, "task": ref.task, "split": ref.split,
            "method_name": submission.method_name, "team": submission.team.name,
            "is_baseline": submission.is_baseline, "public": submission.is_public,
            "created_at": as_utc(submission.created_at).isoformat(),
        }


def cancel(db: Database, submission_id: int, principal: Principal) -> dict:
    with db.session() as session:
        submission = evaluation.get_submission(session, submission_id)
        if submission is None or not _visible(submission, principal):
            raise NotFound(f"no submission {submission_id}")
        if not (principal.is_admin or principal.team_id == submission.team_id):
            raise Forbidden("only the submitting team or an admin can cancel a submission")
        if submission.status not in ACTIVE_STATUSES:
            raise Conflict(f"submission {submission_id} is {submission.status}; only queued or running ones can be cancelled")
        now = utcnow()
        session.execute(update(Evaluation).where(Evaluation.submission_id == submission_id,
                                                 Evaluation.status.in_(ACTIVE_STATUSES))
                        .values(status="cancelled", finished_at=now, lease_expires_at=None))
        submission.status, submission.updated_at = "cancelled", now
        evaluation.bump_leaderboard(session, submission.split_id)
        audit.record(session, principal.user_id, "submission.cancel", f"submission:{submission_id}")
    return {"id": submission_id, "status": "cancelled"}


def set_hidden(db: Database, submission_id: int, hidden: bool, principal: Principal) -> dict:
    with db.session() as session:
        submission = evaluation.get_submission(session, submission_id)
        if submission is None:
            raise NotFound(f"no submission {submission_id}")
        submission.hidden = hidden
        evaluation.bump_leaderboard(session, submission.split_id)
        audit.record(session, principal.user_id, "submission.hide" if hidden else "submission.unhide",
                     f"submission:{submission_id}")
    return {"id": submission_id, "hidden": hidden}


def reevaluate(db: Database, dispatcher, submission_id: int, principal: Principal, *, force: bool = False) -> dict:
    with db.session() as session:
        message = evaluation.reevaluate(session, submission_id, force=force)
        audit.record(session, principal.user_id, "submission.reevaluate", f"submission:{submission_id}", force=force)
        message_id = message.id if message is not None else None
        status = session.get(Submission, submission_id).status
    if message_id is not None:
        publisher.after_commit(db, dispatcher, [message_id])
    return {"id": submission_id, "status": status, "queued": message_id is not None}
