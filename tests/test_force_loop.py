"""Issue 33: the linear model of the force loop along the normal (mjforce.study.force_loop), the
force-bandwidth study's theory: against a closed form, then against the simulation (its
bandwidth, and where it says the loop is unstable)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mjforce
from mjforce.engine.simulation import Simulation
from mjforce.scenario.build import build
from mjforce.study import force_loop as fl
from mjforce.study.study import load as load_study


def _point(name: str, stiffness: float, damping_ratio: float = 1.0, params: dict | None = None) -> Simulation:
    """A simulation of the force-bandwidth study's setting (at rest, the chirp, ideal sensing)."""
    sets = {**load_study("force-bandwidth").fixed, "surface.stiffness_N_per_m": stiffness,
            "surface.damping_ratio": damping_ratio}  # fmt: skip
    if params is not None:
        sets["controller.params"] = params
    return build(mjforce.load(name, set=sets))


def test_a_pure_force_integral_on_a_stiff_contact_is_its_closed_form() -> None:
    """Explicit force with only kI_f on a contact far stiffer than the sampling sees: the force is
    the command one period late, f_k+1 = f_d,k + a sum_j<=k (f_d,j - f_j), a = kI_f T, so
    f / f_d = (1 + a - z^-1) z^-1 / (1 - z^-1 + a z^-1)... written out: H(z) = z^-1 (1 + a / (1 - z^-1))
    / (1 + z^-1 a / (1 - z^-1))."""
    sim = _point("paper-explicit-force-1khz", 1e5, params={"kP_f": 0.0, "kI_f": 80.0, "D_n": 0.0})
    p = fl.posture(sim)
    A, B, C = fl.loop(p, 1e10)
    f = np.geomspace(1.0, 200.0, 30)
    zi = np.exp(-2j * np.pi * f * p.dt_s)
    a = 80.0 * p.dt_s
    want = zi * (1 + a / (1 - zi)) / (1 + zi * a / (1 - zi))
    got = fl.response(A, B, C, f, p.dt_s)
    np.testing.assert_allclose(np.abs(got), np.abs(want), rtol=0.01)
    np.testing.assert_allclose(np.angle(got), np.angle(want), atol=math.radians(1.0))
    assert fl.stable(A)


def test_the_loop_is_unstable_above_an_integral_gain_of_two_per_period() -> None:
    """The same loop's characteristic polynomial z - 1 + a: stable for 0 < a < 2."""
    for kI, ok in ((1900.0, True), (2100.0, False)):
        sim = _point("paper-explicit-force-1khz", 1e5, params={"kP_f": 0.0, "kI_f": kI, "D_n": 0.0})
        assert fl.stable(fl.loop(fl.posture(sim), 1e10)[0]) is ok


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-parallel-1khz", "paper-osc-1khz"])
def test_the_predicted_bandwidth_is_the_measured_one(name: str) -> None:
    """On a 1e5 N/m tool, at rest, with ideal sensing: within 10 % (docs/force-control.md)."""
    sim = _point(name, 1e5)
    r = sim.run()
    assert r.status == "ok"
    p = fl.posture(sim)
    predicted = fl.bandwidth_Hz(*fl.loop(p, 1e5), p.dt_s, 250.0)
    assert predicted is not None and r.metrics["force_bandwidth_Hz"] == pytest.approx(predicted, rel=0.1)


@pytest.mark.slow
def test_where_the_model_says_unstable_the_simulation_loses_contact() -> None:
    """A lightly damped tool (zeta = 0.1): explicit force is unstable in a band of stiffness where
    the contact's mode nears the control rate's Nyquist frequency; on either side it is stable."""
    sim = _point("paper-explicit-force-1khz", 1e7, 0.1)
    band = fl.unstable_band_N_m(fl.posture(sim), 0.1)
    assert band is not None and 1e7 < band[0] < 1.5e7 < band[1] < 2.5e7, band
    for k, unstable in ((1e7, False), (1.5e7, True), (2.5e7, False)):
        r = _point("paper-explicit-force-1khz", k, 0.1).run()
        assert (r.metrics["contact_lost_s"] > 1.0) is unstable, (k, r.metrics["contact_lost_s"])
        assert (r.metrics["rms_force_error_N"] > 10.0) is unstable, (k, r.metrics["rms_force_error_N"])
