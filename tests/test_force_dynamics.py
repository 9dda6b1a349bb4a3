"""The force step and chirp profiles, and the force loop's figures measured from them
(mjforce.engine.force_dynamics): against responses whose figures are known in closed form, and
on the paper's arm at rest on its rigid circle, where the hybrid law's force is its feed-forward
one control period late."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjforce.engine import force_dynamics as fd
from mjforce.errors import InputError
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world.task import ForceProfile

DT = 1e-3


def _run_block(profile: ForceProfile, response: np.ndarray, t: np.ndarray) -> dict:
    """The figures of ``response`` (the true force at the times t) to ``profile``."""
    b = fd.block(fd.params(profile, 0.0))
    for tj, f, f_d in zip(t, response, profile(t), strict=True):
        fd.accumulate(b, float(tj), float(f), float(f_d))
    return fd.figures(b, DT)


def test_the_step_and_chirp_profiles() -> None:
    step = ForceProfile("step", value_N=20.0, step_N=10.0, step_at_s=2.0)
    np.testing.assert_array_equal(step(np.array([0.0, 1.999, 2.0, 5.0])), [20.0, 20.0, 30.0, 30.0])
    chirp = ForceProfile("chirp", value_N=20.0, chirp_amplitude_N=5.0, chirp_f0_Hz=1.0, chirp_f1_Hz=16.0,
                         chirp_start_s=1.0, chirp_duration_s=4.0)  # fmt: skip
    t = np.arange(0.0, 6.0, 1e-4)
    f = chirp(t)
    assert np.all(f[t < 1.0] == 20.0) and np.all(f[t > 5.0] == 20.0)
    assert np.max(np.abs(np.diff(f))) < 5.0 * 2 * math.pi * 16.0 * 1e-4 * 1.01  # no jump, tapered ends
    assert f.max() == pytest.approx(25.0, abs=0.01) and f.min() == pytest.approx(15.0, abs=0.01)
    # the exponential sweep: the same time for each octave (1 Hz to 16 Hz: 4 octaves in 4 s), so
    # its zero crossings per second double every second
    u = f[(t > 1.0) & (t < 5.0)] - 20.0
    crossings = np.flatnonzero(np.diff(np.sign(u)) != 0) * 1e-4 + 1.0
    per_second = [np.count_nonzero((crossings >= a) & (crossings < a + 1.0)) for a in (2.0, 3.0)]
    assert per_second[1] / per_second[0] == pytest.approx(2.0, rel=0.1)


def test_a_first_order_step_response_has_its_textbook_figures() -> None:
    """f = f_0 + step (1 - e^(-t/tau)): rise 10-90 % tau ln 9, no overshoot, 5 % settling tau ln 20."""
    tau = 0.02
    profile = ForceProfile("step", value_N=20.0, step_N=10.0, step_at_s=1.0)
    t = np.arange(0.0, 2.0, DT)
    f = 20.0 + 10.0 * np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0) / tau), 0.0)
    m = _run_block(profile, f, t)
    assert m["force_rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=DT)
    assert m["force_overshoot_pct"] == 0.0
    assert m["force_settle_time_s"] == pytest.approx(tau * math.log(20.0), abs=DT)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_a_second_order_step_overshoots_as_its_damping_says(zeta: float) -> None:
    """Overshoot exp(-pi zeta / sqrt(1 - zeta^2)); a downward step as well as an upward one."""
    wn = 2 * math.pi * 20.0
    wd = wn * math.sqrt(1 - zeta * zeta)
    t = np.arange(0.0, 2.0, 1e-4)
    s = np.clip(t - 1.0, 0.0, None)
    unit = 1.0 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * s))
    expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
    for size in (10.0, -10.0):
        m = _run_block(ForceProfile("step", value_N=20.0, step_N=size, step_at_s=1.0), 20.0 + size * unit, t)
        assert m["force_overshoot_pct"] == pytest.approx(expected, rel=0.01)
        # within 5 %: at most the envelope's time, at least the last peak above it
        envelope = -math.log(0.05 * math.sqrt(1 - zeta * zeta)) / (zeta * wn)
        assert m["force_settle_time_s"] <= envelope + 1e-3


def test_a_step_that_does_not_settle_in_its_window_says_so() -> None:
    profile = ForceProfile("step", value_N=20.0, step_N=10.0, step_at_s=1.0)
    t = np.arange(0.0, 2.0, DT)
    f = 20.0 + 10.0 * (t >= 1.0) + 2.0 * np.sin(2 * math.pi * 5.0 * t)  # +-20 % forever
    m = _run_block(profile, f, t)
    assert m["force_settle_time_s"] is None and m["force_overshoot_pct"] > 10.0
    short = t < 1.2  # the run ended inside the window: not known
    assert _run_block(profile, np.full(np.count_nonzero(short), 30.0), t[short])["force_settle_time_s"] is None


def test_a_chirp_measures_a_first_order_lag_and_its_bandwidth() -> None:
    """A discrete first-order lag y+ = a y + (1 - a) u: the measured |H| and phase against its own
    frequency response, and the -3 dB point against 1/(2 pi tau); with a disturbance at 30 Hz
    (a ripple the sweep does not cause) the estimate holds away from 30 Hz (at its own
    frequency a disturbance cannot be told from the response: it biases those bins)."""
    tau = 1 / (2 * math.pi * 8.0)  # an 8 Hz bandwidth
    a = math.exp(-DT / tau)
    profile = ForceProfile("chirp", value_N=20.0, chirp_amplitude_N=5.0, chirp_f0_Hz=0.5, chirp_f1_Hz=100.0,
                           chirp_start_s=0.5, chirp_duration_s=8.0)  # fmt: skip
    t = np.arange(0.0, 9.0, DT)
    u = profile(t) - 20.0
    y = np.zeros_like(u)
    for j in range(1, len(t)):
        y[j] = a * y[j - 1] + (1 - a) * u[j - 1]
    ripple = 0.5 * np.sin(2 * math.pi * 30.0 * t)
    m = _run_block(profile, 20.0 + y + ripple, t)
    rows = np.array(m["force_response"])
    z = np.exp(1j * 2 * math.pi * rows[:, 0] * DT)
    H = (1 - a) / (z - a)
    band = np.abs(np.log(rows[:, 0] / 30.0)) > 0.15
    assert np.count_nonzero(~band) <= 3
    np.testing.assert_allclose(rows[band, 1], np.abs(H[band]), rtol=0.05)
    np.testing.assert_allclose(rows[band, 2], np.degrees(np.angle(H[band])), atol=4.0)
    # the discrete lag's own -3 dB point (8 Hz continuous; the sampling moves it by < 1 %)
    assert m["force_bandwidth_Hz"] == pytest.approx(8.0, rel=0.03)


def test_the_hybrid_law_on_the_rigid_circle_is_its_feed_forward_one_period_late() -> None:
    """At rest on the paper's rigid circle (after its path, at 1 kHz, Levant velocity, force
    sensor), the hybrid law's force follows lambda_d through its feed-forward -J^T lambda_d: a
    step within one control period, and a chirp's phase that of one period's delay,
    -360 f dt degrees, |H| within 10 % of 1 to 100 Hz."""
    base = ["simulation.duration_s=12.5", "force.value_N=20"]
    m = build(load("paper-levant-1khz", [*base, 'force.profile="step"', "force.step_at_s=11.0"])).run().metrics
    assert m["force_rise_time_s"] <= 1e-3 and m["force_overshoot_pct"] < 10.0
    assert m["force_settle_time_s"] <= 5e-3
    chirp = ['force.profile="chirp"', "force.chirp_start_s=10.2", "force.chirp_duration_s=2.0",
             "force.chirp_f1_Hz=100", "force.chirp_amplitude_N=5"]  # fmt: skip
    m = build(load("paper-levant-1khz", [*base, *chirp])).run().metrics
    rows = np.array(m["force_response"])
    np.testing.assert_allclose(rows[:, 1], 1.0, atol=0.1)
    np.testing.assert_allclose(rows[:, 2], -360.0 * rows[:, 0] * 1e-3, atol=6.0)
    assert m["force_bandwidth_Hz"] is None  # above the sweep


@pytest.mark.parametrize(
    ("sets", "says"),
    [
        (['force.profile="chirp"', "force.chirp_amplitude_N=30"], "force.chirp_amplitude_N = 30 N is more than"),
        (['force.profile="chirp"', "force.chirp_f1_Hz=0.2"], "force.chirp_f1_Hz = 0.2 Hz is not above"),
        (['force.profile="chirp"', "force.chirp_f1_Hz=300"], "above half the Nyquist rate 500 Hz"),
        (['force.profile="chirp"', "force.chirp_duration_s=30"], "after the run"),
        (['force.profile="step"', "force.step_N=-30"], "asks for a pull"),
        (["force.step_N=5"], "force.step_N: only for force.profile 'step', not 'paper'"),
        (['force.profile="step"', "force.chirp_f0_Hz=2"], "only for force.profile 'chirp', not 'step'"),
    ],
)
def test_a_profile_no_contact_can_follow_is_refused_in_one_line(sets: list[str], says: str) -> None:
    with pytest.raises(InputError) as e:
        load("paper-levant-1khz", sets)
    assert says in str(e.value) and "\n" not in str(e.value) and str(e.value).startswith("--set")
