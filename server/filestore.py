"""Where uploads and GT live between machines: a local directory (the default) or an
S3-compatible object store (``POSETRACK_STORE=s3://bucket/prefix``).

Keys are the paths the database stores, relative to ``data_dir`` (``gt/<hash>-<protocol>``,
``submissions/<uuid>``, ``uploads/<uuid>.zip``). Every process reads files from a local
directory: :meth:`FileStore.local_folder` returns ``data_dir / key``, which the S3 store first
fills from the bucket (once per machine; GT folders are content addressed and submission folders
written once, so a local copy never goes stale).

Nothing is ever half visible. A folder is published file by file and its manifest
(``<key>/.manifest.json``: names, sizes, sha256) is written last; a reader that finds no
manifest treats the folder as absent, and downloads into a staging directory renamed into place
only once every file arrived with its declared size and hash. Publishing happens before the
database row naming the key is committed, so a row never names an incomplete folder.

Credentials and endpoint are boto3's usual ones (``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``,
``AWS_DEFAULT_REGION``, ...); ``POSETRACK_S3_ENDPOINT_URL`` points at a non-AWS server (MinIO,
Ceph, moto). boto3 is the optional extra ``s3`` and is imported only when an S3 store is used.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import threading
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path, PurePosixPath
from typing import Protocol
from urllib.parse import urlparse

import orjson

log = logging.getLogger(__name__)

MANIFEST = ".manifest.json"
TRANSFER_THREADS = 16


class StoreError(RuntimeError):
    """The object store cannot be reached or misses a published object."""


class FolderMissing(StoreError):
    """No complete folder under this key (never published, or its manifest is not written yet)."""


class FileStore(Protocol):
    name: str

    def publish_folder(self, key: str) -> None:
        """Make the folder ``data_dir / key`` (its regular files) readable by every machine."""

    def publish_file(self, key: str) -> None:
        """Make the file ``data_dir / key`` readable by every machine."""

    def local_folder(self, key: str) -> Path:
        """A local directory holding the published folder ``key``."""

    def discard(self, key: str) -> None:
        """Remove what was published under ``key`` (a folder or a file); missing is fine."""

    def list_keys(self, area: str) -> dict[str, float]:
        """Every key directly under ``area`` (``submissions``, ``uploads``, ``gt``), published or
        cut short, with the time (epoch seconds) its newest object was written."""


def check_key(key: str) -> str:
    """Keys are generated relative paths; anything else is a bug, never a path to follow."""
    path = PurePosixPath(key)
    if not key or path.is_absolute() or ".." in path.parts or "\\" in key:
        raise ValueError(f"invalid store key {key!r}")
    return path.as_posix()


class LocalStore:
    """Today's layout: ``data_dir`` is the store (one machine, or a shared volume)."""

    name = "local"

    def __init__(self, data_dir: Path):
        self.data_dir = Path(data_dir)

    def publish_folder(self, key: str) -> None:
        check_key(key)  # the files are already where every reader looks

    def publish_file(self, key: str) -> None:
        check_key(key)

    def local_folder(self, key: str) -> Path:
        return self.data_dir / check_key(key)

    def discard(self, key: str) -> None:
        path = self.data_dir / check_key(key)
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)

    def list_keys(self, area: str) -> dict[str, float]:
        root = self.data_dir / check_key(area)
        found = {}
        for entry in (root.iterdir() if root.is_dir() else ()):
            if entry.name.startswith("."):  # an S3 download's staging directory: renamed or removed
                continue
            times = [entry.lstat().st_mtime]
            if entry.is_dir():
                times += [child.lstat().st_mtime for child in entry.iterdir()]
            found[f"{area}/{entry.name}"] = max(times)
        return found


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


