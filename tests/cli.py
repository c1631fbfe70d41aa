"""Helpers for the command-line tests: run app.py in a subprocess, check one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_app(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``python app.py ARGS`` from the repository root, output captured (env: extra variables)."""
    return subprocess.run(
        [sys.executable, str(ROOT / "app.py"), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
        env=None if env is None else {**os.environ, **env},
    )


def assert_one_error_line(r: subprocess.CompletedProcess[str], message: str) -> None:
    """Exit 2, exactly one 'error:' line on stderr containing message, no traceback."""
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
