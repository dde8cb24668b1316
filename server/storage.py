"""Files on disk: uploads under generated names, safe zip unpacking, GT copies and their hashes.

Layout under ``data_dir``: ``uploads/<uuid>.<ext>`` (the raw upload), ``submissions/<uuid>/``
(its per-sequence JSON files), ``gt/<content hash>-<protocol>/`` (loaded GT). Paths stored in the
database are relative to ``data_dir`` so a data directory can be moved or restored from backup.
"""

from __future__ import annotations

import errno
import hashlib
import re
import shutil
import stat
import uuid
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import BinaryIO

from evaluator.errors import Problem

from .services.errors import InvalidUpload, TooLarge

CHUNK = 1 << 20
ARCHIVE_SUFFIXES = (".zip", ".gz", ".tgz", ".tar", ".bz2", ".xz", ".7z", ".rar", ".zst")
SAFE_NAME = re.compile(r"[^A-Za-z0-9._-]")
# zipfile reads these (stored, deflate, bzip2, lzma); deflate64 (9), AES (99), ... it cannot.
READABLE_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate", zipfile.ZIP_BZIP2: "bzip2",
                    zipfile.ZIP_LZMA: "lzma"}
MAX_NAME_BYTES = 255  # a longer file name cannot be created on common file systems (ENAMETOOLONG)
# What reading a member can raise on a corrupt or unsupported archive (CRC mismatch, a declared
# size that lies, truncated streams, encryption, unknown methods): each one is the uploader's 422.
# (OSError only as ENAMETOOLONG: a full disk is the server's fault, not the upload's.)
MEMBER_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, RuntimeError, NotImplementedError, OSError,
                      ValueError)


@dataclass(frozen=True)
class UploadLimits:
    max_upload_bytes: int
    max_members: int
    max_uncompressed_bytes: int
    max_ratio: float


@dataclass(frozen=True)
class StoredUpload:
    upload_path: Path  # the raw upload
    files_dir: Path  # folder of per-sequence JSON files
    sha256: str
    size: int


def generated_name() -> str:
    return uuid.uuid4().hex


def save_stream(source: BinaryIO, target: Path, max_bytes: int) -> tuple[int, str]:
    """Copy ``source`` to ``target`` in chunks; returns (size, sha256). 413 beyond ``max_bytes``."""
    digest = hashlib.sha256()
    size = 0
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "wb") as out:
        while chunk := source.read(CHUNK):
            size += len(chunk)
            if size > max_bytes:
                out.close()
                target.unlink(missing_ok=True)
                raise TooLarge(f"upload exceeds the limit of {max_bytes} bytes")
            digest.update(chunk)
            out.write(chunk)
    return size, digest.hexdigest()


def store_upload(source: BinaryIO, original_name: str, data_dir: Path, limits: UploadLimits) -> StoredUpload:
    """Store an upload (a .zip of per-sequence JSON files, or one JSON file) and unpack it.

    Raises :class:`InvalidUpload` listing every problem with the archive's members.
    """
    name = PurePosixPath((original_name or "upload").replace("\\", "/")).name
    suffix = Path(name).suffix.lower()
    if suffix not in (".zip", ".json"):
        raise InvalidUpload(
            "unsupported upload type",
            [Problem(name, "", f"file type {suffix or '(none)'!r}", "a .zip of per-sequence JSON files or one .json file")],
        )
    key = generated_name()
    upload_path = data_dir / "uploads" / f"{key}{suffix}"
    size, sha256 = save_stream(source, upload_path, limits.max_upload_bytes)
    files_dir = data_dir / "submissions" / key
    files_dir.mkdir(parents=True, exist_ok=True)
    try:
        if suffix == ".zip":
            unpack_zip(upload_path, name, files_dir, limits)
        else:
            stem = SAFE_NAME.sub("_", Path(name).stem) or "sequence"
            shutil.copyfile(upload_path, files_dir / f"{stem}.json")
    except BaseException:
        discard(upload_path, files_dir)
        raise
    return StoredUpload(upload_path, files_dir, sha256, size)


def discard(upload_path: Path | None, files_dir: Path | None) -> None:
    if upload_path is not None:
        upload_path.unlink(missing_ok=True)
    if files_dir is not None:
        shutil.rmtree(files_dir, ignore_errors=True)


def _member_problems(info: zipfile.ZipInfo, archive: str, limits: UploadLimits) -> list[Problem]:
    problems = []
    raw = info.filename
    path = PurePosixPath(raw.replace("\\", "/"))
    where = f"{archive}!{raw}"
    if raw.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", raw) or ".." in path.parts:
        problems.append(Problem(where, "", "a path outside the archive", "a relative path without '..'"))
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        problems.append(Problem(where, "", "a symbolic link", "a regular file"))
    if path.suffix.lower() in ARCHIVE_SUFFIXES:
        problems.append(Problem(where, "", "a nested archive", "JSON files only"))
    elif path.suffix.lower() != ".json":
        problems.append(Problem(where, "", f"file type {path.suffix or '(none)'!r}", "a .json file"))
    if info.flag_bits & 0x1:
        problems.append(Problem(where, "", "an encrypted member", "unencrypted JSON files"))
    if info.compress_type not in READABLE_METHODS:
        problems.append(Problem(where, "", f"compression method {info.compress_type}",
                                "one of " + ", ".join(f"{n} ({m})" for m, n in READABLE_METHODS.items())))
    name_bytes = len(safe_member_name(raw).encode())
    if name_bytes > MAX_NAME_BYTES:
        problems.append(Problem(where, "", f"a file name of {name_bytes} bytes", f"at most {MAX_NAME_BYTES} bytes"))
    if info.file_size > 0 and info.file_size / max(info.compress_size, 1) > limits.max_ratio:
        problems.append(
            Problem(where, "", f"compression ratio {info.file_size / max(info.compress_size, 1):.0f}",
                    f"at most {limits.max_ratio:.0f} (decompression bomb guard)")
        )
    return problems


