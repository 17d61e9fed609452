"""Shared fixtures: the repository, and the `indoor` command line the package is checked
against (built with cargo if it is not there yet)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def indoor_bin() -> Path:
    exe = ROOT / "target" / "release" / "indoor"
    if not exe.exists():
        subprocess.run(
            ["cargo", "build", "--release", "-p", "indoor-coordinator", "--bin", "indoor"],
            cwd=ROOT,
            check=True,
        )
    return exe


@pytest.fixture(scope="session")
def cli(indoor_bin: Path) -> Any:
    """Runs `indoor ARGS...`; returns its stdout (parsed if `--json` is among the args)."""

    def run(*args: str) -> Any:
        out = subprocess.run([str(indoor_bin), *args], cwd=ROOT, check=True, capture_output=True, text=True)
        return json.loads(out.stdout) if "--json" in args else out.stdout

    return run
