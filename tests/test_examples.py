"""Issue 21 (part): the examples (jupytext percent-format scripts) run as written, shortened
with MJFORCE_EXAMPLE_SECONDS."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize(
    ("script", "says"),
    [
        ("paper_table.py", "paper-levant"),
        ("my_study.py", "map:"),
        ("custom_plugin.py", "smoothed-difference"),
        ("ur5_sphere.py", "tip distance from the sphere's centre"),
    ],
)
def test_an_example_runs(tmp_path: Path, script: str, says: str) -> None:
    text = (EXAMPLES / script).read_text()
    assert text.startswith("# %% [markdown]")  # opens as a notebook (jupytext's percent format)
    env = {**os.environ, "MJFORCE_EXAMPLE_SECONDS": "0.3", "TMPDIR": str(tmp_path)}
    r = subprocess.run([sys.executable, str(EXAMPLES / script)], env=env, capture_output=True, text=True,
                       timeout=60, cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert says in r.stdout
