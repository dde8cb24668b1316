"""The load benchmark as a CI check of behaviour, not speed: ``bench/load.py --short`` (50
concurrent uploads while leaderboards are requested at 200/s, Celery deployment on loopback)
must evaluate every upload and answer no request with an error. No latency is asserted; the
figures are printed by the benchmark (docs/reliability.md). ``POSETRACK_SOAK=1`` runs the full
60 s variant instead."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from server_helpers import REPO_ROOT, postgres_reachable, redis_reachable

pytestmark = pytest.mark.services


def test_every_upload_under_load_is_evaluated_without_errors(tmp_path):
    for reason in (postgres_reachable(), redis_reachable()):
        if reason:
            pytest.skip(reason)
    out = tmp_path / "load.json"
    variant = [] if os.environ.get("POSETRACK_SOAK") == "1" else ["--short"]
    done = subprocess.run([sys.executable, "bench/load.py", *variant, "--json", str(out)], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=900)
    assert out.exists(), done.stdout + done.stderr
    figures = json.loads(out.read_text())
    assert (figures["uploads_accepted"], figures["uploads_finished"]) == (50, 50), figures
    assert figures["upload_statuses"] == [202]
    assert figures["board_errors"] == 0 and figures["board_requests"] == (200 * (60 if not variant else 20))
    assert done.returncode == 0, done.stdout + done.stderr
