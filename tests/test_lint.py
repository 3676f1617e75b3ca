"""ruff (ruff.toml) and mypy (mypy.ini) report nothing; `make lint` runs this file.

Both tools come from requirements.txt, so `make test` (and CI) always runs them; the tests skip only where
someone runs pytest in an environment without them.
"""
from __future__ import annotations

import fnmatch
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# Files that were being rewritten elsewhere (the core worktree, other sessions) when the linters came in; the
# lead fixes what the tools report in them after merging, then deletes each entry. Never add to this list.
PENDING_LEAD: list[str] = []

MYPY_LINE = re.compile(r"^(?P<path>[^:\s]+\.py):\d+: (?P<kind>error|note): ")
MYPY_SUMMARY = re.compile(r"^Found (?P<errors>\d+) errors? in ")


def _tool(name: str) -> Path:
    path = BIN / name
    if not path.exists():
        pytest.skip(f"{name} is not installed in {BIN} (scripts/setup_env.sh installs it from requirements.txt)")
    return path


def _pending(path: str) -> bool:
    return any(fnmatch.fnmatch(path, pattern) for pattern in PENDING_LEAD)


def test_ruff_reports_nothing():
    command = [str(_tool("ruff")), "check", "--no-fix", "--output-format", "concise", "."]
    if PENDING_LEAD:
        command += ["--extend-exclude", ",".join(PENDING_LEAD)]
    out = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{' '.join(command)}\n{out.stdout}{out.stderr}"


def test_mypy_reports_nothing():
    command = [str(_tool("mypy"))]   # mypy.ini names the package and the settings
    for pattern in PENDING_LEAD:
        command += ["--exclude", fnmatch.translate(pattern)]
    out = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.returncode in (0, 1), f"{' '.join(command)} failed to run:\n{out.stdout}{out.stderr}"
    # --exclude only skips files when looking for them: a pending module that another one imports is still
    # checked, so its lines are dropped here.
    parsed = [(m["path"], m["kind"], line) for line in out.stdout.splitlines() if (m := MYPY_LINE.match(line))]
    kept = [(kind, line) for path, kind, line in parsed if not _pending(path)]
    errors = [line for kind, line in kept if kind == "error"]
    assert not errors, f"{' '.join(command)}\n" + "\n".join(line for _, line in kept)
    # Every error was one of the lines above (so none escaped the filter unseen).
    summary = [int(m["errors"]) for line in out.stdout.splitlines() if (m := MYPY_SUMMARY.match(line))]
    assert out.returncode == 0 or summary == [sum(kind == "error" for _, kind, _ in parsed)], out.stdout + out.stderr
