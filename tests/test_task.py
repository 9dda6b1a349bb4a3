"""Issue 4: the task's references: time law, inverse kinematics, arc length, force profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjforce.world.surface import Circle
from mjforce.world.task import ForceProfile, SurfaceTask, TwoLinkIK, quintic


def test_quintic_starts_and_ends_at_rest() -> None:
    assert quintic(0.0, 10.0) == (0.0, 0.0, 0.0)
    assert quintic(10.0, 10.0) == (1.0, 0.0, 0.0)
    assert quintic(5.0, 10.0)[0] == pytest.approx(0.5)
    h = 1e-6
    for t in (1.0, 3.3, 7.9):
        _, sd, sdd = quintic(t, 10.0)
        assert sd == pytest.approx((quintic(t + h, 10.0)[0] - quintic(t - h, 10.0)[0]) / (2 * h), rel=1e-6)
        assert sdd == pytest.approx((quintic(t + h, 10.0)[1] - quintic(t - h, 10.0)[1]) / (2 * h), rel=1e-5)


def test_paper_force_profile_eq_36() -> None:
    f = ForceProfile("paper", tf_s=10.0)
    assert f(0.0) == pytest.approx(20.0)
    end = 20 + 40 * math.cos(0.8 * math.pi) * math.sin(1.6 * math.pi)
    assert f(10.0) == pytest.approx(end) and f(15.0) == pytest.approx(end)
    assert ForceProfile("constant", value_N=33.0)(4.0) == 33.0
    table = ForceProfile("table", table=((0.0, 10.0), (2.0, 30.0)))
    assert table(1.0) == pytest.approx(20.0) and table(5.0) == 30.0


def test_arc_length_parametrisation() -> None:
    c = Circle((0.4, 0.0), 0.1)
    arc = c.path(np.array([0.32, 0.06]), np.array([0.48, 0.06]))
    sweep = math.atan2(0.06, -0.08) - math.atan2(0.06, 0.08)
    assert arc.length == pytest.approx(0.1 * sweep)
    assert np.allclose(arc.point(0.0), [0.32, 0.06]) and np.allclose(arc.point(arc.length), [0.48, 0.06])
    # the upper (shorter) arc passes over the top of the circle
    assert np.allclose(arc.point(arc.length / 2), [0.4, 0.1])
    # unit speed along s
    h = 1e-7
    assert np.linalg.norm(arc.point(0.05 + h) - arc.point(0.05 - h)) / (2 * h) == pytest.approx(1.0)
    with pytest.raises(ValueError, match=r"start point .* from the surface"):
        c.path(np.array([0.32, 0.07]), np.array([0.48, 0.06]))


def test_surface_layer(paper) -> None:
    c = paper.surface
    x = np.array([0.4, 0.15])
    assert c.phi(x) == pytest.approx(0.05**2 + 2 * 0.1 * 0.05)
    assert np.allclose(c.normal(x), [0, 1]) and np.allclose(c.closest_point(x), [0.4, 0.1])
    assert c.distance(x) == pytest.approx(0.05)
    q = np.array([1.2, -2.0])
    J = paper.dynamics.tip_jacobian(q)
    xq = paper.dynamics.tip_position(q)
    assert np.allclose(c.constraint_jacobian(xq, J), c.normal(xq) @ J[:2])


def test_inverse_kinematics_round_trip_and_derivatives(paper) -> None:
    ik = TwoLinkIK(paper.dynamics)
    assert ik.l1 == pytest.approx(0.38) and ik.l2 == pytest.approx(0.38)
    task = SurfaceTask(paper.surface.path(np.array([0.32, 0.06]), np.array([0.48, 0.06])), 10.0, ForceProfile(), ik)
    h = 1e-5
    for t in (0.5, 2.0, 5.0, 9.0):
        r = task.reference(t)
        assert r.qd[1] < 0  # elbow up
        assert np.allclose(paper.dynamics.tip_position(r.qd)[:2], r.xd, atol=1e-12)
        assert abs(paper.surface.distance(r.xd)) < 1e-12
        fd = (task.reference(t + h).qd - task.reference(t - h).qd) / (2 * h)
        assert np.allclose(r.qd_dot, fd, atol=1e-8)
        fdd = (task.reference(t + h).qd_dot - task.reference(t - h).qd_dot) / (2 * h)
        assert np.allclose(r.qd_ddot, fdd, atol=1e-7)
    with pytest.raises(ValueError, match="out of the arm's reach"):
        ik.position(np.array([0.9, 0.0]))