class S3Store:
    """Objects under ``s3://bucket/prefix/<key>``; ``data_dir`` is this machine's local copy."""

    name = "s3"

    def __init__(self, url: str, data_dir: Path, *, endpoint_url: str | None = None, client=None):
        parsed = urlparse(url)
        if parsed.scheme != "s3" or not parsed.netloc:
            raise ValueError(f"POSETRACK_STORE {url!r}: expected s3://bucket[/prefix]")
        self.bucket = parsed.netloc
        self.prefix = parsed.path.strip("/")
        self.data_dir = Path(data_dir)
        self.endpoint_url = endpoint_url
        self._client = client
        self._lock = threading.Lock()

    @property
    def client(self):
        with self._lock:
            if self._client is None:
                import boto3
                from botocore.config import Config

                self._client = boto3.client("s3", endpoint_url=self.endpoint_url, config=Config(
                    retries={"max_attempts": 5, "mode": "standard"}, connect_timeout=5, read_timeout=60,
                    max_pool_connections=TRANSFER_THREADS))
            return self._client

    def object_key(self, key: str, name: str = "") -> str:
        parts = [p for p in (self.prefix, check_key(key), name) if p]
        return "/".join(parts)

    def _call(self, what: str, function, *args, **kwargs):
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            return function(*args, **kwargs)
        except ClientError as exc:
            if exc.response.get("Error", {}).get("Code") in ("404", "NoSuchKey", "NotFound"):
                raise FolderMissing(f"{what}: s3://{self.bucket}/{kwargs.get('Key', '')} not found") from exc
            raise StoreError(f"{what}: {exc}") from exc
        except BotoCoreError as exc:
            raise StoreError(f"{what}: {exc}") from exc

    def _manifest(self, key: str) -> dict | None:
        try:
            body = self._call("reading a manifest", self.client.get_object, Bucket=self.bucket,
                              Key=self.object_key(key, MANIFEST))["Body"].read()
        except FolderMissing:
            return None
        return orjson.loads(body)

    def publish_folder(self, key: str) -> None:
        folder = self.data_dir / check_key(key)
        if self._manifest(key) is not None:
            return  # published before (a GT loaded twice): content addressed, nothing changes
        files = sorted(p for p in folder.iterdir() if p.is_file() and p.name != MANIFEST)
        entries = {}

        def put(path: Path) -> None:
            entries[path.name] = {"size": path.stat().st_size, "sha256": _sha256(path)}
            self._call("uploading", self.client.upload_file, str(path), self.bucket, self.object_key(key, path.name))

        with ThreadPoolExecutor(TRANSFER_THREADS) as pool:
            list(pool.map(put, files))
        manifest = orjson.dumps({"files": {name: entries[name] for name in sorted(entries)}})
        self._call("writing a manifest", self.client.put_object, Bucket=self.bucket,
                   Key=self.object_key(key, MANIFEST), Body=manifest)  # last: the folder is now complete

    def publish_file(self, key: str) -> None:
        path = self.data_dir / check_key(key)
        self._call("uploading", self.client.upload_file, str(path), self.bucket, self.object_key(key))

    def local_folder(self, key: str) -> Path:
        target = self.data_dir / check_key(key)
        if target.is_dir():
            return target  # written here (the API that took the upload) or downloaded before
        manifest = self._manifest(key)
        if manifest is None:
            raise FolderMissing(f"no complete folder s3://{self.bucket}/{self.object_key(key)} (no {MANIFEST})")
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = target.parent / f".{target.name}-{uuid.uuid4().hex}"
        staging.mkdir()
        try:
            def get(item: tuple[str, dict]) -> None:
                name, entry = item
                if PurePosixPath(name).name != name or name.startswith("."):
                    raise StoreError(f"manifest of {key} names {name!r}; expected a plain file name")
                path = staging / name
                self._call("downloading", self.client.download_file, self.bucket, self.object_key(key, name), str(path))
                if path.stat().st_size != entry["size"] or _sha256(path) != entry["sha256"]:
                    raise StoreError(f"{key}/{name}: the downloaded bytes differ from the manifest")

            with ThreadPoolExecutor(TRANSFER_THREADS) as pool:
                list(pool.map(get, manifest["files"].items()))
            try:
                staging.rename(target)  # atomic: readers see all files or none
            except OSError:
                if not target.is_dir():  # another process renamed its own copy first: same bytes
                    raise
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return target

    def discard(self, key: str) -> None:
        client = self.client
        names = [self.object_key(key)]
        manifest = self._manifest(key)
        if manifest is not None:
            names = [self.object_key(key, MANIFEST)] + [self.object_key(key, n) for n in manifest["files"]]
        else:  # a publish cut short: whatever objects it wrote
            listing = self._call("listing", client.list_objects_v2, Bucket=self.bucket, Prefix=self.object_key(key) + "/")
            names += [item["Key"] for item in listing.get("Contents", [])]
        for start in range(0, len(names), 1000):
            self._call("deleting", client.delete_objects, Bucket=self.bucket,
                       Delete={"Objects": [{"Key": n} for n in names[start:start + 1000]], "Quiet": True})

    def list_keys(self, area: str) -> dict[str, float]:
        start = self.object_key(area) + "/"
        pages = self._call("listing", lambda: list(self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=start)))
        found: dict[str, float] = {}
        for page in pages:
            for item in page.get("Contents", []):
                key = f"{area}/{item['Key'][len(start):].split('/', 1)[0]}"
                found[key] = max(found.get(key, 0.0), item["LastModified"].timestamp())
        return found


_STORES: dict[tuple, FileStore] = {}
_STORES_LOCK = threading.Lock()


def store_for(settings) -> FileStore:
    """The store of these settings (one per process and configuration: boto3 clients are reused)."""
    url, data_dir = settings.store, Path(settings.data_dir)
    key = (url, str(data_dir.resolve()), settings.s3_endpoint_url)
    with _STORES_LOCK:
        if key not in _STORES:
            if not url:
                _STORES[key] = LocalStore(data_dir)
            else:
                _STORES[key] = S3Store(url, data_dir, endpoint_url=settings.s3_endpoint_url)
        return _STORES[key]


def forget_stores() -> None:
    """Drop this process's stores (after a fork: boto3 clients must not be shared across it)."""
    with _STORES_LOCK:
        _STORES.clear()
