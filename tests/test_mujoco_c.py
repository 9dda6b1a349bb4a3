"""Issue 23 (part): MuJoCo's C API from the compiled stages, checked before use, with its fallback."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjforce.compiled import mujoco_c
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world.model import load_robot


@pytest.fixture
def c_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """The C path asked for (it is not the default: mjforce/compiled/mujoco_c.py)."""
    monkeypatch.setenv(mujoco_c.ENV, "1")


def test_the_c_api_binds_and_gives_the_bindings_bits(c_path: None) -> None:
    """The wheel's library is the package's version, its header declares what is bound, and a
    forward and two steps through it give the Python bindings' state to the bit."""
    api, why = mujoco_c.bind()
    assert api is not None, why
    robot = load_robot("paper")
    d = mujoco.MjData(robot.mj)
    d.qpos[:] = [0.3, 1.2]
    mujoco.mj_forward(robot.mj, d)
    assert mujoco_c.self_test(api, robot.mj, d) == ""


def test_a_changed_declaration_is_caught(tmp_path: Path) -> None:
    header = Path(mujoco.__file__).parent / "include" / "mujoco" / "mujoco.h"
    assert mujoco_c.header_mismatches(header) == []
    changed = tmp_path / "mujoco.h"
    old, new = (
        "MJAPI void mj_step2(const mjModel* m, mjData* d);",
        "MJAPI int mj_step2(const mjModel* m, mjData* d, int n);",
    )
    changed.write_text(header.read_text().replace(old, new))
    assert mujoco_c.header_mismatches(changed) == ["mj_step2: MJAPI int mj_step2(const mjModel* m, mjData* d, int n);"]


@pytest.mark.parametrize(
    ("name", "sets"),
    [("paper-levant", []), ("realistic-levant", ["actuators.bandwidth_hz=300.0"]), ("ur5-sphere-gpi", [])],
)
def test_the_c_path_and_the_bindings_give_the_same_bits(
    name: str, sets: list[str], monkeypatch: pytest.MonkeyPatch, c_path: None
) -> None:
    """Every stage that calls MuJoCo, through its C API or through the Python bindings (the
    fallback), at the paper rate, at 1 kHz with realistic sensors and a lagging, delayed motor
    (its torque changed at every physics step), and on the UR5: the same series, bit for bit
    (the other built-ins: tests/test_fast_path.py, whose both paths take the C API)."""
    short = ["simulation.duration_s=0.2", *sets]
    sim = build(load(name, short))
    c_run = sim.run()
    assert not [w for w in c_run.warnings if "C API" in w] and mujoco_c.api()[0] is not None
    monkeypatch.setenv(mujoco_c.ENV, "0")
    py_run = build(load(name, short)).run()
    assert c_run.status == py_run.status == "ok"
    for key, x in c_run.series.items():
        assert np.array_equal(x, py_run.series[key], equal_nan=True), key


def test_a_failed_self_test_falls_back_with_one_warning(monkeypatch: pytest.MonkeyPatch, c_path: None) -> None:
    """A C path that disagrees with the bindings is not used: the run takes the bindings, says
    why once, and gives their results."""
    monkeypatch.setattr(mujoco_c, "self_test", lambda api, m, d: "d.qpos differs (forced)")
    r = build(load("paper-levant-1khz", ["simulation.duration_s=0.1"])).run()
    said = [w for w in r.warnings if "C API" in w]
    assert said == ["MuJoCo's C API not used (d.qpos differs (forced)): the Python bindings instead"]
    monkeypatch.setattr(mujoco_c, "self_test", lambda api, m, d: "")
    again = build(load("paper-levant-1khz", ["simulation.duration_s=0.1"])).run()
    for key, x in r.series.items():
        assert np.array_equal(x, again.series[key], equal_nan=True), key


def test_it_is_off_unless_asked_for_and_then_says_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(mujoco_c.ENV, raising=False)
    assert mujoco_c.bind() == (None, mujoco_c.OFF)
    r = build(load("paper-levant-1khz", ["simulation.duration_s=0.05"])).run()
    assert not [w for w in r.warnings if "C API" in w]
