"""Issue 21 (part): the public Python API (mjforce.load/run/compare/sweep) and the plugin
authors' surface (mjforce.plugins), against what the CLI gives."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import mjforce
from mjforce import plugins
from mjforce.outputs.files import read_series


def test_run_from_python_equals_the_cli(tmp_path: Path) -> None:
    """A dict of Python values as overrides; nothing written without out; the same bits as a
    run written through the CLI's path; InputError with the CLI's message."""
    sets = {"simulation.duration_s": 0.4, "controller.params.Kp": [1850.0, 1850.0]}
    r = mjforce.run("paper-levant", set=sets)
    assert r.folder is None and r.status == "ok" and isinstance(r.metrics["meets_targets"], bool)
    assert r.series["q_rad"].shape[1] == 2
    w = mjforce.run(mjforce.load("paper-levant", set=sets), out=tmp_path / "w")
    assert (
        json.loads((tmp_path / "w" / "metrics.json").read_text())["rms_force_error_N"] == w.metrics["rms_force_error_N"]
    )
    for key, a in r.series.items():
        assert np.array_equal(a, w.series[key], equal_nan=True), key
    with pytest.raises(mjforce.InputError, match="did you mean 'paper-levant'"):
        mjforce.load("paper-levnt")
    with pytest.raises(mjforce.InputError, match="force=True from Python"):
        mjforce.run("paper-levant", out=tmp_path / "w", set=sets)


def test_numpy_values_set_from_python_are_their_python_values() -> None:
    """numpy's scalars and arrays (what a script computes a point with) as overrides."""
    sc = mjforce.load("ur5-sphere-gpi", set={"surface.radius": np.float64(0.15), "seed": np.int64(3),
                                             "task.end": np.array([0.5, 0.2, 0.1 + np.sqrt(0.0125)]),
                                             "sensors.force_sensor": np.bool_(True)})  # fmt: skip
    assert sc["surface.radius"] == 0.15 and sc["seed"] == 3 and sc["sensors.force_sensor"] is True
    assert list(sc["task.end"]) == [0.5, 0.2, 0.1 + float(np.sqrt(0.0125))]


def test_compare_and_sweep_from_python(tmp_path: Path) -> None:
    runs = mjforce.compare(["paper-gpi", "paper-levant"], out=tmp_path / "c", set={"simulation.duration_s": 0.3})
    assert set(runs) == {"paper-gpi", "paper-levant"} and (tmp_path / "c" / "comparison.md").is_file()
    study = tmp_path / "s.toml"
    study.write_text('scenario = "paper-levant"\n[axes]\n"simulation.duration_s" = [0.2, 0.3]\n')
    rows = mjforce.sweep(study, tmp_path / "s", workers=1)
    assert [r["simulation.duration_s"] for r in rows] == [0.2, 0.3] and all("meets_targets" in r for r in rows)


def test_check_names_the_scenario_and_runs_take_hooks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """check() loads and builds several scenarios as compare does (the CLI's very message, naming
    the scenario); run()'s progress and stop hooks: an asked stop ends the run "interrupted",
    with what it recorded."""
    from mjforce.cli import main

    pairs = mjforce.check(["paper-gpi", "paper-levant"], set={"simulation.duration_s": 0.2})
    assert [sc.name for sc, _ in pairs] == ["paper-gpi", "paper-levant"]
    assert all(sim.config.duration_s == 0.2 for _, sim in pairs)
    bad = {"estimator.params.Lambda": 50.0}  # a GPI parameter: fits paper-gpi, not paper-levant's estimator
    with pytest.raises(mjforce.InputError) as e:
        mjforce.check(["paper-gpi", "paper-levant"], set=bad)
    assert str(e.value).startswith("paper-levant") and "Lambda" in str(e.value)
    with pytest.raises(mjforce.InputError, match="share a name"):
        mjforce.check(["paper-gpi", "paper-gpi"])
    capsys.readouterr()
    assert main(["compare", "paper-gpi", "paper-levant", "--set", "estimator.params.Lambda=50", "--quiet",
                 "--no-rrd", "--out", str(tmp_path / "c")]) == 2  # fmt: skip
    assert capsys.readouterr().err.strip() == f"mjforce: error: {e.value}" and not (tmp_path / "c").exists()
    seen: list[tuple[int, int]] = []
    r = mjforce.run("paper-levant", set={"simulation.duration_s": 0.5}, progress=lambda k, n: seen.append((k, n)),
                    stop=lambda: len(seen) >= 3)  # fmt: skip
    # stop() is asked every 50 steps: first True at step 250, the last recorded (then progress once more)
    assert r.status == "interrupted" and seen == [(0, 5000), (100, 5000), (200, 5000), (250, 5000)]
    assert r.series["t_s"][-1] == pytest.approx(0.025)
    sc, sim = pairs[1]
    again = mjforce.run(sc, simulation=sim)  # the scenario built by check(), not built again
    assert again.status == "ok" and again.scenario is sc


