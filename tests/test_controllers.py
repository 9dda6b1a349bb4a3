"""Issue 4: the hybrid law's pieces, eqs. (29)-(34), and the PD law."""

from __future__ import annotations

import numpy as np
import pytest

from mjforce.controllers.hybrid import HybridConfig, HybridController
from mjforce.controllers.pd import JointPD, PDConfig
from mjforce.plugins import registry
from mjforce.plugins.controller import ControlInput, ControllerContext, Reference
from mjforce.world.model import Robot


def test_built_ins_are_registered() -> None:
    assert {"hybrid", "pd"} <= set(registry.names(registry.CONTROLLERS))
    assert registry.load(registry.CONTROLLERS, "hybrid") is HybridController
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        registry.load(registry.CONTROLLERS, "lqr")


def test_q_hat_is_a_projector_that_annihilates_the_pseudo_inverse(paper: Robot) -> None:
    ctl = HybridController(HybridConfig(), ControllerContext(paper.dynamics, 1e-3))
    rng = np.random.default_rng(8)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 2)
        th = rng.uniform(0, 2 * np.pi)
        normal = np.array([np.cos(th), np.sin(th)])
        Jphi, Jpinv, Q = ctl.projections(q, normal)
        if abs(Jphi @ Jphi) < 1e-6:
            continue
        assert np.allclose(Q @ Q, Q, atol=1e-12)
        assert np.allclose(Q, Q.T, atol=1e-12)
        assert np.allclose(Q @ Jpinv, 0.0, atol=1e-12)
        assert np.allclose(Jphi @ Q, 0.0, atol=1e-12)
        assert Jphi @ Jpinv == pytest.approx(1.0)
        assert np.allclose(Jphi, normal @ paper.dynamics.tip_jacobian(q)[:2])


def _input(q: np.ndarray, force: float, normal: np.ndarray, force_d: float = 20.0) -> ControlInput:
    ref = Reference(q.copy(), np.zeros(2), np.zeros(2), np.zeros(2), force_d)
    return ControlInput(0.0, q, np.zeros(2), force, normal, ref)


def test_the_law_is_eq_29(paper: Robot) -> None:
    """tau from update() equals eq. (29) written out with the matrix Q^ of eq. (32)."""
    cfg = HybridConfig(Kp=(1000.0, 900.0), Kv=(10.0, 8.0), Ki=(990.0, 700.0), kFi=0.5)
    ctl = HybridController(cfg, ControllerContext(paper.dynamics, 1e-3))
    rng = np.random.default_rng(10)
    normal = np.array([0.6, 0.8])
    int_e1, delta_F = np.zeros(2), 0.0
    for _ in range(20):
        q, qd, qdot, qd_dot = (rng.uniform(-1, 1, 2) for _ in range(4))
        force, force_d = rng.uniform(10, 50, 2)
        ref = Reference(qd, qd_dot, np.zeros(2), np.zeros(2), force_d)
        tau = ctl.update(ControlInput(0.0, q, qdot, force, normal, ref))
        int_e1 = int_e1 + (q - qd) * 1e-3
        delta_F += (force - force_d) * 1e-3
        Jphi, Jpinv, Q = ctl.projections(q, normal)
        Kp, Kv, Ki = (np.diag(g) for g in (cfg.Kp, cfg.Kv, cfg.Ki))
        expected = -Kp @ (q - qd) - Kv @ (qdot - qd_dot) - Q @ Ki @ int_e1 - Jphi * force_d + Jpinv * cfg.kFi * delta_F
        assert np.allclose(tau, expected, rtol=1e-12, atol=1e-12)


def test_on_reference_the_law_presses_along_the_normal(paper: Robot) -> None:
    """At e1 = 0 with zero integrals: tau = -J_phi^T lambda_d, pressing into the surface."""
    ctl = HybridController(HybridConfig(), ControllerContext(paper.dynamics, 1e-3))
    q = np.array([1.2, -2.0])
    normal = np.array([0.0, 1.0])
    tau = ctl.update(_input(q, force=20.0, normal=normal))
    J = paper.dynamics.tip_jacobian(q)[:2]
    assert np.allclose(tau, -(normal @ J) * 20.0)


def test_force_integral_has_the_right_sign(paper: Robot) -> None:
    """Too much force (lambda^ > lambda_d) integrates into an outward push, eqs. (33)-(34)."""
    ctl = HybridController(HybridConfig(kFi=0.5), ControllerContext(paper.dynamics, 1e-3))
    q = np.array([1.2, -2.0])
    normal = np.array([0.0, 1.0])
    for _ in range(100):
        tau = ctl.update(_input(q, force=30.0, normal=normal))
    assert ctl.delta_F == pytest.approx(100 * 1e-3 * 10.0)
    J = paper.dynamics.tip_jacobian(q)[:2]
    tip_force = np.linalg.solve(J.T, tau + (normal @ J) * 20.0)  # the integral's part, in task space
    assert tip_force @ normal > 0
    ctl.reset()
    assert ctl.delta_F == 0.0 and np.all(ctl.int_e1 == 0)


def test_hybrid_needs_force_and_normal(paper: Robot) -> None:
    ctl = HybridController(HybridConfig(), ControllerContext(paper.dynamics, 1e-3))
    with pytest.raises(ValueError, match="needs a contact force"):
        ctl.update(_input(np.zeros(2), force=None, normal=np.array([0.0, 1.0])))


@pytest.mark.parametrize(
    ("cls", "params", "word"),
    [(HybridConfig, {"Kp": 0.0}, "Kp"), (HybridConfig, {"kFi": -1.0}, "kFi"), (PDConfig, {"Kv": -2.0}, "Kv")],
)
def test_bad_gains(cls: type, params: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        cls(**params)


def test_pd_compensates_gravity(paper: Robot) -> None:
    ctl = JointPD(PDConfig(), ControllerContext(paper.dynamics, 1e-3))
    q = np.array([0.3, 0.4])
    tau = ctl.update(_input(q, force=0.0, normal=None))
    assert np.allclose(tau, paper.dynamics.gravity(q))
