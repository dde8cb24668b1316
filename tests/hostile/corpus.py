"""A corpus of malformed and hostile submissions, generated on the fly (nothing binary is
committed). Every case is built from a valid submission (the per-sequence prediction files of a
GT the server knows) by breaking exactly one thing, and states what the server must answer:
its HTTP status (4xx, never 5xx) and words that must appear in the error body so that the
message names the problem.

``build_corpus(pred_dir)`` returns the list of :class:`HostileCase`; ``len(...) >= 50``.
"""

from __future__ import annotations

import copy
import io
import json
import stat
import struct
import tarfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class HostileCase:
    name: str  # what is wrong, as the test id
    filename: str  # upload file name
    payload: bytes
    status: int  # expected HTTP status
    mentions: tuple[str, ...]  # substrings (case-insensitive) the error body must contain
    form: dict = field(default_factory=dict)  # extra/overridden form fields
    # A known gap in the evaluator's readers/validation (owned elsewhere): the server accepts the
    # upload today. The test marks it xfail(strict), so fixing the gap turns it into a failure
    # that asks for this field to be cleared.
    gap: str = ""


def _zip(members: list[tuple[str | zipfile.ZipInfo, bytes]], method=zipfile.ZIP_DEFLATED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as bundle:
        for name, data in members:
            bundle.writestr(name, data)
    return buffer.getvalue()


def _symlink(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3  # unix, so external_attr carries the mode
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target.encode()


def _tar_gz(name: str, data: bytes) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as bundle:
        info = tarfile.TarInfo(name)
        info.size = len(data)
        bundle.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def _patched(payload: bytes, member: str, **fields: int) -> bytes:
    """``payload`` (a zip) with header fields of ``member`` overwritten in its local header and
    its central directory entry alike: ``flags``, ``method``, ``crc``, ``size`` (uncompressed)."""
    local = {"flags": (6, "<H"), "method": (8, "<H"), "crc": (14, "<I"), "size": (22, "<I")}
    central = {"flags": (8, "<H"), "method": (10, "<H"), "crc": (16, "<I"), "size": (24, "<I")}
    data = bytearray(payload)
    name = member.encode()
    for signature, offsets, name_at in ((b"PK\x03\x04", local, 30), (b"PK\x01\x02", central, 46)):
        start = 0
        while (start := data.find(signature, start)) >= 0:
            if data[start + name_at:start + name_at + len(name)] == name:
                for name_of_field, value in fields.items():
                    at, fmt = offsets[name_of_field]
                    struct.pack_into(fmt, data, start + at, value)
            start += 4
    return bytes(data)


class _Base:
    """The valid submission: ``{file name: parsed document}`` in file-name order."""

    def __init__(self, pred_dir: Path):
        self.files = {p.name: p.read_bytes() for p in sorted(Path(pred_dir).glob("*.json"))}
        self.docs = {name: json.loads(data) for name, data in self.files.items()}
        self.first = next(iter(self.files))

    def zip_with(self, replace: dict[str, bytes] | None = None, drop: tuple[str, ...] = (),
                 add: dict[str, bytes] | None = None) -> bytes:
        members = {**self.files, **(replace or {})}
        members = [(n, d) for n, d in members.items() if n not in drop] + list((add or {}).items())
        return _zip(members)

    def mutate(self, change: Callable[[dict], object]) -> bytes:
        """The first sequence's document changed in place by ``change`` (others untouched)."""
        doc = copy.deepcopy(self.docs[self.first])
        result = change(doc)
        doc = doc if result is None else result
        return self.zip_with({self.first: json.dumps(doc, allow_nan=True).encode()})

    def labeled_annotation(self, doc: dict) -> dict:
        return doc["annotations"][0]


def _set(path: list, value):
    def change(doc):
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return change


def _delete(path: list):
    def change(doc):
        node = doc
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return change


def _keypoint(index: int, value):
    def change(doc):
        doc["annotations"][0]["keypoints"][index] = value
    return change


def _many_people(doc: dict, count: int) -> bytes:
    """``count`` people in the first frame, written directly as text (json.dumps of a million
    dicts would dominate the test's run time)."""
    image_id = doc["images"][0]["id"]
    keypoints = ",".join(["100.0,100.0,1"] * 17)
    scores = ",".join(["0.5"] * 17)
    person = f'{{"image_id":{image_id},"track_id":%d,"keypoints":[{keypoints}],"scores":[{scores}]}}'
    head = json.dumps({"images": doc["images"], "categories": doc["categories"]})[:-1]
    return (head + ',"annotations":[' + ",".join(person % i for i in range(count)) + "]}").encode()


def build_corpus(pred_dir: Path) -> list[HostileCase]:
    base = _Base(pred_dir)
    first, doc0 = base.first, base.docs[base.first]
    second = list(base.files)[1]
    image0 = doc0["images"][0]["id"]
    cases: list[HostileCase] = []

    def case(name, payload, status, *mentions, filename="submission.zip", form=None, gap=""):
        cases.append(HostileCase(name, filename, payload, status, tuple(mentions), dict(form or {}), gap))

    # --- the upload itself ---------------------------------------------------------------------
    case("empty zip file", b"", 422, "zip")
    case("empty json file", b"", 422, "submission.json", filename="submission.json")
    case("random bytes named .zip", bytes(range(256)) * 8, 422, "zip")
    case("truncated zip", base.zip_with()[:300], 422, "zip")
    case("zip without members", _zip([]), 422, "no files")
    case("only macOS metadata", _zip([("__MACOSX/._a.json", b"x")]), 422, "no files")
    case("unsupported extension .tar.gz", _tar_gz(first, base.files[first]), 422, ".gz", filename="submission.tar.gz")
    case("no file extension", base.zip_with(), 422, "(none)", filename="submission")
    case("upload over the byte limit", b"0" * (5 * 1024 * 1024), 413, "limit")

    # --- archive members -----------------------------------------------------------------------
    case("path traversal member", base.zip_with(add={"../../etc/evil.json": b"{}"}), 422, "outside the archive")
    case("absolute member path", base.zip_with(add={"/tmp/evil.json": b"{}"}), 422, "outside the archive")
    case("windows drive member path", base.zip_with(add={"C:/evil.json": b"{}"}), 422, "outside the archive")
    case("backslash traversal member", base.zip_with(add={"..\\..\\evil.json": b"{}"}), 422, "outside the archive")
    case("symlink member", _zip([*base.files.items(), _symlink("link.json", "/etc/passwd")]), 422, "symbolic link")
    case("symlink replacing a sequence", _zip([_symlink(first, "/etc/passwd"),
                                               *[(n, d) for n, d in base.files.items() if n != first]]),
         422, "symbolic link")
    case("nested zip", base.zip_with(add={"inner.zip": base.zip_with()}), 422, "nested archive")
    case("nested tar.gz", base.zip_with(add={"inner.tar.gz": _tar_gz(first, base.files[first])}), 422, "nested archive")
    case("non-json member", base.zip_with(add={"readme.txt": b"hello"}), 422, ".txt")
    case("zip bomb (one highly compressed member)", base.zip_with(add={"bomb.json": b" " * (20 * 1024 * 1024)}),
         422, "decompression bomb")
    case("too many members", base.zip_with(add={f"extra_{i:03d}.json": b"{}" for i in range(60)}), 422, "members")
    case("duplicate file names in two folders", base.zip_with(add={f"copy/{first}": base.files[first]}),
         422, "second file named")
    case("very long traversal member name", base.zip_with(add={"../" + "a" * 250 + ".json": b"{}"}), 422, "a" * 40)
    # --- members zipfile cannot read (each was a 500: raised in the extraction loop) -------------
    good = base.zip_with()
    crc = zipfile.ZipFile(io.BytesIO(good)).getinfo(first).CRC
    size = zipfile.ZipFile(io.BytesIO(good)).getinfo(first).file_size
    case("CRC mismatch", _patched(good, first, crc=crc ^ 0xFFFF), 422, first, "crc")
    case("declared size smaller than the data", _patched(good, first, size=size // 2), 422, first, "cannot be read")
    case("declared size larger than the data", _patched(good, first, size=size + 1000), 422, first, "cannot be read")
    case("encrypted flag", _patched(good, first, flags=0x1), 422, first, "encrypted")
    case("compression method 9 (deflate64)", _patched(good, first, method=9), 422, first, "compression method 9")
    case("compression method 99 (AES)", _patched(good, first, method=99), 422, first, "compression method 99")
    case("member name of 300 bytes", base.zip_with(add={"s" * 295 + ".json": base.files[first]}), 422,
         "s" * 40, "300 bytes")
    twin = first.replace("_", " ", 1)
    case("names that collide once sanitised", base.zip_with(add={twin: base.files[first]}), 422, first, twin)
    case("stored (uncompressed) member above the inflated limit",
         _zip([*base.files.items(), ("big.json", b" " * (9 * 1024 * 1024))], zipfile.ZIP_STORED), 413, "limit")

    # --- encodings and JSON syntax -------------------------------------------------------------
    raw = base.files[first]
    case("truncated JSON", base.zip_with({first: raw[: len(raw) // 2]}), 422, first)
    case("empty member", base.zip_with({first: b""}), 422, first)
    case("non-UTF-8 bytes", base.zip_with({first: raw.replace(b'"images"', b'"im\xe9ges"', 1)}), 422, first)
    case("UTF-16 encoded", base.zip_with({first: raw.decode().encode("utf-16")}), 422, first)
    case("binary garbage member", base.zip_with({first: bytes(range(256))}), 422, first)
    case("deeply nested arrays", base.zip_with({first: b"[" * 100_000 + b"]" * 100_000}), 422, first)
    case("top-level array", base.zip_with({first: b"[]"}), 422, first, "PoseTrack")
    case("top-level number", base.zip_with({first: b"42"}), 422, first, "PoseTrack")
    case("top-level null", base.zip_with({first: b"null"}), 422, first)
    case("empty object", base.zip_with({first: b"{}"}), 422, first, "PoseTrack")
    case("JSON with a trailing garbage", base.zip_with({first: raw + b"}}"}), 422, first)

    # --- wrong schema ----------------------------------------------------------------------------
    case("images missing", base.mutate(_delete(["images"])), 422, first, "images")
    case("annotations not a list", base.mutate(_set(["annotations"], {"a": 1})), 422, first, "annotations")
    case("images not a list", base.mutate(_set(["images"], "frames")), 422, first, "images")
    case("image without id", base.mutate(_delete(["images", 0, "id"])), 422, first, "images[0]")
    case("annotation not an object", base.mutate(_set(["annotations", 0], [1, 2, 3])), 422, first, "annotations[0]")
    case("keypoints missing", base.mutate(_delete(["annotations", 0, "keypoints"])), 422, first, "keypoints")
    case("keypoints null", base.mutate(_set(["annotations", 0, "keypoints"], None)), 422, first, "keypoints")
    case("keypoints too short", base.mutate(_set(["annotations", 0, "keypoints"], [1.0] * 48)), 422, first, "keypoints")
    case("keypoints as strings", base.mutate(_keypoint(0, "12.5")), 422, first, "keypoints")
    case("keypoint coordinate NaN", base.mutate(_keypoint(0, float("nan"))), 422, first, "non-finite")
    case("keypoint coordinate Infinity", base.mutate(_keypoint(1, float("inf"))), 422, first, "non-finite")
    case("keypoint coordinate 1e400 (overflows to inf)",
         base.zip_with({first: raw.replace(b'"keypoints": [', b'"keypoints": [1e400, ', 1)
                        .replace(b'"keypoints":[', b'"keypoints":[1e400,', 1)}), 422, first, "non-finite")
    case("keypoint coordinate 1e300 (huge)", base.mutate(_keypoint(0, 1e300)), 422, first, "keypoints")
    case("keypoint as a boolean", base.mutate(_keypoint(0, True)), 422, first, "keypoints")
    case("score as a boolean", base.mutate(_set(["annotations", 0, "scores", 2], False)), 422, first, "scores")
    case("scores wrong length", base.mutate(_set(["annotations", 0, "scores"], [0.5] * 3)), 422, first, "scores")
    case("score NaN", base.mutate(_set(["annotations", 0, "scores", 0], float("nan"))), 422, first, "non-finite")
    case("scores as a string", base.mutate(_set(["annotations", 0, "scores"], "high")), 422, first, "scores")
    case("track_id as a string", base.mutate(_set(["annotations", 0, "track_id"], "seven")), 422, first, "track_id")
    case("track_id fractional", base.mutate(_set(["annotations", 0, "track_id"], 1.5)), 422, first, "track_id")
    case("image_id of no image", base.mutate(_set(["annotations", 0, "image_id"], 123456789)), 422, first, "image_id")
    case("image_id as a list", base.mutate(_set(["annotations", 0, "image_id"], [image0])), 422, first, "image_id")
    case("image_id as an object", base.mutate(_set(["annotations", 0, "image_id"], {"id": image0})), 422, first,
         "image_id")
    case("track_id as a list", base.mutate(_set(["annotations", 0, "track_id"], [1, 2])), 422, first, "track_id")
    case("2017 annolist not a list", base.zip_with({first: b'{"annolist": 7}'}), 422, first, "annolist")

    # --- duplicate ids -----------------------------------------------------------------------------
    case("duplicate image ids", base.mutate(lambda d: d["images"].__setitem__(1, {**d["images"][1], "id": d["images"][0]["id"]})),
         422, first, "images[1]")

    def duplicate_track(d):
        twin = copy.deepcopy(d["annotations"][0])
        d["annotations"].append(twin)
    case("duplicate track id in one frame", base.mutate(duplicate_track), 422, first, "track")

    # --- sequences and frames ------------------------------------------------------------------------
    case("missing sequence", base.zip_with(drop=(second,)), 422, Path(second).stem)
    # Fewer frames listed than nframes says is real data (mmpose's PoseTrack18 files; issue 16.1):
    # evaluated like poseval does, the missing frames holding no predictions.
    case("frames dropped (fewer listed than nframes)", base.mutate(lambda d: {**d, "images": d["images"][:-5],
                                                                       "annotations": [a for a in d["annotations"] if a["image_id"] in {i["id"] for i in d["images"][:-5]}]}),
         202, "queued")
    case("wrong frame count (a frame added)",
         base.mutate(lambda d: d["images"].append({**d["images"][-1], "id": d["images"][-1]["id"] + 1000,
                                                   "frame_id": d["images"][-1]["frame_id"] + 1000,
                                                   "file_name": d["images"][-1]["file_name"].replace(".jpg", "x.jpg")})),
         422, first, "frame")
    case("10^6 people in one frame", base.zip_with({first: _many_people(doc0, 1_000_000)}), 422, "bytes uncompressed")
    case("two sequences in one merged json upload missing the third",
         json.dumps({"images": doc0["images"] + base.docs[second]["images"],
                     "annotations": doc0["annotations"] + base.docs[second]["annotations"],
                     "categories": doc0["categories"]}).encode(),
         422, Path(list(base.files)[2]).stem, filename="merged.json")

    # --- the method card -----------------------------------------------------------------------------
    case("empty method name", base.zip_with(), 422, "method_name", form={"method_name": "  "})
    case("javascript: paper url", base.zip_with(), 422, "paper_url", form={"paper_url": "javascript:alert(1)"})
    case("method name of 10k characters", base.zip_with(), 422, "method_name", form={"method_name": "m" * 10_000})
    case("baseline flag from a participant", base.zip_with(), 403, "admin", form={"is_baseline": "true"})
    case("public flag not a boolean", base.zip_with(), 422, "public", form={"public": "maybe"})
    case("NUL byte in the method name", base.zip_with(), 422, "method_name", "control character",
         form={"method_name": "m\x00"})
    case("bell character in the description", base.zip_with(), 422, "description", "\\x07",
         form={"description": "two\nlines\x07"})
    return cases
