"""Issue 4: the paper's two schemes, run to the end on MuJoCo ground truth, against the targets.

Targets over [1 s, 10 s]: contact kept after 0.1 s, RMS force error <= 2 N, RMS position
error <= 1 mm. Each scheme at both rates: control = physics = 0.1 ms (the built-ins
standing in for the paper's continuous time) and 1 kHz control (the -1khz built-ins).
The paper's GPI gains (Lambda = 20) do not meet them in our stiff contact; that gap is
asserted as a strict expected failure (it turns into a test failure the day it is
closed) and explained in docs/results.md. gpi-lambda50, the same scheme with Lambda = 50,
meets them.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import pytest

from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

pytestmark = pytest.mark.slow
RATES = pytest.mark.parametrize("rate", ["", "-1khz"], ids=["paper rate", "1 kHz"])


@cache
def _metrics(name: str, *overrides: str) -> dict[str, Any]:
    sc = load(name, list(overrides))
    sim = build(sc)
    result = sim.run()
    assert result.status == "ok", result.reason
    assert result.t_end_s == pytest.approx(sc["simulation.duration_s"])
    return result.metrics  # from every control step


def _assert_targets(m: dict[str, Any]) -> None:
    assert m["contact_lost_s"] == 0.0, m
    assert m["rms_force_error_N"] <= 2.0, m
    assert m["rms_position_error_m"] <= 1e-3, m


@RATES
def test_paper_levant_meets_the_targets(rate: str) -> None:
    _assert_targets(_metrics("paper-levant" + rate))


def test_paper_levant_at_the_paper_rate_tracks_the_true_velocity() -> None:
    """With L from the accuracy rule (L tau^3 = 1e-6 rad/s) the estimate is within 1e-4 rad/s."""
    assert _metrics("paper-levant")["rms_velocity_error_rad_s"] < 1e-4


@RATES
def test_paper_gpi_runs_to_the_end(rate: str) -> None:
    m = _metrics("paper-gpi" + rate)
    assert m["rms_force_estimate_error_N"] is not None


@RATES
@pytest.mark.xfail(
    strict=True,
    reason="Lambda = 20 < 23.6: the loop is unstable near the path's ends (mjforce.study.stability; docs/results.md)",
)
def test_paper_gpi_meets_the_targets(rate: str) -> None:
    _assert_targets(_metrics("paper-gpi" + rate))


@RATES
def test_gpi_with_lambda_50_meets_the_targets(rate: str) -> None:
    m = _metrics("gpi-lambda50" + rate)
    _assert_targets(m)
    assert m["rms_force_estimate_error_N"] < 1.0
    assert m["rms_normal_estimate_error_deg"] < 3.0


@RATES
def test_controller_alone_with_exact_velocity_and_force_meets_the_targets(rate: str) -> None:
    """The hybrid law with MuJoCo's own velocity, force and the known surface (truth estimator)."""
    for gains in ("paper-gpi" + rate, "paper-levant" + rate):
        m = _metrics(
            gains,
            "estimator.name=truth",
            "estimator.params={}",
            "sensors.force_sensor=true",
            "controller.force_source=sensor",
            "controller.normal_source=surface",
        )
        _assert_targets(m)
        assert m["rms_velocity_error_rad_s"] == 0.0


def test_other_surface_and_constant_force_track() -> None:
    m = _metrics("surface-variant")
    assert m["contact_lost_s"] == 0.0
    assert m["rms_position_error_m"] <= 1e-3
    assert m["rms_force_error_N"] <= 5.0


def test_free_motion_with_pd_tracks() -> None:
    m = _metrics("free-motion")
    assert m["rms_position_error_m"] <= 1e-3
    assert m["max_penetration_m"] == 0.0


@pytest.mark.parametrize("name", ["realistic-levant", "realistic-gpi"])
def test_the_realistic_robots_keep_contact(name: str) -> None:
    """Encoders, force-sensor noise, bandwidth, range and resolution, a computation delay and
    torque limits (issue 12): each scheme, tuned for them, keeps contact and the targets."""
    m = _metrics(name)
    _assert_targets(m)
    assert m["rms_position_measurement_error_rad"] > 0 and m["rms_torque_actuation_error_Nm"] > 0
