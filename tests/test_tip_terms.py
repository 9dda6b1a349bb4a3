"""A task-space law's J, tip, g and H from one Pinocchio call (mjforce.world.tip_terms) against
Pinocchio's own four calls, on every robot mjforce runs, with the plugins' model's errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mjforce
from mjforce.compiled.signals import KIN, TIP_TERMS, Layout
from mjforce.scenario.build import build
from mjforce.world import tip_terms

XARM7 = {"robot.name": "xarm7", "robot.tool_link": "link7", "robot.tool_offset": [0.0, 0.0, 0.1],
         "task.q_guess": [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0]}  # fmt: skip
ROBOTS = {
    "planar arm": ("paper-levant", {}),
    "UR5": ("ur5-sphere-levant", {}),
    "Panda": ("panda-sphere-levant", {}),
    "xArm7": ("panda-sphere-levant", XARM7),
    "planar arm, model error": ("paper-levant", {"model_error.mass_scale": [1.3, 0.8],
                                                 "model_error.com_offset_m": [0.01, -0.02, 0.0]}),
    "UR5, payload": ("ur5-sphere-levant", {"model_error.payload_kg": 0.5, "model_error.inertia_scale": [1.2] * 6}),
}  # fmt: skip


def _assembled(dyn, q: np.ndarray, d: int, want_H: bool = True) -> tuple[np.ndarray, ...]:
    n = dyn.n
    J, tip, g, H = np.empty((d, n)), np.empty(d), np.empty(n), np.full((n, n), np.nan)
    tip_terms.assemble(tip_terms.kinematics(dyn, q), tip_terms.constants(dyn, want_H), J, tip, g, H, np.empty(12 * n))
    return J, tip, g, H


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.allclose(a, b, rtol=0.0, atol=1e-13 * max(1.0, float(np.abs(b).max()))))


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_assembled_terms_are_pinocchio_s_to_rounding(robot: str) -> None:
    name, sets = ROBOTS[robot]
    sim = build(mjforce.load(name, set=sets))
    dyn, d = sim.robot.dynamics, sim.dim
    model, data = dyn.model, dyn.model.createData()
    tip = model.getFrameId(dyn.tip_frame)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, dyn.n)
        J, x, g, H = _assembled(dyn, q, d)
        assert _close(J, pin.computeFrameJacobian(model, data, q, tip, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:d])
        assert _close(x, dyn.tip_position(q)[:d])
        assert _close(g, dyn.gravity(q))
        assert _close(H, dyn.mass_matrix(q))


def test_h_is_left_alone_unless_asked_for() -> None:
    """Only the operational-space law pays for H."""
    dyn = build(mjforce.load("ur5-sphere-levant")).robot.dynamics
    _, _, _, H = _assembled(dyn, np.full(dyn.n, 0.3), 3, want_H=False)
    assert np.isnan(H).all()


def test_the_kinematics_are_a_view_of_pinocchio_s_placements_and_fill_the_signals() -> None:
    """The loop reads them where Pinocchio writes them (no copy that would stay behind)."""
    sim = build(mjforce.load("ur5-sphere-levant"))
    dyn, n = sim.robot.dynamics, sim.robot.dynamics.n
    view = tip_terms.views(dyn)
    layout = Layout(n, sim.dim)
    assert view.size == tip_terms.size(n) == layout.sizes[KIN]
    assert layout.sizes[TIP_TERMS] == tip_terms.terms_size(n, sim.dim)
    assert tip_terms.constants(dyn, True).size == tip_terms.constants_size(n)
    q = np.linspace(-1.0, 1.0, n)
    tip_terms.compute(dyn, q)
    first = view.copy()
    assert np.array_equal(first[-3:], dyn.data.oMi[n].translation)
    tip_terms.compute(dyn, -q)
    assert not np.allclose(first, view)  # moved with Pinocchio's data
    assert np.array_equal(view, tip_terms.kinematics(dyn, -q))


def test_a_joint_that_is_no_hinge_is_refused() -> None:
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slide")
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ValueError, match="not a hinge"):
        tip_terms.constants(mjforce.plugins.Dynamics(model, "tip"), False)


@pytest.mark.parametrize("law", ["impedance", "admittance", "parallel", "osc-hybrid", "explicit-force"])
def test_a_task_space_law_asks_pinocchio_for_one_call(law: str) -> None:
    """J, the tip, g (and the operational-space law's H) from the kinematics, not four calls."""
    sim = build(mjforce.load("paper-levant", set={"controller.name": law, "controller.params": {}}))
    assert sim.controller.kernel().terms == {"kinematics"}
    assert type(sim.controller).needs_H == (law == "osc-hybrid")
