"""Issue 20: results that cannot mislead (metrics windows, verdicts, warnings in studies), runs
that survive how they are stopped or fail to write, and a CLI that helps."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mjforce.cli import main
from mjforce.errors import InputError, OutputError
from mjforce.outputs.files import comparison_table, run_scenario
from mjforce.scenario import scenario
from mjforce.scenario.build import build
from mjforce.study.sweeps import summary, warning_lines

MJFORCE = [sys.executable, "-m", "mjforce"]


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


# -- 1. metrics that say what they cover -------------------------------------------------------
def test_a_too_short_window_falls_back_to_the_whole_run() -> None:
    """paper-gpi over 1 s with t_eval = 1 s: a one-step window, so the metrics cover the whole
    run (as the warning says), and say so; a 2 s run keeps its window."""
    short = scenario.load("paper-gpi", ["simulation.duration_s=1.0"])
    assert any("fewer than 100" in w and "the metrics cover the whole run" in w for w in short.warnings)
    m = build(short).run().metrics
    assert m["metrics_window"] == "whole run" and m["metrics_steps"] == 10001
    assert m["rms_force_error_N"] < m["max_force_error_N"]  # not one sample: RMS below the max
    longer = build(scenario.load("paper-gpi", ["simulation.duration_s=2.0"])).run().metrics
    assert longer["metrics_window"] == "from t_eval_s" and longer["metrics_steps"] == 10001


# -- 2. verdicts beside numbers ------------------------------------------------------------------
def test_meets_targets_is_written_tabulated_and_configurable(tmp_path: Path, capsys) -> None:
    sets = ["simulation.duration_s=1.5"]
    miss = run_scenario(scenario.load("paper-gpi", sets), tmp_path / "a", series=False).metrics
    assert miss["meets_targets"] is False and _metrics(tmp_path / "a")["meets_targets"] is False
    loose = ["targets.rms_force_error_N=1000", "targets.rms_position_error_m=1", "targets.contact_lost_s=5"]
    met = run_scenario(scenario.load("paper-gpi", [*sets, *loose]), tmp_path / "b", series=False).metrics
    assert met["meets_targets"] is True and met["targets"]["rms_force_error_N"] == 1000
    md, rows = comparison_table({"a": miss, "b": met})
    assert ["meets_targets", "no", "yes"] in rows and "| meets_targets | no | yes |" in md
    assert main(["run", "paper-gpi", "--set", "simulation.duration_s=1.5", "--out", str(tmp_path / "c"),
                 "--no-rrd", "--quiet"]) == 0  # fmt: skip
    assert "MISSES THE TARGETS" in capsys.readouterr().out


def test_study_results_carry_verdicts_and_warnings_and_ties_read_as_ties(tmp_path: Path) -> None:
    rows = [
        {"index": 0, "status": "ok", "rms_position_error_m": 1e-3, "meets_targets": True, "warnings": "w 1 s | x"},
        {"index": 1, "status": "ok", "rms_position_error_m": 1e-3, "meets_targets": False, "warnings": "w 2 s"},
        {"index": 2, "status": "ok", "rms_position_error_m": 2e-3, "meets_targets": True, "warnings": ""},
    ]
    text = summary(rows)
    assert "2 meet the targets" in text and "best 0.001 (a tie of 2 points: 0, 1)" in text
    lines = warning_lines(rows)
    assert lines[0].startswith("warning (2 points: 0, 1): w 1 s") and len(lines) == 2
    study = tmp_path / "s.toml"
    study.write_text('scenario = "paper-levant"\n[axes]\n"simulation.duration_s" = [0.3, 0.4]\n')
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"]) == 0
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    assert {"meets_targets", "contact_lost", "warnings"} <= set(header)


def test_stability_exits_1_when_it_predicts_instability(capsys) -> None:
    assert main(["stability", "paper-gpi"]) == 1
    assert "UNSTABLE" in capsys.readouterr().out
    assert main(["stability", "gpi-lambda50"]) == 0


# -- 3. stopping and failing are safe -------------------------------------------------------------
def _started(out: Path, proc: subprocess.Popen, seconds: float) -> None:
    t0 = time.monotonic()
    while not out.exists() and proc.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    time.sleep(seconds)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_stop_signal_writes_what_was_recorded(tmp_path: Path, sig: int, code: int) -> None:
    """SIGTERM and SIGHUP end a run as Ctrl-C does: status interrupted, outputs written, the
    signal's exit code; or, if the loop never began, no folder at all."""
    out = tmp_path / "run"
    proc = subprocess.Popen([*MJFORCE, "run", "paper-gpi", "--set", "simulation.duration_s=200", "--out", str(out),
                             "--no-rrd", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    _started(out, proc, 2.0)  # the loop has begun by then (the folder is made just before it)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    if out.exists():
        m = _metrics(out)
        assert m["status"] == "interrupted" and m["outputs"] == "complete" and m["t_end_s"] > 0
        assert signal.Signals(sig).name in m["reason"] and "user" not in m["reason"]  # the signal, named
        assert m["meets_targets"] is None and isinstance(m["targets_so_far"], bool)
        assert not [p for p in out.rglob("*.tmp")]
    else:
        assert b"nothing written" in err


def test_an_interrupted_run_has_no_verdict_and_says_what_its_metrics_cover() -> None:
    """paper-levant stopped at 2 s of 3 by a SIGTERM: not "MISSES THE TARGETS" (it was stopped,
    and meets them so far), but no verdict, the window its metrics cover, and what they say."""
    from mjforce import api
    from mjforce.cli import _summary

    looks = [0]

    def stop() -> str:  # asked every 50 control steps (5 ms at the paper's rate)
        looks[0] += 1
        return "SIGTERM: terminated by a timeout, a job scheduler or kill" if looks[0] > 400 else ""

    r = api.run("paper-levant", set={"simulation.duration_s": 3.0}, stop=stop)
    m = r.metrics
    assert r.status == "interrupted" and m["reason"].startswith("SIGTERM")
    assert m["meets_targets"] is None and m["targets_so_far"] is True
    assert m["metrics_window_s"][0] == 1.0 and m["metrics_window_s"][1] == pytest.approx(2.0, abs=0.01)
    line = _summary(SimpleNamespace(metrics=m, scenario=r.scenario, folder=Path("x")))
    assert "MISSES" not in line and "no verdict" in line and "within the targets" in line and "of 3 s" in line
    table, _ = comparison_table({"paper-levant": m})
    assert "no verdict (interrupted; within them so far)" in table
    finished = api.run("paper-levant", set={"simulation.duration_s": 2.0}).metrics
    assert finished["meets_targets"] is True and finished["targets_so_far"] is None


def test_the_comparison_says_which_limit_contact_lost_means() -> None:
    """comparison.md: "contact lost: no" beside 0.162 s out of contact reads as a contradiction
    unless the limit it was held to is in the table: each run's own."""
    runs = {
        "a": {"status": "ok", "contact_lost": False, "contact_lost_s": 0.162, "contact_loss_limit_s": 0.2},
        "b": {"status": "ok", "contact_lost": True, "contact_lost_s": 0.162, "contact_loss_limit_s": 0.1},
    }
    md, rows = comparison_table(runs)
    assert "| contact lost | no | yes |" in md
    assert "| contact lost: more out of contact than [s] | 0.200 | 0.100 |" in md
    labels = [r[0] for r in rows]
    assert labels.index("contact lost: more out of contact than [s]") == labels.index("contact lost") + 1


def test_a_failed_write_names_the_file_and_keeps_the_metrics(tmp_path: Path, monkeypatch) -> None:
    """A full disk while the series are written: one error naming the file and the space, no
    temporary file, metrics.json kept (saying the outputs are incomplete)."""

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    import pyarrow.parquet as pq

    monkeypatch.setattr(pq, "write_table", full)
    out = tmp_path / "run"
    with pytest.raises(OutputError, match=r"timeseries\.parquet: could not be written \(No space left on device; nee"):
        run_scenario(scenario.load("paper-levant", ["simulation.duration_s=0.2"]), out)
    assert _metrics(out)["outputs"].startswith("incomplete: ")
    assert (out / "scenario.json").is_file() and not list(out.glob(".*.tmp"))
    assert not (out / "timeseries.parquet").exists()
    assert main(["run", "paper-levant", "--set", "simulation.duration_s=0.2", "--out", str(tmp_path / "cli"),
                 "--no-rrd", "--quiet"]) == 1  # fmt: skip


def test_an_empty_output_folder_is_not_in_the_way(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    run_scenario(scenario.load("paper-levant", ["simulation.duration_s=0.1"]), tmp_path / "empty", series=False)
    with pytest.raises(InputError, match="output folder already exists"):
        run_scenario(scenario.load("paper-levant", ["simulation.duration_s=0.1"]), tmp_path / "empty")


# -- 6. a CLI that helps --------------------------------------------------------------------------
def test_version_and_help(capsys) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("mjforce ")
    assert main([]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("mjforce: error: no command given; one of: validate-model, run,")
        and "mjforce: mjforce" not in err
    )
    assert main(["--help"]) == 0
    assert "hybrid position/force control" in capsys.readouterr().out


def test_did_you_mean(capsys) -> None:
    for argv, hint in [
        (["run", "paper-levnt"], "did you mean 'paper-levant'?"),
        (["run", "paper-gpi", "--set", "estimator.params.lambda=3"], "did you mean 'Lambda'?"),
        (["run", "paper-gpi", "--set", "estimator.name=gp"], "did you mean 'gpi'?"),
        (["sweep", "gpi-rat"], "did you mean 'gpi-rate'?"),
    ]:
        assert main(argv) == 2
        assert hint in capsys.readouterr().err


def test_compare_names_the_scenario_and_per_joint_gains_fit(capsys) -> None:
    assert main(["compare", "paper-gpi", "paper-levant", "--set", "estimator.params.Lambda=50"]) == 2
    assert capsys.readouterr().err.startswith("mjforce: error: paper-levant: ")
    with pytest.raises(InputError, match=r"Kp must be one number or 2 numbers \(one per joint\)"):
        build(scenario.load("paper-gpi", ["controller.params.Kp=[1000.0]"]))


def test_list_shows_whole_first_paragraphs(capsys) -> None:
    assert main(["list"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("dirty-derivative"))
    assert not line.rstrip().endswith("rule:")


@pytest.mark.parametrize(
    ("name", "sets"),
    [
        ("paper-levant", []),
        ("ur5-sphere-gpi-friction", []),
        ("paper-levant-1khz", ["observer.name=momentum"]),
        ("ur5-freeform-gpi", []),
    ],  # a whole task: its height field's file found from the copy
)
def test_show_prints_a_file_that_runs_as_the_original(tmp_path: Path, capsys, name: str, sets: list[str]) -> None:
    assert main(["show", name, *(f"--set={s}" for s in sets)]) == 0
    text = capsys.readouterr().out
    assert "[estimator.params]" in text and "#" in text  # the plugins' defaults, with their meaning
    # each parameter's comment is its own line of the Config's docstring, not the next one's too
    assert "discretization = " in text or "Lambda = " in text
    for line in text.splitlines():
        if "=" in line and "#" in line and not line.startswith("#"):
            assert line.count(": ") <= 2, line
    assert ("[observer.params]" in text) == bool(sets)
    copy = tmp_path / "copy.toml"
    copy.write_text(text)
    short = ["simulation.duration_s=0.2", *sets]
    a = build(scenario.load(name, short)).run()
    b = build(scenario.load(str(copy), ["simulation.duration_s=0.2"])).run()
    for key, x in a.series.items():
        assert np.array_equal(x, b.series[key], equal_nan=True), key


# -- 4. long runs announce themselves -----------------------------------------------------------
def test_long_runs_say_how_long(monkeypatch) -> None:
    from mjforce.engine import simulation
    from mjforce.engine.stages import Stages
    from mjforce.scenario import budget

    long = scenario.load("paper-levant", ["simulation.duration_s=10000", "task.tf_s=10"])
    assert "about 22 min predicted" in budget.long_run(long, build(long))
    assert budget.long_run(scenario.load("paper-levant"), build(scenario.load("paper-levant"))) == ""
    heard: list[str] = []
    compile_ = Stages.compile

    def slow_compile(self) -> float:  # a first run's compile, made slow enough to be said
        time.sleep(0.3)
        return compile_(self)

    monkeypatch.setattr(Stages, "compile", slow_compile)
    monkeypatch.setattr(simulation, "COMPILE_NOTICE_S", 0.05)
    monkeypatch.setattr(simulation, "RATE_AFTER_S", 0.0)
    monkeypatch.setattr(simulation, "LONG_RUN_S", 0.0)
    build(scenario.load("paper-levant", ["simulation.duration_s=0.3"])).run(say=heard.append)
    assert heard[0].startswith("compiling kernels") and "to go at this run's rate" in heard[1]


# -- 5. values checked against the run they are in ---------------------------------------------
@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["sensors.force_delay_steps=2000", "simulation.duration_s=0.1"], r"sensors\.force_delay_steps = 2000 control"),
        (["simulation.record_every=5000", "simulation.duration_s=0.1"], r"simulation\.record_every = 5000 control"),
        (["simulation.contact_loss_fails=true", "simulation.contact_loss_limit_s=20"], r"could never end it"),
    ],
)
def test_values_that_cannot_make_sense_for_the_run(sets: list[str], message: str) -> None:
    with pytest.raises(InputError, match=message):
        scenario.load("paper-levant", sets)


def test_an_unquoted_dotted_axis_key_gets_a_hint(tmp_path: Path, capsys) -> None:
    study = tmp_path / "s.toml"
    study.write_text('scenario = "paper-levant"\n[axes]\nestimator.params.lipschitz = [1.0, 2.0]\n')
    assert main(["sweep", str(study), "--out", str(tmp_path / "o")]) == 2
    assert 'must be quoted, "estimator.params' in capsys.readouterr().err


def test_an_unknown_option_is_named(capsys) -> None:
    assert main(["--foo"]) == 2
    assert capsys.readouterr().err.strip() == "mjforce: error: unknown option '--foo' (see mjforce --help)"


def test_a_study_stopped_by_sigterm_keeps_its_points_and_resumes(tmp_path: Path) -> None:
    study = tmp_path / "s.toml"
    study.write_text('scenario = "paper-levant"\n[axes]\n"simulation.duration_s" = [2.0, 2.1, 2.2, 2.3, 2.4, 2.5]\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([*MJFORCE, "sweep", str(study), "--out", str(out), "--workers", "1", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    t0 = time.monotonic()
    while not list(out.glob("points/*/metrics.json")) and time.monotonic() - t0 < 120:
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    done = len(list(out.glob("points/*/metrics.json")))
    assert 1 <= done < 6
    assert main(["sweep", str(study), "--out", str(out), "--resume", "--workers", "1", "--quiet"]) == 0
    assert len((out / "results.csv").read_text().splitlines()) == 7


def test_a_truncated_recording_does_not_look_whole(tmp_path: Path) -> None:
    from mjforce.outputs.recording import rrd_is_whole

    out = tmp_path / "run"
    assert main(["run", "paper-levant", "--set", "simulation.duration_s=0.3", "--out", str(out), "--quiet"]) == 0
    rrd = out / "recording.rrd"
    assert rrd_is_whole(rrd)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])  # what a full disk leaves
    assert not rrd_is_whole(cut)
