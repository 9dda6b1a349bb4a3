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


@pytest.fixture(autouse=True)
def _split(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every run here with its kernels split, one call each: the same bits as fused
    (tests/test_fast_path.py), and no compiled step of its own for each combination of kernels
    (the truth's with three laws: about 6 s of compiling each, with numba's cache cold)."""
    from mjforce.engine import dispatch

    monkeypatch.setattr(dispatch, "number", lambda step: dispatch.NOT_LISTED)


def _point(name: str, stiffness: float, damping_ratio: float = 1.0, chirp: bool = True, **sets: object) -> Simulation:
    """A simulation of the force-bandwidth study's setting (at rest, the chirp unless not asked
    for, ideal sensing)."""
    fixed = {k: v for k, v in load_study("force-bandwidth").fixed.items() if chirp or not k.startswith("force.chirp")}
    return build(mjforce.load(name, set={**fixed, "surface.stiffness_N_per_m": stiffness,
                                         "surface.damping_ratio": damping_ratio, **sets}))  # fmt: skip


def _integral_only(kI: float) -> fl.Posture:
    """Explicit force with only its force integral, on the arm's mass (the model needs no run)."""
    return fl.Posture(1.5, 1.5, 0.0, 1e-3, "explicit-force", {"kP": 0.0, "kI": kI, "K": 0.0, "D": 0.0})


def test_a_pure_force_integral_on_a_stiff_contact_is_its_closed_form() -> None:
    """Explicit force with only kI_f on a contact far stiffer than the sampling sees: the force is
    the command one period late, f_k+1 = f_d,k + a sum_j<=k (f_d,j - f_j) with a = kI_f T, so that
    f / f_d = z^-1 (1 + a / (1 - z^-1)) / (1 + z^-1 a / (1 - z^-1))."""
    p = _integral_only(80.0)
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
        assert fl.stable(fl.loop(_integral_only(kI), 1e10)[0]) is ok


def test_the_models_gains_along_the_normal_are_the_laws() -> None:
    """posture() reads each law's gains as its docstring says (explicit force: its own)."""
    p = fl.posture(_point("paper-explicit-force-1khz", 1e5))
    c = build(mjforce.load("paper-explicit-force-1khz")).controller.config
    assert p.law == "explicit-force" and p.gains == {"kP": c.kP_f, "kI": c.kI_f, "K": 0.0, "D": c.D_n}
    assert p.mass_kg == pytest.approx(p.start_mass_kg)  # at rest where the plan starts
    assert 1.0 < p.mass_kg < 2.0 and p.dt_s == 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-parallel-1khz", "paper-osc-1khz"])
def test_the_predicted_bandwidth_is_the_measured_one(name: str) -> None:
    """On a 1e5 N/m tool, at rest, with ideal sensing: within 10 % (docs/force-control.md; the
    physics at the default 0.1 ms, which integrates this tool, where the study's 0.02 ms is for
    its stiffest: 159.9 / 159.7 Hz against 154.8 / 154.8 there, 154.4 / 151.9 predicted)."""
    sim = _point(name, 1e5, **{"simulation.physics_dt_s": 1e-4})
    profile: dict[str, float] = {}
    r = sim.run(profile=profile)
    assert r.status == "ok" and "estimator" in profile  # split: the estimator a call of its own
    p = fl.posture(sim)
    predicted = fl.bandwidth_Hz(*fl.loop(p, 1e5), p.dt_s, 250.0)
    assert predicted is not None and r.metrics["force_bandwidth_Hz"] == pytest.approx(predicted, rel=0.1)


@pytest.mark.slow
def test_where_the_model_says_unstable_the_simulation_loses_contact() -> None:
    """A lightly damped tool (zeta = 0.1): explicit force is unstable in a band of stiffness where
    the contact's mode nears the control rate's Nyquist frequency; on either side it is stable.
    A constant force for 1.5 s is enough to tell (the chirp's sets removed)."""
    const = {"force.profile": "constant", "simulation.duration_s": 1.5}
    band = fl.unstable_band_N_m(fl.posture(_point("paper-explicit-force-1khz", 1e7, 0.1)), 0.1)
    assert band is not None and 1e7 < band[0] < 1.5e7 < band[1] < 2.5e7, band
    for k, unstable in ((1e7, False), (1.5e7, True), (2.5e7, False)):
        r = _point("paper-explicit-force-1khz", k, 0.1, chirp=False, **const).run()
        assert (r.metrics["contact_lost_s"] > 0.5) is unstable, (k, r.metrics["contact_lost_s"])
        assert (r.metrics["rms_force_error_N"] > 10.0) is unstable, (k, r.metrics["rms_force_error_N"])
