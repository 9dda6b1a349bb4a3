"""Issue 23: MuJoCo's C API from the compiled stages, whole steps in one call, and the fallbacks.

The three paths (Python, the fast path through the bindings, whole steps) on every built-in,
with sensors, actuators, divergence and interruption: tests/test_fast_path.py."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest
from helpers import assert_same_bits, both_paths

from mjforce.compiled import mujoco_c
from mjforce.engine.stages import Stages
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world.model import load_robot


def test_the_c_api_binds_and_gives_the_bindings_bits() -> None:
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
def test_whole_steps_and_the_bindings_give_the_same_bits(name: str, sets: list[str]) -> None:
    """At the paper rate, at 1 kHz with realistic sensors and a lagging, delayed motor (its
    torque changed at every physics step, inside the whole step), and on the UR5."""
    bindings, whole = both_paths(name, ["simulation.duration_s=0.2", *sets], loops=("bindings", "fast"))
    assert whole.whole_steps and not bindings.whole_steps
    assert not [w for w in whole.warnings if "C API" in w]
    assert whole.status == "ok"
    assert_same_bits(whole, bindings)


def test_a_failed_self_test_falls_back_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """A C path that disagrees with the bindings is not used: the run takes the bindings, says
    why once, and gives their results."""
    monkeypatch.setattr(mujoco_c, "self_test", lambda api, m, d: "d.qpos differs (forced)")
    r = build(load("paper-levant-1khz", ["simulation.duration_s=0.1"])).run()
    said = [w for w in r.warnings if "C API" in w]
    assert said == ["MuJoCo's C API not used (d.qpos differs (forced)): the Python bindings instead"]
    assert not r.whole_steps
    monkeypatch.undo()
    again = build(load("paper-levant-1khz", ["simulation.duration_s=0.1"])).run()
    assert again.whole_steps
    assert_same_bits(r, again)


def test_it_is_off_with_the_switch_and_then_says_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(mujoco_c.ENV, "0")
    assert mujoco_c.bind() == (None, mujoco_c.OFF)
    r = build(load("paper-levant-1khz", ["simulation.duration_s=0.05"])).run()
    assert not [w for w in r.warnings if "C API" in w] and not r.whole_steps and r.fast_path


_SMALL = """<mujoco><option cone="elliptic"/><size memory="{}"/><worldbody>
<geom type="plane" size="1 1 .1" condim="6"/>
<body pos="0 0 .04"><freejoint/><geom type="box" size=".05 .05 .05" condim="6"/></body>
</worldbody></mujoco>"""


def _too_small() -> mujoco.MjModel:
    """A box on a plane with the least memory it compiles with, too little for its contact:
    MuJoCo's own steps raise FatalError (stack overflow)."""
    for size in range(2000, 40000, 250):
        try:
            m = mujoco.MjModel.from_xml_string(_SMALL.format(size))
        except ValueError:  # too small to compile
            continue
        try:
            mujoco.mj_step(m, mujoco.MjData(m), 3)
        except mujoco.FatalError:
            return m
    raise AssertionError("no memory size between compiling and stepping found")


@pytest.mark.filterwarnings("ignore::mjforce.engine.mujoco_warnings.MuJoCoWarning")  # the arena full, on the way
def test_a_model_whose_memory_is_too_small_never_reaches_the_c_path() -> None:
    """MuJoCo's engine error (out of memory) cannot come back through compiled code, so the
    self-test steps through the bindings first: the error is theirs (FatalError), the C path is
    not taken, and this process is still here to check it."""
    m = _too_small()
    api, _ = mujoco_c.api()
    assert api is not None
    assert mujoco_c.self_test(api, m, mujoco.MjData(m)).startswith("MuJoCo's own steps failed: mj_stackAlloc")


def test_the_memory_guard_goes_on_through_the_bindings(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past MEMORY_SHARE of MuJoCo's memory (forced here at the fourth look), the run goes on
    through the bindings, says so once, and gives the same bits."""
    calls = {"n": 0}

    def memory_ok(d) -> bool:
        calls["n"] += 1
        return calls["n"] < 4

    sets = ["simulation.duration_s=0.1"]
    plain = build(load("paper-gpi", sets)).run()
    monkeypatch.setattr(mujoco_c, "memory_ok", memory_ok)
    guarded = build(load("paper-gpi", sets)).run()
    said = [w for w in guarded.warnings if "C API" in w]
    # the self-test's look, then steps 0, 50: the fourth look is at step 100 (t = 0.01 s)
    assert said == ["MuJoCo's C API left at t = 0.0100 s: MuJoCo's memory more than 25% used; the Python "
                    "bindings from then on"]  # fmt: skip
    assert guarded.whole_steps and plain.whole_steps
    assert_same_bits(guarded, plain)


def test_a_failure_within_whole_steps_names_its_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pinocchio's terms are computed between whole steps (in Python): a failure there at step
    1234 ends the run at that step, what was recorded kept, the same on both fast paths."""
    make = Stages._terms_function

    def failing(self):
        terms_at = make(self)

        def at(k: int):
            if k == 1234:
                raise FloatingPointError("Pinocchio failed (forced)")
            return terms_at(k)

        return at

    monkeypatch.setattr(Stages, "_terms_function", failing)
    bindings, whole = both_paths("paper-gpi", ["simulation.duration_s=0.2"], loops=("bindings", "fast"))
    assert whole.whole_steps
    assert whole.status == "failed" and whole.reason == "FloatingPointError at t = 0.1234 s: Pinocchio failed (forced)"
    assert whole.t_end_s == pytest.approx(0.1233)
    assert_same_bits(whole, bindings)


def test_a_mujoco_warning_inside_a_whole_step_ends_the_run_as_through_the_bindings() -> None:
    """A torque MuJoCo refuses (1e200 N m, finite: the compiled checks pass it on) is met inside
    the whole step's physics: MuJoCo's warning handler (Python) is called from the compiled
    call, the run lists the warning and, at the next step Python looks at, ends as through
    the bindings, same bits."""
    from mjforce.engine.mujoco_warnings import MuJoCoWarning

    sets = ["simulation.duration_s=0.2", "controller.params.Kp=1e200"]
    with pytest.warns(MuJoCoWarning, match="huge value in CTRL"):
        (whole,) = both_paths("paper-levant-1khz", sets, loops=("fast",))
    with pytest.warns(MuJoCoWarning, match="huge value in CTRL"):
        (bindings,) = both_paths("paper-levant-1khz", sets, loops=("bindings",))
    assert whole.whole_steps
    assert whole.status == "diverged" and "mjWARN_BADCTRL" in whole.reason
    assert_same_bits(whole, bindings)
