"""Packing predictions for upload, and checking them offline with the server's own code.

``validate`` runs exactly what an upload goes through on the server, on this machine: the
archive checks and unpacking of ``server.storage.store_upload`` (with the server's limits when
it is asked for them), then ``server.services.upload_validation.validate`` -- the evaluator's
``load_collection`` + ``validate_submission`` (2D) or ``validate_body3d`` / ``validate_hand3d``
(3D) against the GT. An upload that passes here passes the server's validation against the same
GT, and an invalid one gets the same problem list, word for word.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .. import storage
from ..services import upload_validation
from ..services.errors import InvalidUpload, ServiceError
from ..settings import Settings


@dataclass
class Packed:
    """What gets uploaded: ``path`` (a .zip or one .json) under the name ``filename``."""

    path: Path
    filename: str
    files: int
    skipped: list[str]
    temporary: bool

    @property
    def size(self) -> int:
        return self.path.stat().st_size

    def cleanup(self) -> None:
        if self.temporary:
            self.path.unlink(missing_ok=True)


def pack(pred: Path) -> Packed:
    """A folder becomes a zip of its ``.json`` files (sub-folders kept as paths; the server
    flattens them and refuses duplicate names); a ``.zip`` or ``.json`` is sent as it is.
    Anything else in the folder is left out and named in ``skipped`` (the server would refuse it)."""
    pred = Path(pred)
    if not pred.is_dir():
        return Packed(pred, pred.name, 1, [], False)
    members, skipped = [], []
    for path in sorted(p for p in pred.rglob("*") if p.is_file()):
        relative = path.relative_to(pred).as_posix()
        if path.suffix.lower() == ".json" and not path.name.startswith("."):
            members.append((path, relative))
        else:
            skipped.append(relative)
    handle, name = tempfile.mkstemp(prefix="posetrack-submit-", suffix=".zip")
    os.close(handle)
    target = Path(name)
    try:
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as bundle:
            for path, relative in members:
                bundle.write(path, relative)
    except BaseException:
        target.unlink(missing_ok=True)
        raise
    return Packed(target, f"{pred.resolve().name or 'predictions'}.zip", len(members), skipped, True)


def default_limits() -> storage.UploadLimits:
    """The limits of a server left at its defaults (used with a local ``--gt``)."""
    fields = Settings.model_fields
    return storage.UploadLimits(fields["max_upload_bytes"].default, fields["max_zip_members"].default,
                                fields["max_uncompressed_bytes"].default, fields["max_compression_ratio"].default)


def limits_from(info: dict) -> storage.UploadLimits:
    limits = info["upload_limits"]
    return storage.UploadLimits(int(limits["max_upload_bytes"]), int(limits["max_zip_members"]),
                                int(limits["max_uncompressed_bytes"]), float(limits["max_compression_ratio"]))


def check(packed: Packed, task: str, gt_dir: Path, protocol: str, limits: storage.UploadLimits) -> int:
    """The server's upload validation, here: the number of sequences, or :class:`InvalidUpload`
    (or ``TooLarge``) with every problem."""
    scratch = Path(tempfile.mkdtemp(prefix="posetrack-validate-"))
    try:
        with open(packed.path, "rb") as source:
            stored = storage.store_upload(source, packed.filename, scratch, limits)
        count, _pred = upload_validation.validate(task, Path(gt_dir), stored.files_dir, protocol)
        return count
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def cached_gt(api, challenge: str, task: str, split: str, info: dict) -> Path:
    """The split's public GT, downloaded once per content hash into the cache folder and checked
    against the hash the server states."""
    from .config import gt_cache_dir

    gt = info["gt"]
    target = gt_cache_dir() / f"{gt['content_hash']}"
    if target.is_dir() and storage.gt_content_hash(target) == gt["content_hash"]:
        return target
    body = api.gt_zip(challenge, task, split)
    staging = Path(tempfile.mkdtemp(prefix=".download-", dir=_ensure(gt_cache_dir())))
    try:
        archive = staging / "gt.zip"
        archive.write_bytes(body)
        files = staging / "files"
        files.mkdir()
        storage.unpack_zip(archive, f"{challenge}-{task}-{split}-gt.zip", files, limits_from(info))
        found = storage.gt_content_hash(files)
        if found != gt["content_hash"]:
            raise ServiceError(f"the downloaded GT of {challenge}/{task}/{split} has content hash {found[:12]}, "
                               f"the server states {gt['content_hash'][:12]}; retry (the GT may have just changed)")
        shutil.rmtree(target, ignore_errors=True)
        files.rename(target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def _ensure(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return folder


__all__ = ["InvalidUpload", "Packed", "ServiceError", "cached_gt", "check", "default_limits", "limits_from", "pack"]
