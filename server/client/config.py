"""Where ``posetrack-submit`` keeps the server URL and API token, and where it caches val GT.

Credentials: ``$XDG_CONFIG_HOME/posetrack-bench/credentials.json`` (``~/.config`` without it),
``{"default_url": URL, "tokens": {URL: TOKEN}}``, written with mode 0600 in a 0700 folder
(the token is a password). ``POSETRACK_URL`` / ``POSETRACK_TOKEN`` override the file, for CI
jobs that get the token from a secret store. GT cache: ``$XDG_CACHE_HOME/posetrack-bench/gt``.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

URL_ENV, TOKEN_ENV = "POSETRACK_URL", "POSETRACK_TOKEN"
APP = "posetrack-bench"


def _xdg(variable: str, fallback: str) -> Path:
    value = os.environ.get(variable, "")
    # The XDG spec: a relative path in these variables is invalid and must be ignored.
    return Path(value) if value and os.path.isabs(value) else Path.home() / fallback


def config_dir() -> Path:
    return _xdg("XDG_CONFIG_HOME", ".config") / APP


def credentials_path() -> Path:
    return config_dir() / "credentials.json"


def gt_cache_dir() -> Path:
    return _xdg("XDG_CACHE_HOME", ".cache") / APP / "gt"


def normalise_url(url: str) -> str:
    url = url.strip().rstrip("/")
    if "://" not in url:
        url = "http://" + url
    return url


def _read() -> dict:
    path = credentials_path()
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: unreadable credentials file ({exc}); delete it and run `posetrack-submit login URL`") from exc
    return data if isinstance(data, dict) else {}


def _write(data: dict) -> Path:
    """Atomic replace; the temporary file is created 0600, so the token is never world-readable."""
    path = credentials_path()
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=".credentials-")  # mode 0600
    try:
        with os.fdopen(handle, "w") as out:
            json.dump(data, out, indent=2)
            out.write("\n")
        os.chmod(temporary, 0o600)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


class ConfigError(Exception):
    pass


@dataclass(frozen=True)
class Credentials:
    url: str | None
    token: str | None
    url_source: str  # where the URL came from, for messages: option, env, file
    token_source: str


def resolve(url_option: str | None = None) -> Credentials:
    """The server and token to use: ``--url``, else ``POSETRACK_URL``, else the last login; the
    token from ``POSETRACK_TOKEN``, else the one stored for that URL."""
    data = _read()
    if url_option:
        url, url_source = normalise_url(url_option), "--url"
    elif os.environ.get(URL_ENV):
        url, url_source = normalise_url(os.environ[URL_ENV]), URL_ENV
    else:
        url, url_source = data.get("default_url"), str(credentials_path())
    if os.environ.get(TOKEN_ENV):
        token, token_source = os.environ[TOKEN_ENV].strip(), TOKEN_ENV
    else:
        token, token_source = (data.get("tokens") or {}).get(url) if url else None, str(credentials_path())
    return Credentials(url, token, url_source, token_source)


def store(url: str, token: str) -> Path:
    data = _read()
    data.setdefault("tokens", {})[url] = token
    data["default_url"] = url
    return _write(data)


def forget(url: str) -> bool:
    data = _read()
    removed = (data.get("tokens") or {}).pop(url, None) is not None
    if data.get("default_url") == url:
        data.pop("default_url")
    if removed or credentials_path().exists():
        _write(data)
    return removed
