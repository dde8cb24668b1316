"""Removing what the file store holds and no row names (``posetrack-server store-gc``).

An upload is published to the store before the transaction that creates its submission commits
(server/filestore.py: a row never names an incomplete folder). A process that dies between the
two, or an S3 error while an uncommitted upload is taken back, leaves its folder and raw file in
the store with no row naming them; a GT load cut short the same. They are harmless (nothing reads
them) but they take space. Here a key is an orphan when no submission (``upload_dir``, and its
raw upload ``uploads/<same name>.<ext>``) and no GT version (``storage_dir``) names it and its
newest object is older than a grace period, which must be far longer than an upload takes to go
from publish to commit (seconds): the store is listed before the database is read, so an upload
committed in between is seen as named.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import PurePosixPath

from sqlalchemy import select

from .. import filestore
from ..db import Database
from ..models import GtVersion, Submission
from ..settings import Settings

AREAS = ("submissions", "uploads", "gt")


@dataclass(frozen=True)
class Orphan:
    key: str
    age_seconds: float


def find_orphans(db: Database, settings: Settings, older_than_seconds: float, *,
                 now: float | None = None) -> list[Orphan]:
    """The store's unnamed keys older than ``older_than_seconds``, oldest first."""
    store = filestore.store_for(settings)
    listed = {area: store.list_keys(area) for area in AREAS}  # before the database: see above
    now = time.time() if now is None else now
    with db.read_session() as session:
        named = set(session.scalars(select(Submission.upload_dir))) | set(session.scalars(select(GtVersion.storage_dir)))
    submissions = {PurePosixPath(key).name for key in named if key.startswith("submissions/")}
    found = []
    for area, keys in listed.items():
        for key, written in keys.items():
            name = PurePosixPath(key).name
            if key in named or (area == "uploads" and name.split(".", 1)[0] in submissions):
                continue
            if now - written >= older_than_seconds:
                found.append(Orphan(key, now - written))
    return sorted(found, key=lambda orphan: (-orphan.age_seconds, orphan.key))


def remove(settings: Settings, orphans: list[Orphan]) -> None:
    """Remove each from the store (and, with an object store, this machine's copy of it)."""
    store = filestore.store_for(settings)
    local = filestore.LocalStore(settings.data_dir)
    for orphan in orphans:
        store.discard(orphan.key)
        if store.name != "local":
            local.discard(orphan.key)
