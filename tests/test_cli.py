"""Issue 4: ``mjforce run``, ``compare`` and ``list`` from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from mjforce.outputs.files import read_series

SHORT = ["--set", "simulation.duration_s=0.3", "--set", "simulation.t_eval_s=0.1", "--quiet"]
METRIC_KEYS = {
    "status",
    "scenario",
    "duration_s",
    "physics_dt_s",
    "control_dt_s",
    "t_eval_s",
    "rms_position_error_m",
    "max_position_error_m",
    "rms_force_error_N",
    "max_force_error_N",
    "rms_force_estimate_error_N",
    "rms_velocity_error_rad_s",
    "contact_lost_s",
    "max_penetration_m",
    "wall_time_s",
    "realtime_factor",
}
FIGURES = {"cartesian_tracking", "joint_velocity", "velocity_error", "position_error", "xy_path", "force"}


def mjforce(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mjforce", *args], capture_output=True, text=True, cwd=cwd)


def test_list_shows_scenarios_and_plugins() -> None:
    r = mjforce("list")
    assert r.returncode == 0, r.stderr
    for name in ("paper-gpi", "paper-levant", "gpi", "levant", "finite-difference", "dirty-derivative", "truth",
                 "realistic-levant", "paper-levant-1khz", "gpi-rate", "paper-monte-carlo"):  # fmt: skip
        assert name in r.stdout
    assert "hybrid" in r.stdout and "pd" in r.stdout


def test_a_built_in_name_wins_over_a_folder_of_that_name(tmp_path: Path) -> None:
    """Output folders are often named for their scenario or study: in such a working folder the
    built-in names still mean the built-ins (a path needs .toml or a folder in it)."""
    for name in ("paper-levant-1khz", "gpi-rate"):
        (tmp_path / name).mkdir()
    (tmp_path / "paper-gpi").write_text("not toml")
    assert mjforce("list", cwd=tmp_path).returncode == 0
    r = mjforce("run", "paper-levant-1khz", "--out", "o", "--no-rrd", *SHORT, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = mjforce("run", "./paper-levant-1khz", "--out", "o2", *SHORT, cwd=tmp_path)
    assert r.returncode == 2 and "is a folder" in r.stderr


def test_run_writes_metrics_series_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = mjforce("run", "paper-gpi", "--out", str(out), *SHORT, "--set", "outputs.csv=true")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert METRIC_KEYS <= set(m)
    assert m["status"] == "ok" and m["scenario"] == "paper-gpi" and m["duration_s"] == 0.3
    assert m["rms_force_estimate_error_N"] is not None  # GPI estimates the force
    z = read_series(out / "timeseries.parquet")
    assert len(z["t_s"]) == 301 and z["qdot_hat_rad_s"].shape == (301, 2) and z["joints_m"].shape == (301, 2, 3)
    assert z["in_contact"].dtype == bool
    lines = (out / "timeseries.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert "t_s" in header and "qdot_hat_rad_s[1]" in header and "joints_m[1][2]" in header
    # one number per cell, one column per component of every series (the joints' n x 3 too)
    assert len(header) == sum(int(np.prod(z[k].shape[1:])) for k in z)
    assert all(float(v) == float(v) or v == "nan" for v in lines[1].split(","))
    assert np.allclose(
        [float(v) for v in lines[-1].split(",")][header.index("joints_m[1][2]")], z["joints_m"][-1, 1, 2]
    )
    assert {p.stem for p in (out / "figures").glob("*.png")} == FIGURES
    assert json.loads((out / "scenario.json").read_text())["simulation.duration_s"] == 0.3
    assert (out / "recording.rrd").stat().st_size > 0  # every run writes a recording by default


def test_measured_force_gives_null_estimate_error(tmp_path: Path) -> None:
    out = tmp_path / "lev"
    r = mjforce("run", "paper-levant", "--out", str(out), *SHORT)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "metrics.json").read_text())["rms_force_estimate_error_N"] is None


def test_run_from_an_edited_copy_of_a_built_in(tmp_path: Path) -> None:
    src = Path(__file__).resolve().parent.parent / "mjforce" / "scenario" / "built_in" / "paper-levant-1khz.toml"
    text = src.read_text().replace("lipschitz = 1.0", "lipschitz = 2.0")
    # the model file is found in models/ even from a copy elsewhere
    (tmp_path / "mine.toml").write_text(text)
    r = mjforce("run", str(tmp_path / "mine.toml"), "--out", str(tmp_path / "o"), *SHORT)
    assert r.returncode == 0, r.stderr
    used = json.loads((tmp_path / "o" / "scenario.json").read_text())
    assert used["estimator.params"]["lipschitz"] == 2.0 and used["name"] == "mine"


def test_compare_writes_a_table_and_a_folder_per_scenario(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    r = mjforce("compare", "paper", "--out", str(out), *SHORT)
    assert r.returncode == 0, r.stderr
    for name in ("paper-gpi", "paper-levant"):
        assert (out / name / "metrics.json").is_file()
    md = (out / "comparison.md").read_text()
    assert "| metric | paper-gpi | paper-levant |" in md and "RMS force error [N]" in md
    assert "RMS position error [mm]" in r.stdout
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[0] == "metric,paper-gpi,paper-levant"
    assert {p.stem for p in (out / "figures").glob("*.png")} == {"compare_errors", "compare_force", "compare_xy_path"}
    assert (out / "recording.rrd").stat().st_size > 0  # one recording for all schemes


def test_bad_input_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "never"
    r = mjforce("run", "paper-gpi", "--out", str(out), "--set", "estimator.params.Lambda=-1")
    assert r.returncode == 2
    assert "estimator.params.Lambda" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    r = mjforce("run", "no-such-scenario")
    assert r.returncode == 2 and "no-such-scenario" in r.stderr


def test_the_summary_says_when_the_kernels_were_compiled() -> None:
    """A first run spends ~10 s compiling: its one-line summary says so (and that it is once)."""
    from types import SimpleNamespace

    from mjforce.cli import _summary

    metrics = {"status": "ok", "rms_position_error_m": 1e-4, "rms_force_error_N": 0.4,
               "rms_velocity_error_rad_s": 1e-5, "contact_lost_s": 0.0}  # fmt: skip
    o = SimpleNamespace(scenario=SimpleNamespace(name="x"), folder=Path("runs/x"), metrics=metrics)
    assert "compiled" not in _summary(o)
    metrics["compile_s"] = 0.2  # loaded from the cache
    assert "compiled" not in _summary(o)
    metrics["compile_s"] = 10.94
    line = _summary(o)
    assert "kernels compiled in 10.9 s (once" in line and line.endswith("-> runs/x")
