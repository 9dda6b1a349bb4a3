"""Issue 22 (part): ``mjforce leaderboard``: every entry's space file is a valid tuning under
every condition, and a small leaderboard is written, read back and tabulated."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mjforce.cli import main
from mjforce.study import leaderboard as lb
from mjforce.study import tune


@pytest.mark.parametrize("condition", list(lb.CONDITIONS))
def test_every_entry_is_a_valid_space_under_every_condition(tmp_path: Path, condition: str) -> None:
    """Checked as ``mjforce tune`` checks a space file: the scenario built at both ends of every
    range, at each choice and on the held-out path."""
    for name, entry in lb.ENTRIES.items():
        space = tmp_path / f"{name}.toml"
        space.write_text(lb.space_toml(lb.CONDITIONS[condition], entry))
        sp = tune.load(space)
        assert sp.scenario == lb.CONDITIONS[condition].scenario and sp.trials == lb.CONDITIONS[condition].trials
        assert (
            len(sp.validate) == 1
            and sp.require_targets
            and sp.fixed["estimator.name"] == name.split("+")[0].removesuffix("-current")
        )
        sample = sp.scenario_for({})["estimator.params"].get("sample")
        assert sample == ("current" if name.endswith("-current") else None)


def test_a_small_leaderboard_is_written_and_read_back(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lb"
    args = ["leaderboard", "--conditions", "1khz", "--entries", "finite-difference", "--trials", "2",
            "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    with open(out / "leaderboard.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["condition"], r["entry"]) for r in rows] == [("1khz", "finite-difference")]
    assert float(rows[0]["objective_tuned"]) > 0 and float(rows[0]["objective_held_out"]) > 0
    assert rows[0]["trials"] == "2"
    md = (out / "leaderboard.md").read_text()
    assert "| finite-difference | current |" in md and "## 1khz" in md and "| entry | sample | 1khz |" in md
    assert rows[0]["sample"] == "current"  # finite differences use q(t_k)
    trials = out / "1khz" / "finite-difference" / "tune" / "trials.csv"
    before = trials.stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 0  # again: read back, not tuned again
    assert "read back" in capsys.readouterr().out and trials.stat().st_mtime_ns == before


def test_an_unknown_condition_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["leaderboard", "--conditions", "1khz,moon", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjforce: error: --conditions: unknown condition 'moon'; known: ideal-0.1ms")
    assert "\n" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("condition", list(lb.CONDITIONS))
def test_every_controller_board_entry_is_a_valid_space_under_every_condition(tmp_path: Path, condition: str) -> None:
    """Issue 33: each law with each sensing, its own gains' ranges (a decade about the robot's
    defaults) checked as ``mjforce tune`` checks a space file."""
    for name, entry in lb.CONTROLLER_ENTRIES.items():
        space = tmp_path / f"{name}.toml"
        space.write_text(lb.space_toml(lb.CONDITIONS[condition], entry))
        sp = tune.load(space)
        law, sensing = name.split("+")
        assert sp.fixed["controller.name"] == law and sp.fixed["estimator.name"] == sensing
        keys = [p.key for p in sp.params]
        tuned = {k.removeprefix("controller.params.") for k in keys if k.startswith("controller.params.")}
        assert tuned and tuned == {k.removeprefix("controller.params.") for k in lb.law_gains(law, lb.CONDITIONS[
            condition].robot)}  # fmt: skip


def test_a_small_controller_board_is_written(tmp_path: Path) -> None:
    out = tmp_path / "cb"
    args = ["leaderboard", "--rank", "controllers", "--conditions", "1khz", "--entries", "explicit-force+levant",
            "--trials", "2", "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    with open(out / "leaderboard.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["condition"], r["entry"]) for r in rows] == [("1khz", "explicit-force+levant")]
    assert (out / "leaderboard.md").read_text().startswith("# mjforce controller board")
