"""The README's commands work as pasted into a fresh shell after the two set-up commands.

Every fenced ``bash`` block of README.md is read. The PATH block (the one that puts ``.venv/bin``
on the PATH) is run first in a shell that has nothing but the system PATH; each block is then run
after it in a fresh ``bash -eo pipefail`` in the repository root, and must exit 0. A block preceded
by ``<!-- not run by tests/test_readme.py: REASON -->`` (a server that does not stop, runs of
minutes) is not run, but each ``posetrack-*`` command in it must name an existing subcommand, only
options its ``--help`` lists, and every option that ``--help`` marks ``[required]``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
SKIP = re.compile(r"<!-- not run by tests/test_readme\.py: (.+?) -->")
FENCE = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)
PROGRAMS = ("posetrack-eval", "posetrack-baselines", "posetrack-server")
SYSTEM_PATH = "/usr/local/bin:/usr/bin:/bin"


def bash_blocks() -> list[tuple[int, str, str | None]]:
    """(line, code, reason not run or None) of every ```bash block."""
    text = README.read_text()
    out = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        skip = SKIP.fullmatch(before.strip())
        out.append((text.count("\n", 0, m.start()) + 1, m.group(1), skip.group(1) if skip else None))
    return out


def path_block() -> str:
    blocks = [code for _, code, _ in bash_blocks() if ".venv/bin" in code and "PATH" in code]
    assert len(blocks) == 1, "README.md: expected exactly one bash block that puts .venv/bin on the PATH"
    return blocks[0]


def fresh_shell(script: str, tmp_path: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {"PATH": SYSTEM_PATH, "HOME": str(tmp_path), "LANG": "C.UTF-8", "TMPDIR": str(tmp_path)}
    for keep in ("NUMBA_CACHE_DIR", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        if keep in os.environ:
            env[keep] = os.environ[keep]
    return subprocess.run(["bash", "-eo", "pipefail", "-c", script], cwd=ROOT, env=env, text=True,
                          capture_output=True, timeout=timeout)


def test_readme_states_the_path_once_and_it_finds_the_commands(tmp_path):
    script = path_block() + "\n" + "\n".join(f"command -v {p}" for p in PROGRAMS)
    done = fresh_shell(script, tmp_path)
    assert done.returncode == 0, done.stderr
    assert all(line.startswith(str(ROOT / ".venv" / "bin")) for line in done.stdout.split())
    # ... and without it, the README's commands would not be found: the test runs a bare PATH.
    assert fresh_shell("command -v posetrack-eval", tmp_path).returncode != 0


RUN = [(line, code) for line, code, reason in bash_blocks() if reason is None and code != path_block()]


@pytest.mark.parametrize("line,code", RUN, ids=[f"README.md:{line}" for line, _ in RUN])
def test_readme_block_runs(line, code, tmp_path):
    done = fresh_shell(path_block() + "\n" + code, tmp_path)
    assert done.returncode == 0, f"README.md:{line}: exit {done.returncode}\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"


def _commands(code: str) -> list[list[str]]:
    """Each posetrack-* command line of a block as tokens (comments and continuations handled)."""
    joined = code.replace("\\\n", " ")
    out = []
    for raw in joined.splitlines():
        tokens = shlex.split(raw, comments=True)
        if tokens and tokens[0] in PROGRAMS:
            out.append(tokens)
    return out


_HELP_CACHE: dict[tuple[str, str], str] = {}


def _help(tmp_path: Path, program: str, sub: str) -> str:
    if (program, sub) not in _HELP_CACHE:
        done = fresh_shell(path_block() + f"\n{program} {sub} --help", tmp_path)
        assert done.returncode == 0, f"{program} {sub} --help: {done.stderr}"
        _HELP_CACHE[program, sub] = done.stdout
    return _HELP_CACHE[program, sub]


def _options(help_text: str) -> tuple[set[str], set[str]]:
    """(every option, the required ones) listed by a click --help."""
    names, required = set(), set()
    entry: list[str] = []
    for line in help_text.splitlines():
        opts = re.match(r"\s+(-[-\w]+(?:[ ,/]+-[-\w]+)*)", line)
        if opts:
            entry = re.findall(r"-{1,2}[\w][-\w]*", opts.group(1))
            names.update(entry)
        if "[required]" in line and entry:
            required.add(max(entry, key=len))
    return names, required


CHECKED = [(line, cmd) for line, code, _ in bash_blocks() for cmd in _commands(code)]


@pytest.mark.parametrize("line,cmd", CHECKED, ids=[f"README.md:{line}:{' '.join(c[:2])}" for line, c in CHECKED])
def test_readme_command_uses_existing_options(line, cmd, tmp_path):
    program, sub = cmd[0], cmd[1]
    names, required = _options(_help(tmp_path, program, sub))
    used = {t.split("=", 1)[0] for t in cmd[2:] if t.startswith("-")}
    assert used <= names, f"README.md:{line}: {program} {sub} has no option(s) {sorted(used - names)}"
    assert required <= used, f"README.md:{line}: {program} {sub} lacks required {sorted(required - used)}"


def test_option_check_catches_a_missing_required_option(tmp_path):
    _, required = _options(_help(tmp_path, "posetrack-baselines", "synth"))
    assert "--out" in required


def test_readme_has_runnable_blocks():
    assert len(RUN) >= 1 and len(CHECKED) >= 5
