"""Upload storage: zip member checks (traversal, symlinks, nested archives, bombs, limits), GT hash."""

from __future__ import annotations

import hashlib
import io
import stat
import zipfile
from pathlib import Path

import pytest

from server import storage
from server.services.errors import InvalidUpload, TooLarge

LIMITS = storage.UploadLimits(max_upload_bytes=1_000_000, max_members=5, max_uncompressed_bytes=200_000, max_ratio=50.0)


def make_zip(members: dict[str, bytes], symlinks: tuple[str, ...] = ()) -> io.BytesIO:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as bundle:
        for name, data in members.items():
            info = zipfile.ZipInfo(name)
            info.compress_type = zipfile.ZIP_DEFLATED
            if name in symlinks:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            bundle.writestr(info, data)
    buffer.seek(0)
    return buffer


def store(tmp_path: Path, payload: io.BytesIO, name: str = "sub.zip", limits=LIMITS) -> storage.StoredUpload:
    for sub in ("uploads", "submissions"):
        (tmp_path / sub).mkdir(exist_ok=True)
    return storage.store_upload(payload, name, tmp_path, limits)


def problems_of(exc: pytest.ExceptionInfo) -> list[tuple[str, str]]:
    return [(p.file, p.found) for p in exc.value.errors]


def test_valid_zip_is_unpacked_flat_under_a_generated_name(tmp_path):
    stored = store(tmp_path, make_zip({"pred/a.json": b"{}", "pred/b.json": b"[]"}))
    assert sorted(p.name for p in stored.files_dir.iterdir()) == ["a.json", "b.json"]
    assert stored.files_dir.parent == tmp_path / "submissions"
    assert len(stored.files_dir.name) == 32 and stored.upload_path.name == stored.files_dir.name + ".zip"


def test_sha256_and_size_are_of_the_raw_upload(tmp_path):
    payload = make_zip({"a.json": b"{}"})
    raw = payload.getvalue()
    stored = store(tmp_path, payload)
    assert stored.sha256 == hashlib.sha256(raw).hexdigest() and stored.size == len(raw)


def test_path_traversal_member_is_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"../evil.json": b"{}"}))
    assert problems_of(exc) == [("sub.zip!../evil.json", "a path outside the archive")]
    assert not (tmp_path / "evil.json").exists()


def test_absolute_member_path_is_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"/etc/x.json": b"{}"}))
    assert problems_of(exc) == [("sub.zip!/etc/x.json", "a path outside the archive")]


def test_symlink_member_is_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"link.json": b"/etc/passwd"}, symlinks=("link.json",)))
    assert problems_of(exc) == [("sub.zip!link.json", "a symbolic link")]


def test_nested_archive_is_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"inner.zip": b"PK"}))
    assert problems_of(exc) == [("sub.zip!inner.zip", "a nested archive")]


def test_highly_compressed_member_is_rejected_as_a_bomb(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"bomb.json": b"0" * 150_000}))
    assert exc.value.errors[0].found.startswith("compression ratio ")
    assert exc.value.errors[0].expected == "at most 50 (decompression bomb guard)"


def test_total_uncompressed_size_limit(tmp_path):
    limits = storage.UploadLimits(1_000_000, 5, 1_000, 1e9)
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"a.json": b"x" * 800, "b.json": b"x" * 800}), limits=limits)
    assert problems_of(exc) == [("sub.zip", "1600 bytes uncompressed")]


def test_member_count_limit(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({f"{i}.json": b"{}" for i in range(6)}))
    assert problems_of(exc) == [("sub.zip", "6 members")]


def test_every_problem_is_reported_at_once(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"../a.json": b"{}", "b.txt": b"x", "c.tar": b"x"}))
    assert problems_of(exc) == [("sub.zip!../a.json", "a path outside the archive"),
                                ("sub.zip!b.txt", "file type '.txt'"), ("sub.zip!c.tar", "a nested archive")]


def test_duplicate_sequence_names_in_different_folders_are_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, make_zip({"x/a.json": b"{}", "y/a.json": b"{}"}))
    assert problems_of(exc) == [("sub.zip!y/a.json", "a second file named 'a.json' (first: x/a.json)")]


def test_not_a_zip_is_rejected_with_the_file_named(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, io.BytesIO(b"not a zip"))
    assert exc.value.errors[0].file == "sub.zip" and exc.value.errors[0].expected == "a zip file"


def test_rejected_upload_leaves_no_files(tmp_path):
    with pytest.raises(InvalidUpload):
        store(tmp_path, make_zip({"../a.json": b"{}"}))
    assert list((tmp_path / "uploads").iterdir()) == [] and list((tmp_path / "submissions").iterdir()) == []


def test_single_json_upload_keeps_its_sequence_name(tmp_path):
    stored = store(tmp_path, io.BytesIO(b"{}"), name="000100_mpii_test.json")
    assert [p.name for p in stored.files_dir.iterdir()] == ["000100_mpii_test.json"]


def test_other_file_types_are_rejected(tmp_path):
    with pytest.raises(InvalidUpload) as exc:
        store(tmp_path, io.BytesIO(b"x"), name="sub.tar.gz")
    assert problems_of(exc) == [("sub.tar.gz", "file type '.gz'")]


def test_upload_over_the_byte_limit_is_too_large(tmp_path):
    limits = storage.UploadLimits(100, 5, 1000, 50.0)
    with pytest.raises(TooLarge):
        store(tmp_path, io.BytesIO(b"{" + b" " * 200 + b"}"), name="a.json", limits=limits)
    assert list((tmp_path / "uploads").iterdir()) == []


def test_gt_hash_is_sha256_over_sorted_file_bytes(tmp_path):
    (tmp_path / "b.json").write_bytes(b"second")
    (tmp_path / "a.json").write_bytes(b"first")
    assert storage.gt_content_hash(tmp_path) == hashlib.sha256(b"firstsecond").hexdigest()
