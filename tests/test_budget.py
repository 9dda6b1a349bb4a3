"""Issue 10: runs that cannot fit in memory or on disk are refused before anything is written;
runs that fit still run; plugin switches by --set use the new plugin's defaults."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mjforce.cli import main
from mjforce.errors import InputError
from mjforce.scenario import budget
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

QUIET = ["--quiet", "--set", "outputs.figures=false"]


def test_a_record_larger_than_memory_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["run", "paper-levant", "--out", str(out), "--set", "simulation.duration_s=1e6", *QUIET])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "simulation.record_every" in err and "of memory" in err and "is available" in err
    assert "1,000,000,002 rows" in err  # how much it needs
    assert not out.exists()


def test_the_suggested_record_every_fits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The message's advice is checked by the same rule: following it passes the check."""
    main(["run", "paper-levant", "--out", str(tmp_path / "a"), "--set", "simulation.duration_s=1e6", *QUIET])
    err = capsys.readouterr().err
    every = int(err.split("simulation.record_every >= ")[1].split()[0])
    sc = load("paper-levant", ["simulation.duration_s=1e6", f"simulation.record_every={every}"])
    budget.check([(sc, build(sc))], tmp_path / "b", None)  # does not raise


def test_a_compare_adds_up_its_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sc = load("paper-levant", ["simulation.duration_s=100"])
    sim = build(sc)
    one = budget.needs(sc, sim, False).memory
    monkeypatch.setattr(budget, "available_memory", lambda: budget.BASE_MEMORY + 1.5 * one)
    budget.check([(sc, sim)], tmp_path, None)
    with pytest.raises(InputError, match="of memory"):
        budget.check([(sc, sim), (sc, sim)], tmp_path, None)


def test_files_larger_than_the_free_disk_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(budget, "free_disk", lambda p: (2e6, 1))
    out = tmp_path / "out"
    code = main(["run", "paper-levant", "--out", str(out), "--set", "simulation.duration_s=10", *QUIET])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert str(out) in err and "timeseries.parquet" in err and "2 MB is free" in err
    assert "outputs.csv" not in err and "outputs.figures" not in err  # both off here: not said to help
    assert not out.exists()
    code = main(["run", "paper-levant", "--out", str(out), "--set", "simulation.duration_s=10",
                 "--set", "outputs.csv=true", *QUIET])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and "timeseries.csv" in err and "outputs.csv = false" in err, err
    code = main(["run", "paper-levant", "--out", str(out), "--set", "simulation.duration_s=10", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "outputs.figures = false" in err, err  # figures on: their 5 MB could go
    # without the CSV and the recording the same run fits
    code = main(["run", "paper-levant", "--out", str(out), "--set", "simulation.duration_s=0.5",
                 "--set", "outputs.csv=false", "--no-rrd", *QUIET])  # fmt: skip
    assert code == 0, capsys.readouterr().err


def test_the_estimates_bound_a_real_runs_files(tmp_path: Path) -> None:
    """Each file's estimate is at least its real size, and not wildly more (within 3x)."""
    out = tmp_path / "out"
    sets = ["simulation.duration_s=2", "outputs.csv=true"]
    assert main(["run", "paper-levant", "--out", str(out), *(a for s in sets for a in ("--set", s)), "--quiet"]) == 0
    sc = load("paper-levant", sets)
    n = budget.needs(sc, build(sc), True)
    figures = sum(p.stat().st_size for p in (out / "figures").iterdir())
    for est, real in (
        (n.series, (out / "timeseries.parquet").stat().st_size),
        (n.csv, (out / "timeseries.csv").stat().st_size),
        (n.rrd, (out / "recording.rrd").stat().st_size),
        (n.figures, figures),
    ):
        assert real <= est, (real, est)
    assert n.series <= 3 * (out / "timeseries.parquet").stat().st_size
    assert n.csv <= 3 * (out / "timeseries.csv").stat().st_size


@pytest.mark.slow
def test_a_long_run_whose_record_fits_runs(tmp_path: Path) -> None:
    """An hour simulated with every step recorded (3.6 M rows, about 1.1 GB) passes the check;
    a minute of the same hour-long task is run to the end."""
    out = tmp_path / "long"
    args = ["run", "paper-levant", "--out", str(out), "--no-rrd", *QUIET, "--set", "simulation.duration_s=3600",
            "--set", "task.tf_s=3600", "--set", "outputs.csv=false"]  # fmt: skip
    sc = load("paper-levant", ["simulation.duration_s=3600", "task.tf_s=3600"])
    budget.check([(sc, build(sc))], out, None)
    # running the whole hour takes many minutes: the run is its first minute, one row in ten
    args[args.index("simulation.duration_s=3600")] = "simulation.duration_s=60"
    assert main([*args, "--set", "simulation.record_every=10"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["t_end_s"] == pytest.approx(60.0)


def test_a_plugin_switched_by_set_runs_with_its_defaults(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "truth"
    args = ["run", "paper-levant", "--out", str(out), "--no-rrd", *QUIET, "--set", "simulation.duration_s=0.3"]
    assert main([*args, "--set", "estimator.name=truth"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "estimator.params" in line]
    assert len(err) == 1, err  # said once
    assert "'truth' replaces the file's 'levant'" in err[0]
    assert "(discretization, gains, lipschitz, order)" in err[0]
    m = json.loads((out / "metrics.json").read_text())
    assert m["estimator"] == "truth" and m["rms_velocity_error_rad_s"] == 0.0
    assert any("replaces the file's 'levant'" in w for w in m["warnings"])
    # the controller too; parameters given by --set for the new plugin are used
    out2 = tmp_path / "gpi"
    code = main(["run", "paper-levant", "--out", str(out2), "--no-rrd", *QUIET, "--set", "simulation.duration_s=0.3",
                 "--set", "estimator.name=gpi", "--set", "estimator.params.Lambda=50"])  # fmt: skip
    assert code == 0
    scenario = json.loads((out2 / "scenario.json").read_text())
    assert scenario["estimator.params"] == {"Lambda": 50}
    capsys.readouterr()
    assert main([*args[:3], str(tmp_path / "pd"), *args[4:], "--set", "controller.name=pd"]) == 0
    assert "'pd' replaces the file's 'hybrid'" in capsys.readouterr().err


def test_a_plugin_without_parameters_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "paper-levant", "--out", str(tmp_path / "x"), *QUIET,
                 "--set", "estimator.name=truth", "--set", "estimator.params.gain=1"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "estimator.params.gain: unknown parameter 'gain'; 'truth' takes no parameters" in err[0]
    assert "known: " not in err[0]
