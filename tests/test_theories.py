"""Issue 19: what the new study theories (mjforce.study.theories) predict, against the points they
run: small studies of short runs through ``mjforce sweep``."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mjforce.cli import main
from mjforce.errors import InputError
from mjforce.study.study import load as load_study


def _sweep(tmp_path: Path, scenario: str, theory: str, fixed: dict, axes: dict) -> tuple[list[dict], list[dict], Path]:
    """Run a small study of ``scenario`` (a name or a TOML list) with ``theory``; its theory.csv
    and results.csv rows and its folder."""
    lines = [f"scenario = {scenario}", f'theory = "{theory}"', "[set]"]
    lines += [f'"{k}" = {v}' for k, v in fixed.items()] + ["[axes]"] + [f'"{k}" = {v}' for k, v in axes.items()]
    study = tmp_path / "s.toml"
    study.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    theory = list(csv.DictReader(open(out / "theory.csv")))
    results = list(csv.DictReader(open(out / "results.csv")))
    return theory, results, out


def test_contact_lift_is_linear_in_mu_and_draws_atan_mu(tmp_path: Path) -> None:
    theory, results, out = _sweep(
        tmp_path, '"gpi-lambda50"', "contact-lift", {"simulation.duration_s": 1.5}, {"surface.friction": [0.1, 0.2]}
    )
    rho = [float(r["predicted_max_rho"]) for r in theory]
    assert rho[1] == pytest.approx(2 * rho[0], rel=1e-9) and rho[1] < 1.0  # mjforce's contact holds
    assert float(theory[1]["predicted_tilt_deg"]) == pytest.approx(11.31, abs=0.01)
    # the paper's gradient estimate follows the sliding force's tilt: within 3 deg of atan(mu)
    for r in results:
        tilt = float(next(t for t in theory if t["point"] == r["index"])["predicted_tilt_deg"])
        assert abs(float(r["rms_normal_estimate_error_deg"]) - tilt) < 3.0
    assert (out / "figures" / "rms_normal_estimate_error_deg.png").is_file()


def test_model_error_predicts_the_force_estimate_bias(tmp_path: Path) -> None:
    both = '["gpi-lambda50", "paper-levant"]'
    theory, _, out = _sweep(
        tmp_path, both, "model-error", {"simulation.record_every": 10}, {"model_error.payload_kg": [0.0, 0.2]}
    )
    gpi = [r for r in theory if r["case"].startswith("gpi")]
    loaded = next(r for r in gpi if "0.2" in r["case"])
    assert float(loaded["simulated_mean_force_estimate_error_N"]) == pytest.approx(
        float(loaded["predicted_force_estimate_bias_N"]), rel=0.1
    )
    assert float(loaded["predicted_least_damping"]) > 0  # the loop with the heavier arm: still stable
    levant = [r for r in theory if r["case"].startswith("paper-levant")]
    assert all(r["predicted_force_estimate_bias_N"] == "" for r in levant)  # a measured force: no bias
    assert (out / "figures" / "theory-0.png").is_file()


def test_surface_error_floor_and_start_push(tmp_path: Path) -> None:
    axes = {"surface_error.tilt_deg": [0.0, 2.0], "surface_error.offset_m": [0.001]}
    theory, results, _ = _sweep(tmp_path, '"paper-levant"', "surface-error", {"simulation.duration_s": 2.0}, axes)
    for t, r in zip(theory, results, strict=True):
        # the tip stays on the true surface: its error is at least the plan's distance from it
        assert float(r["rms_position_error_m"]) >= float(t["predicted_position_error_floor_m"])
        # n . J^-T Kp J^-1 n delta: 26.7 N for Levant's Kp = 1850 and a plan 1 mm off
        assert float(t["predicted_start_push_N"]) == pytest.approx(26.7, abs=0.2)


def test_stiffness_theory(tmp_path: Path) -> None:
    axes = {"surface.stiffness_N_per_m": [1e5, 1e6]}
    theory, results, _ = _sweep(tmp_path, '"paper-levant"', "stiffness", {"simulation.duration_s": 1.5}, axes)
    for t, r in zip(theory, results, strict=True):
        assert float(t["stiffness_limit_N_per_m"]) == pytest.approx(1.81e6, rel=0.05)  # the plan's lightest posture
        static = float(t["predicted_static_penetration_m"])
        assert 0.9 * static <= float(r["max_penetration_m"]) <= 1.5 * static


def test_a_theory_needs_its_axis(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "paper-levant"\ntheory = "contact-lift"\n[axes]\n"simulation.duration_s" = [0.2]\n')
    with pytest.raises(InputError, match=r"theory: 'contact-lift' draws its prediction along surface\.friction"):
        load_study(str(bad))


def test_contact_lift_draws_each_contacts_own_line_and_no_other(tmp_path: Path) -> None:
    """A study of two scenarios, the default (elliptic) contact and a pyramidal one, over mu:
    each scenario's figures get the lift-off of its own contact (the pyramidal cone's friction
    rows take the normal row's damping, b = 2 / (d t_c)); no line for a contact no point uses."""
    from mjforce.scenario.scenario import load
    from mjforce.scenario.show import scenario_toml
    from mjforce.study import theories

    pyr = tmp_path / "pyramidal.toml"
    pyr.write_text(scenario_toml(load("paper-levant", ['contact.cone="pyramidal"', 'name="levant-pyramidal"'])))
    study = tmp_path / "s.toml"
    study.write_text(f'scenario = ["paper-levant", "{pyr}"]\ntheory = "contact-lift"\n[axes]\n'
                     '"surface.friction" = [0.1, 0.2]\n')  # fmt: skip
    th = theories.contact_lift(load_study(str(study)), [])
    label = "predicted lift-off (rho = 1)"
    assert th.overlay["lines"] == {} and set(th.overlays) == {"paper-levant", str(pyr)}
    assert all(set(o["lines"]) == {label} for o in th.overlays.values())  # no line of MuJoCo's defaults
    elliptic, pyramidal = (th.overlays[k]["lines"][label][None] for k in ("paper-levant", str(pyr)))
    b = {r["case"].split(",")[0]: r["friction_damping_per_s"] for r in th.table}
    assert b["paper-levant"] == 100.0 and b[str(pyr)] == pytest.approx(2.0 / (0.7 * 2e-4), rel=1e-12)
    assert elliptic / pyramidal == pytest.approx(b[str(pyr)] / b["paper-levant"], rel=1e-12)  # rho is linear in b_f
    one = tmp_path / "one.toml"
    one.write_text('scenario = "paper-levant"\ntheory = "contact-lift"\n[axes]\n"surface.friction" = [0.1, 0.2]\n')
    single = theories.contact_lift(load_study(str(one)), [])
    assert single.overlays == {} and single.overlay["lines"][label][None] == pytest.approx(elliptic, rel=1e-12)