def safe_member_name(raw: str) -> str:
    """The flat file name a member is extracted to (its base name, unsafe characters as ``_``)."""
    return SAFE_NAME.sub("_", PurePosixPath(raw.replace("\\", "/")).name)


def _read_error(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:
        return "a file name too long for the file system"
    return f"a member that cannot be read ({type(exc).__name__}: {exc})"


def unpack_zip(zip_path: Path, archive: str, target: Path, limits: UploadLimits) -> None:
    """Check every member, then extract the JSON files flat into ``target``.

    Checks: no absolute paths or '..', no symlinks, no nested archives, only .json files,
    member count, total uncompressed size (declared and actually read), per-member ratio.
    macOS ``__MACOSX/`` metadata and directory entries are skipped.
    """
    try:
        bundle = zipfile.ZipFile(zip_path)
    except zipfile.BadZipFile as exc:
        raise InvalidUpload("not a valid zip archive", [Problem(archive, "", f"an unreadable archive ({exc})", "a zip file")]) from exc
    with bundle:
        members = [
            info for info in bundle.infolist()
            if not info.is_dir() and not info.filename.startswith("__MACOSX/")
            and not PurePosixPath(info.filename).name.startswith("._")
        ]
        problems: list[Problem] = []
        if len(members) > limits.max_members:
            problems.append(Problem(archive, "", f"{len(members)} members", f"at most {limits.max_members}"))
        declared = sum(info.file_size for info in members)
        if declared > limits.max_uncompressed_bytes:
            problems.append(Problem(archive, "", f"{declared} bytes uncompressed", f"at most {limits.max_uncompressed_bytes}"))
        if not members:
            problems.append(Problem(archive, "", "no files", "per-sequence JSON files"))
        seen: dict[str, str] = {}
        extracted_as: dict[str, str] = {}
        for info in members:
            problems.extend(_member_problems(info, archive, limits))
            base = PurePosixPath(info.filename.replace("\\", "/")).name
            safe = safe_member_name(info.filename)
            if base in seen:
                problems.append(Problem(f"{archive}!{info.filename}", "", f"a second file named {base!r} (first: {seen[base]})", "unique sequence file names"))
            elif safe in extracted_as:
                # e.g. "000006 synth_test.json" beside "000006_synth_test.json": one would overwrite the other
                problems.append(Problem(f"{archive}!{info.filename}", "",
                                        f"a name that becomes {safe!r} once unsafe characters are replaced, "
                                        f"like {extracted_as[safe]!r}",
                                        "file names that stay distinct (letters, digits, '.', '_', '-')"))
            seen.setdefault(base, info.filename)
            extracted_as.setdefault(safe, info.filename)
        if problems:
            raise InvalidUpload(f"{len(problems)} problem(s) in the uploaded archive", problems)
        written = 0
        for info in members:
            try:
                with bundle.open(info) as source, open(target / safe_member_name(info.filename), "wb") as out:
                    # Declared sizes can lie; count what is actually inflated.
                    member_bytes = 0
                    while chunk := source.read(CHUNK):
                        written += len(chunk)
                        member_bytes += len(chunk)
                        if written > limits.max_uncompressed_bytes:
                            raise InvalidUpload(
                                "archive inflates beyond the limit",
                                [Problem(archive, "", f"more than {limits.max_uncompressed_bytes} bytes uncompressed", f"at most {limits.max_uncompressed_bytes}")],
                            )
                        out.write(chunk)
                if member_bytes != info.file_size:  # zipfile stops early without a word when the stream ends first
                    raise zipfile.BadZipFile(f"declared size {info.file_size} bytes, inflated {member_bytes}")
            except MEMBER_READ_ERRORS as exc:
                if isinstance(exc, OSError) and exc.errno != errno.ENAMETOOLONG:
                    raise
                raise InvalidUpload("a member of the uploaded archive cannot be read", [Problem(
                    f"{archive}!{info.filename}", "", _read_error(exc), "a readable member (CRC and sizes as declared)")]) from exc


def sequence_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".json")


def gt_content_hash(folder: Path) -> str:
    """sha256 over the bytes of the per-sequence files, concatenated in sorted file-name order."""
    digest = hashlib.sha256()
    for path in sequence_files(folder):
        with open(path, "rb") as handle:
            while chunk := handle.read(CHUNK):
                digest.update(chunk)
    return digest.hexdigest()


def copy_gt(source: Path, data_dir: Path, content_hash: str, protocol: str) -> Path:
    """Copy the GT files into ``data_dir/gt/<hash>-<protocol>/``; returns the path relative to data_dir."""
    relative = Path("gt") / f"{content_hash}-{protocol}"
    target = data_dir / relative
    if not target.exists():
        staging = data_dir / "gt" / f".{content_hash}-{generated_name()}"
        staging.mkdir(parents=True)
        for path in sequence_files(source):
            shutil.copyfile(path, staging / path.name)
        staging.rename(target)  # atomic: a half-copied GT is never visible
    return relative
