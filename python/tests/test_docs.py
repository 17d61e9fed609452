"""docs/python.md runs as it is: every python block, in order, in one namespace, in a folder
holding the store of the README's first command (`indoor run`, configs/quick.toml; fewer
seeds, for time)."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT


def blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_walk_through_runs(indoor_bin: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code = blocks((ROOT / "docs" / "python.md").read_text())
    assert len(code) >= 8
    store = tmp_path / "runs" / "quick.sqlite"
    subprocess.run(
        [str(indoor_bin), "run", str(ROOT / "configs" / "quick.toml"), "--workers", "1", "--no-report",
         "--set", f"store={store}", "--set", "seeds=5"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for i, block in enumerate(code):
        try:
            exec(compile(block, f"docs/python.md block {i + 1}", "exec"), namespace)
        except Exception as e:  # name the block that failed
            raise AssertionError(f"docs/python.md block {i + 1} failed: {e!r}\n{block}") from e
    assert (tmp_path / "curves.png").stat().st_size > 1000
    assert os.path.exists(store)
