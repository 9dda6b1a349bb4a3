"""Issue 22 (part): ``mjforce tune``: space files checked like scenario files, trials on the
sweep's workers, reproducible, resumable, with a runnable best.toml and held-out checks."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mjforce.cli import main
from mjforce.scenario.scenario import load
from mjforce.study import tune

SPACE = """scenario = "gpi-lambda50-1khz"
trials = 3
seed = 0
[set]
"simulation.duration_s" = 0.3
"simulation.t_eval_s" = 0.1
[params]
"estimator.params.Lambda" = { log = [30, 120] }
"controller.params.kFi" = { range = [0.2, 2.0] }
[objective]
rms_force_error_N = 1.0
rms_position_error_m = 1000.0
[[validate]]
"force.value_N" = 30.0
"force.profile" = "constant"
"""


def _trials(folder: Path) -> list[dict[str, str]]:
    with open(folder / "trials.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("seed = 0", "sed = 0"), "sed: unknown key (did you mean 'seed'?)"),
        (("log = [30, 120]", "log = [0, 120]"), "params.estimator.params.Lambda: log = [0, 120] needs 0 < lo < hi"),
        (
            ("range = [0.2, 2.0]", "range = [2.0, 0.2]"),
            "params.controller.params.kFi: range = [2.0, 0.2] needs lo < hi",
        ),
        (
            ("rms_force_error_N = 1.0", "rms_force_eror_N = 1.0"),
            "objective.rms_force_eror_N: not a metric (did you mean",
        ),
        (("seed = 0", 'seed = 0\nsampler = "cmaes"\n[params2]'), "params2: unknown key"),
        (('"estimator.params.Lambda"', '"estimator.params.Lamda"'), "estimator.params.Lamda"),
        (("trials = 3", "trials = 0"), "trials: must be a whole number >= 1"),
        (('"force.value_N" = 30.0', '"force.value_N" = -30.0'), "validate[0]: "),
    ],
)
def test_bad_space_files_are_one_keyed_line_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: tuple[str, str], message: str
) -> None:
    space = tmp_path / "space.toml"
    space.write_text(SPACE.replace(*edit))
    assert main(["tune", str(space), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"mjforce: error: {space}: ") and message in err and "\n" not in err, err
    assert not (tmp_path / "out").exists()


def test_choices_need_a_sampler_that_takes_them(tmp_path: Path) -> None:
    space = tmp_path / "space.toml"
    space.write_text(SPACE.replace("seed = 0", 'seed = 0\nsampler = "cmaes"').replace(
        '{ range = [0.2, 2.0] }', "[0.5, 1.0]"))  # fmt: skip
    with pytest.raises(tune.InputError, match="needs sampler 'tpe' or 'random'"):
        tune.load(space)


def test_a_list_of_whole_numbers_stays_whole_numbers(tmp_path: Path) -> None:
    """A plugin's integer parameter tuned over choices (the filtering order, say) is checked
    and built with its own values, not as floats."""
    space = tmp_path / "space.toml"
    space.write_text(SPACE.replace("gpi-lambda50-1khz", "paper-levant-1khz").replace(
        '"estimator.params.Lambda" = { log = [30, 120] }',
        '"estimator.params.order" = [2, 3]\n"estimator.params.lipschitz" = { log = [0.5, 2.0] }'))  # fmt: skip
    loaded = tune.load(space)
    assert [p.choices for p in loaded.params if p.kind == "choices"] == [(2, 3)]


def test_a_tuning_writes_a_runnable_best_and_repeats_and_resumes(tmp_path: Path, capsys) -> None:
    """trials.csv, best.toml (a scenario holding the best trial's keys, which runs), the
    held-out table and Optuna's plots; the same seed gives the same trials; --resume goes on
    from the trials already told."""
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    a, c = tmp_path / "a", tmp_path / "c"
    assert main(["tune", str(space), "--out", str(a), "--workers", "1", "--quiet"]) == 0
    rows = _trials(a)
    assert [r["state"] for r in rows] == ["COMPLETE"] * 3
    best = min(rows, key=lambda r: float(r["objective"]))
    sc = load(str(a / "best.toml"))
    assert sc["estimator.params"]["Lambda"] == pytest.approx(float(best["estimator.params.Lambda"]), rel=1e-12)
    assert sc["controller.params"]["kFi"] == pytest.approx(float(best["controller.params.kFi"]), rel=1e-12)
    # its own name and description: not the scenario's, which describe the values before tuning
    assert sc.name == "gpi-lambda50-1khz-tuned" and "Lambda = 50" not in sc["description"]
    lam = sc["estimator.params"]["Lambda"]
    assert "tuned by mjforce tune (space.toml: trial" in sc["description"] and repr(lam) in sc["description"]
    with open(a / "validate.csv") as f:
        cases = [r["case"] for r in csv.DictReader(f)]
    assert cases == ["tuned", "validate[0]"] and (a / "figures" / "history.png").is_file()
    same = ["estimator.params.Lambda", "controller.params.kFi", "objective"]
    # a second tuning, stopped after 2 trials: the same trials as the first's (the same seed gives
    # the same trials); then resumed, it goes on where it stopped
    assert main(["tune", str(space), "--out", str(c), "--workers", "1", "--trials", "2", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["tune", str(space), "--out", str(c), "--workers", "1", "--quiet"]) == 2  # exists: needs --resume
    said = capsys.readouterr()
    assert "trials of" not in said.out and "already exists" in said.err  # refused before its start line
    assert main(["tune", str(space), "--out", str(c), "--workers", "1", "--resume", "--quiet"]) == 0
    resumed = _trials(c)  # after the resume TPE's own random state is new: the third trial is its own
    assert len(resumed) == 3 and [[r[k] for k in same] for r in resumed[:2]] == [[r[k] for k in same] for r in rows[:2]]


def test_failed_and_contact_losing_trials_score_the_penalty(tmp_path: Path) -> None:
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    sp = tune.load(space)
    good = {"status": "ok", "contact_lost": False, "rms_force_error_N": 0.5, "rms_position_error_m": 2e-4}
    assert tune.score(sp, good) == (pytest.approx(0.7), "")
    assert tune.score(sp, {**good, "status": "diverged", "reason": "x"})[0] == pytest.approx(sp.penalty + 0.7)
    lost = tune.score(sp, {**good, "contact_lost": True, "contact_lost_s": 0.3})
    assert lost == (pytest.approx(sp.penalty + 0.7), "contact lost 0.3 s")
    worse = tune.score(sp, {**good, "contact_lost": True, "rms_force_error_N": 50.0})[0]
    assert worse > lost[0]  # failures stay ordered, for the sampler to learn from
    assert tune.score(sp, {**good, "rms_force_error_N": None})[0] == 2 * sp.penalty
    short_lift = {**good, "contact_lost_s": 0.004, "targets": {"contact_lost_s": 0.0}}
    assert tune.score(sp, short_lift) == (pytest.approx(0.7), "")
    strict = tune.Space(**{**sp.__dict__, "require_targets": True})
    assert tune.score(strict, short_lift) == (
        pytest.approx(sp.penalty + 0.7),
        "misses the targets: contact_lost_s 0.004 > 0",
    )


@pytest.mark.slow
def test_ray_runs_the_same_trials(tmp_path: Path) -> None:
    """--ray: the same batches on Ray's workers, so the same trials and scores as local workers."""
    import subprocess
    import sys

    import ray  # noqa: F401 - the optional extra mjforce[ray]; the test extra installs it

    space = tmp_path / "space.toml"
    space.write_text(SPACE.replace("trials = 3", "trials = 2"))
    runs = {}
    for label, extra in (("local", []), ("ray", ["--ray", "local"])):
        args = ["tune", str(space), "--out", str(tmp_path / label), "--workers", "2", "--quiet", *extra]
        r = subprocess.run([sys.executable, "-m", "mjforce", *args], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        runs[label] = [[row[k] for k in ("estimator.params.Lambda", "controller.params.kFi", "objective")]
                       for row in _trials(tmp_path / label)]  # fmt: skip
    assert runs["local"] == runs["ray"] and len(runs["ray"]) == 2


def test_the_example_spaces_load_and_the_api_tunes(tmp_path: Path) -> None:
    """Every space file under examples/ (the leaderboard's included) is a valid space."""
    import mjforce

    examples = Path(__file__).resolve().parent.parent / "examples"
    spaces = sorted(examples.glob("*.toml")) + sorted((examples / "leaderboard").glob("*.toml"))
    assert len(spaces) >= 7
    for f in spaces:
        assert tune.load(f).validate, f  # each is checked on a held-out case
    sp = tune.load(examples / "tune-gpi-1khz.toml")
    assert sp.trials == 45 and [p.key for p in sp.params] == ["estimator.params.Lambda", "controller.params.kFi"]
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    got = mjforce.tune(space, tmp_path / "api", workers=1, trials=2)
    assert set(got["best"]) == {"estimator.params.Lambda", "controller.params.kFi"} and got["objective"] > 0
    assert len(_trials(tmp_path / "api")) == 2 and "best objective" in got["summary"]


def test_a_best_trial_that_was_penalised_is_said_to_be(tmp_path: Path) -> None:
    """Targets no trial can meet: every trial penalised, and the summary says the best one is."""
    space = tmp_path / "space.toml"
    strict = SPACE.replace("trials = 3", "trials = 2\nrequire_targets = true").replace(
        '"simulation.t_eval_s" = 0.1', '"simulation.t_eval_s" = 0.1\n"targets.rms_force_error_N" = 1e-6'
    )
    space.write_text(strict)
    line = tune.finish(sp := tune.load(space), tune.tune(sp, tmp_path / "out", 1), tmp_path / "out")
    assert "PENALISED: " in line and "no trial went without a penalty" in line, line