def test_importing_and_running_keeps_the_callers_matplotlib_backend(tmp_path: Path) -> None:
    matplotlib.use("svg")
    mjforce.run("paper-levant", out=tmp_path / "f", set={"simulation.duration_s": 0.2})
    assert matplotlib.get_backend() == "svg" and (tmp_path / "f" / "figures").is_dir()


@dataclass(frozen=True)
class _HoldConfig:
    """Parameters of the test's estimator.

    Attributes:
        gain: a factor on the finite difference (dimensionless).
    """

    gain: float = 1.0


class _FiniteDifference(plugins.Estimator):
    """A notebook's estimator: the backward difference of the measured positions."""

    Config = _HoldConfig

    def reset(self) -> None:
        self._q = None

    def update(self, m: plugins.Measurement) -> plugins.Estimate:
        q = np.asarray(m.q, dtype=float)
        v = np.zeros_like(q) if self._q is None else self.config.gain * (q - self._q) / self.context.dt
        self._q = q.copy()
        return plugins.Estimate(qdot=v)


def test_a_plugin_registered_at_run_time_runs_by_name() -> None:
    plugins.register("estimator", "notebook-fd", _FiniteDifference)
    r = mjforce.run("paper-levant", set={"estimator.name": "notebook-fd", "simulation.duration_s": 0.3})
    assert r.status == "ok" and not r.metrics["loop"] == "fast"  # a plugin without a kernel: the Python path
    assert r.metrics["rms_velocity_error_rad_s"] < 0.5
    with pytest.raises(TypeError, match="must subclass"):
        plugins.register("estimator", "bad", dict)


def test_dataframe_when_pandas_is_there() -> None:
    import pandas as pd  # in the test extra: the optional table is tested, not skipped

    df = mjforce.run("paper-levant", set={"simulation.duration_s": 0.1}).dataframe()
    assert isinstance(df, pd.DataFrame) and "q_rad[0]" in df.columns and df.index.name == "t_s"


def test_readmes_plugin_example_runs_as_written() -> None:
    """README's notebook plugin, extracted and run as it stands."""
    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = next(b for b in text.split("```python\n")[1:] if "plugins.register" in b).split("```")[0]
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    assert scope["r"].status == "ok" and scope["r"].metrics["rms_velocity_error_rad_s"] < 1e-6


def test_the_example_plugin_package_installs_and_runs_on_both_paths(tmp_path: Path) -> None:
    """examples/mjforce-plugin-example: its own pyproject.toml and entry point, importing only
    mjforce.plugins; installed beside mjforce, it runs by name, compiled and in Python, to the bit."""
    import subprocess
    import sys

    pkg = Path(__file__).resolve().parent.parent / "examples" / "mjforce-plugin-example"
    src = (pkg / "mjforce_plugin_example" / "__init__.py").read_text()
    imports = [ln for ln in src.splitlines() if ln.startswith(("import mjforce", "from mjforce"))]
    assert imports and all(ln.startswith(("from mjforce import plugins", "from mjforce.plugins")) for ln in imports)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(pkg)],
                   check=True, capture_output=True)  # fmt: skip
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}
    series = {}
    for loop in ("fast", "python"):
        out = tmp_path / loop
        args = ["run", "paper-levant", "--set", "estimator.name=alpha-beta", "--set", "simulation.duration_s=0.3",
                "--set", f"simulation.loop={loop}", "--out", str(out), "--no-rrd", "--quiet"]  # fmt: skip
        r = subprocess.run([sys.executable, "-m", "mjforce", *args], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert json.loads((out / "metrics.json").read_text())["loop"] == loop
        series[loop] = read_series(out)
    for key in series["fast"]:
        assert np.array_equal(series["fast"][key], series["python"][key], equal_nan=True), key


def test_readmes_short_commands_run_as_written(tmp_path: Path) -> None:
    """The quick start's commands that take seconds, run exactly as README writes them (in a
    shell, from a scratch folder); the others run whole scenarios and are exercised elsewhere."""
    import os
    import subprocess
    import sys

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    block = text.split("After set-up, the command is")[1].split("```bash\n")[1].split("```")[0]
    commands = [ln.split("#")[0].strip() for ln in block.splitlines() if ln.startswith("mjforce ")]
    short = {"mjforce list": 0, "mjforce stability paper-gpi": 1, "mjforce show paper-gpi > mine.toml": 0}
    assert set(short) <= set(commands), commands
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    for cmd, code in short.items():
        r = subprocess.run(cmd, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True)
        assert r.returncode == code, (cmd, r.stderr)
    assert mjforce.load(str(tmp_path / "mine.toml"))["estimator.name"] == "gpi"
