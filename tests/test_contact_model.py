"""Issue 19: the sliding contact with friction (mjforce.contact), held against MuJoCo.

The theory (mjforce.contact's docstring): a sliding friction row pushes the tip off the surface
with ~ mu b_f |v_t|, which the normal row absorbs up to (1 - d) / d A^ f_n; the contact chatters
when their ratio rho passes ~1. The slides here are open loop: a press of f_n along the inward
normal and a tangential speed loop, no estimator and no hybrid law, so only the contact is tested.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers import press

from mjforce import contact, scenario
from mjforce.build import build
from mjforce.errors import InputError


@pytest.fixture(scope="module")
def arm():
    return build(scenario.load("paper-levant", ["estimator.name=truth"]))


def _slide(sim, mu: float, f_n: float, speed: float, b_f: float, seconds: float = 0.6) -> tuple[float, float]:
    """(fraction of the last two thirds of the slide out of contact, rho at mid-slide)."""
    m = sim.robot.mj
    d = mujoco.MjData(m)
    pair = contact.pair_of(m, sim.robot.surface_geom, sim.robot.tip_geom)
    m.pair_friction[pair, :2] = mu
    m.pair_dim[pair] = 3
    contact.apply(m, pair, contact.ContactModel(friction=mu, cone="elliptic", friction_damping_per_s=b_f))
    d.qpos[:] = sim.q0
    site, c = sim.robot.tip_site, np.asarray(sim.surface.centre)
    jac = np.zeros((3, m.nv))
    steps = round(seconds / m.opt.timestep)
    off = np.zeros(steps, dtype=bool)
    for k in range(steps):
        mujoco.mj_forward(m, d)
        x = d.site_xpos[site][:2]
        n = (x - c) / np.linalg.norm(x - c)
        t = np.array([n[1], -n[0]])
        mujoco.mj_jacSite(m, d, jac, None, site)
        J = jac[:2]
        f_t = 200.0 * (speed - t @ (J @ d.qvel)) + mu * f_n
        d.ctrl[:] = J.T @ (-f_n * n + f_t * t) + d.qfrc_bias
        mujoco.mj_step(m, d)
        off[k] = d.ncon == 0
    tip_body = int(m.site_bodyid[site])
    rho = contact.lift_ratio(mu, b_f, speed, float(m.pair_solimp[pair, 1]), float(m.body_invweight0[tip_body, 0]), f_n)
    return float(off[steps // 3 :].mean()), rho


@pytest.mark.parametrize(
    ("mu", "f_n", "speed", "b_f"),
    [(0.3, 20.0, 0.02, 3.0), (0.5, 10.0, 0.04, 1.0), (0.1, 20.0, 0.02, 10.0)],
)
def test_predicted_to_hold_holds(arm, mu: float, f_n: float, speed: float, b_f: float) -> None:
    off, rho = _slide(arm, mu, f_n, speed, b_f)
    assert rho <= 0.5
    assert off == 0.0


@pytest.mark.parametrize(
    ("mu", "f_n", "speed", "b_f"),
    [(0.02, 20.0, 0.02, 1.0e4), (0.3, 5.0, 0.02, 100.0), (0.1, 20.0, 0.02, 300.0)],
)
def test_predicted_to_chatter_chatters(arm, mu: float, f_n: float, speed: float, b_f: float) -> None:
    """(0.02, 1e4 1/s) is MuJoCo's default friction damping at the stiffness floor: the issue's case."""
    off, rho = _slide(arm, mu, f_n, speed, b_f)
    assert rho >= 4.0
    assert off > 0.03


def test_frictionless_contact_ignores_the_friction_keys() -> None:
    """A frictionless pair has no friction rows: cone and friction damping change no bit."""
    runs = []
    for extra in ([], ["contact.cone=pyramidal", "contact.friction_damping_per_s=1e4"]):
        sim = build(scenario.load("paper-levant", ["simulation.duration_s=0.3", *extra]))
        runs.append(sim.run().series)
    for key, a in runs[0].items():
        assert np.array_equal(a, runs[1][key], equal_nan=True), key


@pytest.mark.parametrize("stiffness", [1e4, 1e6])
def test_set_stiffness_gives_its_static_penetration(stiffness: float) -> None:
    """A 20 N press into a K N/m surface sinks 20 / K m (within 5 %), and settles (zeta = 1)."""
    sim = build(scenario.load("paper-levant", ["estimator.name=truth", f"surface.stiffness_N_per_m={stiffness}"]))
    site, c = sim.robot.tip_site, np.asarray(sim.surface.centre)
    depth = [0.1 - np.linalg.norm(d.site_xpos[site][:2] - c) for d in press(sim.robot, sim.q0, lambda t: 20.0, 1.0, 1)]
    depth = np.asarray(depth)
    assert depth[-1] == pytest.approx(20.0 / stiffness, rel=0.05)
    assert depth.max() <= 1.05 * depth[-1]  # no overshoot: critically damped


def test_too_stiff_a_surface_is_refused_with_its_bound() -> None:
    with pytest.raises(InputError, match=r"surface\.stiffness_N_per_m: 1e\+09 N/m is too stiff .*\(at most"):
        build(scenario.load("paper-levant", ["surface.stiffness_N_per_m=1e9"]))


def test_bad_contact_keys_name_the_key() -> None:
    with pytest.raises(InputError, match=r"contact\.cone: must be one of"):
        scenario.load("paper-levant", ["contact.cone=round"])
    with pytest.raises(InputError, match=r"contact\.impratio: must be >= 1"):
        scenario.load("paper-levant", ["contact.impratio=0.5"])


@pytest.mark.parametrize(
    "extra",
    [
        ["estimator.params.friction_aware=true", "controller.params.mu_hat=0.3"],
        ["controller.params.mu_hat=0.3"],
    ],
)
def test_friction_options_bit_identical_on_both_paths(extra: list[str]) -> None:
    name = "gpi-lambda50" if any("friction_aware" in e for e in extra) else "paper-levant"
    sets = ["surface.friction=0.3", "simulation.duration_s=0.3", *extra]
    fast = build(scenario.load(name, sets)).run()
    slow = build(scenario.load(name, [*sets, "simulation.loop=python"])).run()
    assert fast.fast_path and not slow.fast_path
    for key, a in fast.series.items():
        assert np.array_equal(a, slow.series[key], equal_nan=True), key


def test_friction_options_off_change_nothing() -> None:
    """mu_hat = 0 and friction_aware = false are the paper's law and observer, to the bit."""
    base = build(scenario.load("gpi-lambda50", ["simulation.duration_s=0.3"])).run()
    off = build(
        scenario.load(
            "gpi-lambda50",
            ["simulation.duration_s=0.3", "controller.params.mu_hat=0.0", "estimator.params.friction_aware=false"],
        )
    ).run()
    for key, a in base.series.items():
        assert np.array_equal(a, off.series[key], equal_nan=True), key


@pytest.mark.slow
def test_paper_levant_friction_keeps_contact_and_meets_the_targets() -> None:
    """paper-levant-friction: mu = 0.3 on the paper's path with the default contact model."""
    from mjforce.metrics import meets_targets

    sim = build(scenario.load("paper-levant-friction"))
    r = sim.run()
    m = {"status": r.status, **r.metrics}
    assert m["contact_lost_s"] == 0.0
    assert meets_targets(m), m
    assert m["rms_tangential_position_error_m"] <= 1e-3
