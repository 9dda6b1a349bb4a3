"""Issue 2: a bad model file fails with one clear line naming the file and what is missing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mjforce.errors import InputError
from mjforce.world.model import PAPER_MODEL, load_mjcf


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = PAPER_MODEL.read_text()
    assert old in text
    p = tmp_path / "variant.xml"
    p.write_text(text.replace(old, new))
    return p


def test_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nope.xml"
    with pytest.raises(InputError, match=r"nope\.xml: model file not found"):
        load_mjcf(p)


def test_missing_tip_site(tmp_path: Path) -> None:
    p = _variant(tmp_path, '<site name="tip"', '<site name="not_the_tip"')
    with pytest.raises(InputError, match=r"variant\.xml: no site named 'tip'"):
        load_mjcf(p)


def test_missing_surface(tmp_path: Path) -> None:
    p = _variant(tmp_path, 'name="surface"', 'name="floor"').read_text()
    p2 = tmp_path / "nosurf.xml"
    p2.write_text(p.replace('geom1="surface"', 'geom1="floor"'))
    with pytest.raises(InputError, match=r"nosurf\.xml: no geom named 'surface'"):
        load_mjcf(p2)


def test_unparsable_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.xml"
    p.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(InputError, match=r"broken\.xml: MuJoCo cannot read it"):
        load_mjcf(p)


@pytest.mark.parametrize("case", ["missing", "no_tip"])
def test_cli_reports_one_line_and_exits_2(tmp_path: Path, case: str) -> None:
    if case == "missing":
        p = tmp_path / "nope.xml"
    else:
        p = _variant(tmp_path, '<site name="tip"', '<site name="x"')
    r = subprocess.run([sys.executable, "-m", "mjforce", "validate-model", str(p)], capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(p) in lines[0]
    assert "Traceback" not in r.stderr


def test_cli_validate_model_passes() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "mjforce", "validate-model", "paper", "ur5"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "largest disagreement" in r.stdout and "ok" in r.stdout


def test_validation_catches_a_disagreement(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """A MuJoCo model whose link 2 is 1 % heavier than Pinocchio's: the check fails, the CLI exits 1."""
    from mjforce.cli import main
    from mjforce.world import model
    from mjforce.world.validate import compare

    def heavier(name: str | None = None) -> model.Robot:
        robot = model.load_mjcf(PAPER_MODEL)
        robot.mj.body_mass[2] *= 1.01
        return robot

    a = compare(heavier(), states=20)
    assert not a.ok() and a.H > 1e-4 and a.jacobian <= 1e-9  # the kinematics still agree
    monkeypatch.setattr(model, "load_robot", heavier)
    assert main(["validate-model", "paper", "--states", "20"]) == 1
    assert "FAIL" in capsys.readouterr().out
