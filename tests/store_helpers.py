"""An S3-compatible object store for tests: moto's real HTTP server (``moto.server.ThreadedMotoServer``)
on a free loopback port, with a fresh bucket. Clients reach it over HTTP like any S3 endpoint
(``POSETRACK_S3_ENDPOINT_URL``); nothing is patched in-process."""

from __future__ import annotations

import uuid
from contextlib import contextmanager
from dataclasses import dataclass

import pytest

# Credentials moto accepts (any); a region; no shared config files of the machine's user.
S3_ENV = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1",
          "AWS_CONFIG_FILE": "/nonexistent", "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent"}


@dataclass(frozen=True)
class S3Endpoint:
    endpoint_url: str
    bucket: str

    def url(self, prefix: str = "posetrack") -> str:
        return f"s3://{self.bucket}/{prefix}"

    def client(self):
        import boto3

        return boto3.client("s3", endpoint_url=self.endpoint_url, aws_access_key_id=S3_ENV["AWS_ACCESS_KEY_ID"],
                            aws_secret_access_key=S3_ENV["AWS_SECRET_ACCESS_KEY"], region_name=S3_ENV["AWS_DEFAULT_REGION"])

    def keys(self, prefix: str = "") -> list[str]:
        pages = self.client().get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix)
        return sorted(item["Key"] for page in pages for item in page.get("Contents", []))


@contextmanager
def moto_s3(monkeypatch=None):
    """Yield an :class:`S3Endpoint` with an empty bucket; ``monkeypatch`` also sets the AWS
    variables for this process (subprocesses get them from :data:`S3_ENV`)."""
    try:
        from moto.server import ThreadedMotoServer
    except ImportError as exc:  # the test extra has moto[server]
        pytest.skip(f"moto[server] is not installed ({exc})")
    if monkeypatch is not None:
        for key, value in S3_ENV.items():
            monkeypatch.setenv(key, value)
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    endpoint = S3Endpoint(f"http://{host}:{port}", f"bucket-{uuid.uuid4().hex[:8]}")
    try:
        endpoint.client().create_bucket(Bucket=endpoint.bucket)
        yield endpoint
    finally:
        server.stop()
