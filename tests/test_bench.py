"""Issue 6: the benchmark runs and writes valid JSON (no timing thresholds here: they live in
the benchmark's own report, measured side by side)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjforce.engine.stages import FUSED, WHOLE


@pytest.mark.slow
def test_bench_quick_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [sys.executable, "-m", "mjforce", "bench", "--quick", "--json", str(out), "--estimators",
         "levant-implicit+momentum", "--controllers", "explicit-force"], capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    names = [c["case"] for c in report["cases"]]
    assert names[:4] == ["(a) MuJoCo's C loop", "(a) MuJoCo's C loop, UR5 scene", "(a) raw MuJoCo",
                         "(a) raw MuJoCo, UR5 scene"]  # fmt: skip
    # the paper's schemes, and the Levant scheme with the composed estimators and a control law at both
    # rates (and the law on the UR5)
    assert sum(n.startswith("(b)") for n in names) == 7 and sum(n.startswith("(c)") for n in names) == 4
    assert "(b) paper-levant-1khz with levant-implicit+momentum" in names
    assert "(b) paper-levant-1khz with explicit-force" in names and "(c) paper-levant with explicit-force" in names
    assert sum(n.startswith("(d) ur5") for n in names) == 4  # the UR5's three, and the law on it
    assert "(d) ur5-sphere-levant with explicit-force" in names
    for c in report["cases"]:
        assert c["median_s"] > 0 and c["ratio_to_raw"] > 0 and c["realtime_factor"] > 0 and c["ratio_to_c_loop"] > 0
        # each case's ratios are to the raw stepping and to MuJoCo's C loop of its own scene
        ur5 = "ur5" in c["case"].lower()
        assert c["raw_case"] == ("(a) raw MuJoCo, UR5 scene" if ur5 else "(a) raw MuJoCo")
        assert c["c_loop_case"] == ("(a) MuJoCo's C loop, UR5 scene" if ur5 else "(a) MuJoCo's C loop")
    assert report["cases"][0]["ratio_to_c_loop"] == 1.0
    # a law's and an estimator's cases beside their scheme's own: the medians' and the fastest repeats' ratios
    beside = {c["case"]: c for c in report["cases"] if "base_case" in c}
    assert set(beside) == {n for n in names if " with " in n}
    law = beside["(d) ur5-sphere-levant with explicit-force"]
    assert law["base_case"] == "(d) ur5-sphere-levant, control = physics step"
    own = next(c for c in report["cases"] if c["case"] == law["base_case"])
    assert law["fastest_ratio_to_base"] == min(law["seconds"]) / min(own["seconds"])
    rounds = [a / b for a, b in zip(law["seconds"], own["seconds"], strict=True)]  # each round's two runs
    assert law["paired_ratio_to_base"] == pytest.approx(statistics.median(rounds))
    assert beside["(b) paper-levant-1khz with explicit-force"]["base_case"] == "(b) paper-levant-1khz"
    assert "beside the scheme's own case" in r.stdout
    # each law's compiled step alone beside the hybrid law's, on both robots
    kernels = {(k["scenario"], k["controller"]): k for k in report["kernels"]}
    assert set(kernels) == {(s, c) for s in ("paper-levant", "ur5-sphere-levant") for c in ("hybrid", "explicit-force")}
    for s in ("paper-levant", "ur5-sphere-levant"):
        law, own = kernels[s, "explicit-force"], kernels[s, "hybrid"]
        assert law["ns_per_step"] > 0 and own["ratio_to_hybrid"] == 1.0
        assert law["ratio_to_hybrid"] == pytest.approx(law["ns_per_step"] / own["ns_per_step"])
    assert "compiled step alone" in r.stdout
    for c in report["cases"][4:]:
        b = c["breakdown_us_per_control_step"]
        # built-in plugins on the fast path: whole steps (one compiled call from the estimator to the
        # next step's sensors), and the fused step (the estimator to the record) where Python looks
        middle = {"estimator", "sources", "controller", "record"} if "Python path" in c["case"] else {FUSED, WHOLE}
        assert {"physics", "sensors", "model terms", *middle, "verdict", "recording"} == set(b)
        assert all(v > 0 for k, v in b.items() if k != "recording") and b["recording"] >= 0
        assert (b["recording"] > 0) == ("+rrd" in c["case"])
        assert c["peak_memory_MB"] > 0
        assert c["fast_path"] is c["whole_steps"] is ("Python path" not in c["case"])
    assert set(report["compile_s"]) == {"paper-gpi", "paper-levant", "ur5-sphere-gpi", "ur5-sphere-levant",
                                        "paper-levant-1khz with levant-implicit+momentum",
                                        "paper-levant with levant-implicit+momentum",
                                        "paper-levant-1khz with explicit-force",
                                        "paper-levant with explicit-force",
                                        "ur5-sphere-levant with explicit-force"}  # fmt: skip
    assert set(report["targets"]) == {
        "(b) 1 kHz control <= 1.1 x raw",
        "(b) with the recording <= 1.2 x raw",
        "(c) control = physics <= 2.5 x raw",
        "(d) the UR5 at control = physics <= 2.2 x raw",
    }
    assert "x raw" in r.stdout


def test_record_every_bounds_the_rows(tmp_path: Path) -> None:
    """Memory grows with what is recorded: one row in ten recorded gives a tenth of the rows,
    and the last step is always kept."""
    from mjforce.scenario.build import build
    from mjforce.scenario.scenario import load

    sim = build(load("paper-levant-1khz", ["simulation.duration_s=0.5", "simulation.record_every=10"]))
    r = sim.run()
    t = r.series["t_s"]
    assert len(t) == 51 and t[-1] == pytest.approx(0.5) and t[1] == pytest.approx(0.01)
    assert all(len(v) == 51 for v in r.series.values())
    assert np.allclose(r.series["qd_rad"][1], sim.task.reference(0.01).qd)


def test_bench_names_an_unknown_estimator(capsys: pytest.CaptureFixture[str]) -> None:
    from mjforce.cli import main

    assert main(["bench", "--quick", "--estimators", "kalmn"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjforce: error: --estimators: unknown estimator 'kalmn'") and "\n" not in err


def test_bench_names_an_unknown_controller(capsys: pytest.CaptureFixture[str]) -> None:
    from mjforce.cli import main

    assert main(["bench", "--quick", "--controllers", "impedence"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjforce: error: --controllers: unknown controller 'impedence'") and "\n" not in err
