"""Issue 30: the docs say what the code does. Each number or claim the docs make about the code is
read from the docs and measured against the code here, so that a change of either is noticed."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import press, surface_point, two_link_ik

import mjforce
from mjforce.controllers.hybrid import HybridConfig
from mjforce.engine.readout import read_contact
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
from mjforce.world import contact
from mjforce.world.rigid import contact_multiplier

ROOT = Path(__file__).resolve().parent.parent
DOCS = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]


def _text(*names: str) -> str:
    return " ".join((ROOT / n).read_text() for n in names)


def _number(pattern: str, text: str) -> float:
    """The number the first group of ``pattern`` matches in ``text`` (whitespace as any run of it)."""
    m = re.search(pattern.replace(" ", r"\s+"), text)
    assert m, f"not in the docs: {pattern}"
    return float(m.group(1))


def test_every_figure_in_docs_is_shown_somewhere() -> None:
    shown = " ".join(p.read_text() for p in DOCS)
    unused = [p.name for p in sorted((ROOT / "docs").glob("*.png")) if p.name not in shown]
    assert unused == []


def test_the_contact_penetrations_contact_py_states_are_measured() -> None:
    """mjforce/world/contact.py: the rigid contact's and the friction contact's penetration at 20 N."""
    doc = contact.__doc__ or ""
    said = {
        "rigid": _number(r"impedance 0.99: (\S+) m of penetration at 20 N", doc),
        "friction": _number(r"its reference \(penetration (\S+) m at 20 N", doc),
    }
    for label, sets in (("rigid", []), ("friction", ["surface.friction=0.3"])):
        robot = build(load("paper-levant", sets)).robot
        q0 = two_link_ik(surface_point(robot.surface.centre, robot.surface.radius, 110.0))
        *_, d = press(robot, q0, lambda t: 20.0, seconds=0.5)
        measured = read_contact(robot.mj, d, robot.surface_geom, robot.tip_geom).penetration_m
        assert measured == pytest.approx(said[label], rel=0.1), (label, measured)


def test_the_rule_for_levants_l_gives_the_values_the_docs_say() -> None:
    text = _text("docs/results.md")
    v_acc = _number(r"of v_acc = (\S+) rad/s", text)
    fast = _number(r"L = v_acc / tau\^3 = (\S+) rad/s\^4 at tau = 0.1 ms", text)
    slow = _number(r"At 1 kHz the same rule gives L = ([\d.e+-]+),", text)
    kept = _number(r"paper-levant-1khz keeps L = ([\d.e+-]+) instead", text)
    assert fast == pytest.approx(v_acc / 1e-4**3) and slow == pytest.approx(v_acc / 1e-3**3)
    assert load("paper-levant")["estimator.params"]["lipschitz"] == fast
    assert load("paper-levant-1khz")["estimator.params"]["lipschitz"] == kept != slow


def test_model_1_counts_the_joint_friction_once() -> None:
    """docs/design.md's model (1): the viscous term D q' once, tau_F the Coulomb part, as the model's
    friction is D q' + Fc sign(q') (mjforce.world.dynamics)."""
    text = " ".join(_text("docs/design.md").split())
    assert "H(q) q'' + C(q, q') q' + D q' + g(q) + tau_F = tau + J_phi^T lambda" in text
    assert "tau_F = Fc sign(q') (MuJoCo's frictionloss)" in text
    dyn = build(load("paper-levant")).robot.dynamics
    v = np.array([0.3, -0.2])
    assert np.allclose(dyn.friction(v), dyn.D @ v + dyn.coulomb * np.sign(v), rtol=0, atol=1e-15)


def test_kfis_unit_and_the_force_integrals_pole_as_hybrid_py_says() -> None:
    """kFi in m^2/s: in a rigid contact the torque J_phi^+ u changes the force by u / (J_phi J_phi^T),
    so kFi's pole is kFi / (J_phi J_phi^T), 1.9 to 7.1 1/s on the paper's path at kFi = 0.5."""
    doc = " ".join((HybridConfig.__doc__ or "").split())
    assert "kFi: the force integral gain, m^2/s" in doc
    low, high = _number(r"path gives (\S+) to", doc), _number(r"path gives \S+ to (\S+) 1/s", doc)
    sim = mjforce.build(mjforce.load("paper-gpi"))
    dyn, surf = sim.robot.dynamics, sim.surface
    poles = []
    for q in sim.task.table(np.linspace(0.0, 10.0, 101)).qd:
        jphi = surf.constraint_jacobian(dyn.tip_position(q), dyn.tip_jacobian(q))
        jj = float(jphi @ jphi)
        tau, u = dyn.gravity(q) - 20.0 * jphi, 0.7
        change = contact_multiplier(dyn, surf, q, np.zeros(2), tau + jphi * (u / jj)) - contact_multiplier(
            dyn, surf, q, np.zeros(2), tau
        )
        assert abs(change) == pytest.approx(u / jj, rel=1e-9)
        poles.append(0.5 / jj)
    assert min(poles) == pytest.approx(low, abs=0.05) and max(poles) == pytest.approx(high, abs=0.05)


def test_the_model_errors_coulomb_term_is_used_where_the_docs_say() -> None:
    """docs/friction-and-errors.md: the model's Coulomb term is the momentum observer's (its
    friction option on), not GPI's: scaling it changes one estimate and not the other."""
    row = next(line for line in _text("docs/friction-and-errors.md").splitlines() if "`.joint_coulomb`" in line)
    assert "momentum observer" in row and "no built-in plugin" not in row
    scheme = {"estimator.name": "levant-implicit", "estimator.params": {"lipschitz": 1e5}, "observer.name": "momentum",
              "simulation.duration_s": 0.3}  # fmt: skip
    for name, sets, key in (("paper-levant", scheme, "force_obs_N"), ("gpi-lambda50", {"simulation.duration_s": 0.3},
                                                                       "force_hat_N")):  # fmt: skip
        exact = mjforce.run(name, set=sets).series[key]
        wrong = mjforce.run(name, set={**sets, "model_error.joint_coulomb": [0.0, 0.0]}).series[key]
        assert np.array_equal(exact, wrong, equal_nan=True) == (key == "force_hat_N"), name


def test_readme_says_whose_machine_measured_its_times() -> None:
    readme = (ROOT / "README.md").read_text()
    assert "on this machine" not in readme
    for m in re.finditer(r"[Mm]easured on ([^:.;]*)", readme):
        assert "cores" in m.group(1) or "developers' machine" in m.group(1), m.group(0)
