"""Issue 7: bad input is refused before anything runs; failing runs keep what they recorded;
runs are deterministic."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import time
import tomllib
import uuid
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjforce.cli import main
from mjforce.outputs.files import read_series
from mjforce.scenario.scenario import resolve
from mjforce.scenario.schema import SCHEMA
from mjforce.world.model import PAPER_MODEL

BASE = resolve("paper-levant-1khz").read_text()  # the schema cases were written against its lines
SHORT = ["--set", "simulation.duration_s=0.2", "--set", "outputs.figures=false", "--no-rrd", "--quiet"]


def _edit(old: str, new: str) -> str:
    """The base scenario with the first line that starts with ``old`` changed (comments skipped)."""
    pattern = re.compile("^" + re.escape(old), re.MULTILINE)
    assert pattern.search(BASE), old
    return pattern.sub(new.replace("\\", "\\\\"), BASE, count=1)


def _model_without(tmp: Path, what: str) -> Path:
    text = PAPER_MODEL.read_text()
    if what == "tip":
        text = text.replace('<site name="tip"', '<site name="other"')
    else:
        text = text.replace('name="surface"', 'name="floor"').replace('geom1="surface"', 'geom1="floor"')
    p = tmp / f"no_{what}.xml"
    p.write_text(text)
    return p


# (id, scenario text or None for the unchanged file, extra CLI arguments, words the message must hold)
CASES: list[tuple[str, str | None, list[str], list[str]]] = [
    ("toml syntax", _edit("[task]", "[task"), [], ["TOML syntax error", "line"]),
    ("unknown table", _edit("[simulation]", "[simulaton]"), [], ["simulaton.physics_dt_s", "simulation.physics_dt_s"]),
    ("unknown key", _edit("duration_s = 10.0", "duraton_s = 10.0"), [], ["simulation.duraton_s", "did you mean"]),
    ("wrong type", _edit("duration_s = 10.0", 'duration_s = "ten"'), [], ["simulation.duration_s", "number"]),
    ("missing estimator", _edit('name = "levant"', ""), [], ["estimator.name", "missing"]),
    ("missing start", _edit("start = [0.32, 0.06]", ""), [], ["task.start", "missing"]),
    ("negative gain", _edit("Kp = [1850.0, 1850.0]", "Kp = [-1850.0, 1850.0]"), [], ["controller.params.Kp"]),
    ("zero gain", _edit("Kv = [9.0, 9.0]", "Kv = 0"), [], ["controller.params.Kv"]),
    ("bool gain", _edit("kFi = 0.5", "kFi = true"), [], ["controller.params.kFi"]),
    ("dt zero", _edit("physics_dt_s = 1e-4", "physics_dt_s = 0.0"), [], ["simulation.physics_dt_s", "> 0"]),
    (
        "not a multiple",
        _edit("control_dt_s = 1e-3", "control_dt_s = 2.5e-4"),
        [],
        ["simulation.control_dt_s", "multiple"],
    ),
    ("duration zero", _edit("duration_s = 10.0", "duration_s = 0"), [], ["simulation.duration_s"]),
    ("duration inf", _edit("duration_s = 10.0", "duration_s = inf"), [], ["simulation.duration_s", "finite"]),
    ("levant order 0", _edit("order = 3", "order = 0"), [], ["estimator.params.order"]),
    ("nan lipschitz", _edit("lipschitz = 1.0", "lipschitz = nan"), [], ["estimator.params.lipschitz"]),
    ("unknown estimator param", _edit("order = 3", "oder = 3"), [], ["estimator.params.oder", "unknown parameter"]),
    ("unknown estimator", _edit('name = "levant"', 'name = "luenberger"'), [], ["estimator.name", "installed", "gpi"]),
    ("unknown controller", _edit('name = "hybrid"', 'name = "mpc"'), [], ["controller.name", "installed", "pd"]),
    ("missing model", _edit('file = "two_link_surface.xml"', 'file = "nope.xml"'), [], ["model.file", "nope.xml"]),
    ("start off the surface", _edit("start = [0.32, 0.06]", "start = [0.32, 0.07]"), [], ["task.start", "surface"]),
    ("end out of reach", _edit("end = [0.48, 0.06]", "end = [0.9, 0.0]"), [], ["task.end", "reach"]),
    ("centre not 2 numbers", _edit("centre = [0.4, 0.0]", "centre = [0.4]"), [], ["surface.centre", "2 numbers"]),
    ("negative friction", _edit("friction = 0.0", "friction = -0.1"), [], ["surface.friction"]),
    ("bad profile", _edit('profile = "paper"', 'profile = "sine"'), [], ["force.profile", "one of"]),
    (
        "table times",
        _edit('profile = "paper"', 'profile = "table"\ntable = [[1.0, 20.0], [0.5, 30.0]]'),
        [],
        ["force.table", "increase"],
    ),
    ("sensor missing", _edit("force_sensor = true", "force_sensor = false"), [], ["controller.force_source"]),
    ("negative seed", _edit("seed = 0", "seed = -3"), [], ["seed"]),
    ("set negative", None, ["--set", "simulation.duration_s=-1"], ["--set: simulation.duration_s"]),
    ("set unknown", None, ["--set", "simulation.speed=2"], ["--set: simulation.speed", "unknown key"]),
    ("set no equals", None, ["--set", "simulation.duration_s"], ["--set: simulation.duration_s", "key=value"]),
    (
        "set wrong length",
        None,
        ["--set", "controller.params.Kp=[1.0, 2.0, 3.0]"],
        ["controller.params.Kp", "2 numbers"],
    ),
    ("set unknown param", None, ["--set", "estimator.params.Lambda=20"], ["estimator.params.Lambda"]),
    ("set bad name", None, ["--set", 'estimator.name="luenberger"'], ["--set: estimator.name", "installed"]),
    # issue 10's adversarial pass: names, sizes, extremes, nesting, wrong shapes inside parameters
    ("name with a slash", None, ["--set", 'name="a/b"'], ["--set: name", "letters, digits"]),
    ("name dot dot", None, ["--set", 'name=".."'], ["--set: name", "not starting with '.'"]),
    ("name empty", _edit("seed = 0", 'seed = 0\nname = ""'), [], ["name", "1 to 100"]),
    ("name with nul", None, ["--set", 'name="a\\u0000b"'], ["--set: name"]),
    ("name too long", None, ["--set", f'name="{"x" * 101}"'], ["--set: name", "1 to 100"]),
    ("huge float", None, ["--set", "simulation.duration_s=1e300"], ["simulation.duration_s", "within"]),
    ("huge tf", None, ["--set", "task.tf_s=1e300"], ["--set: task.tf_s", "within"]),
    ("huge list entry", None, ["--set", "model.joint_damping=[1e300, 1.0]"], ["model.joint_damping", "within"]),
    ("long list", None, ["--set", f"model.joint_coulomb=[{', '.join(['0.1'] * 5000)}]"], ["5000 values for 2"]),
    (
        "physics step too long",
        None,
        ["--set", "simulation.physics_dt_s=0.5", "--set", "simulation.control_dt_s=0.5"],
        ["--set: simulation.physics_dt_s", "<= 0.01"],
    ),
    ("control period too long", None, ["--set", "simulation.control_dt_s=2"], ["simulation.control_dt_s", "<= 1"]),
    ("int beyond 64 bits", None, ["--set", "seed=99999999999999999999"], ["--set: seed", "2^63"]),
    (
        "deeply nested value",
        None,
        ["--set", "controller.params.Kp=" + "[" * 3000 + "]" * 3000],
        ["--set: controller.params.Kp", "nested too deeply"],
    ),
    ("deep key", None, ["--set", "a." * 500 + "b=1"], ["--set", "unknown key"]),
    ("unicode key", None, ["--set", "simulatión.duration_s=1"], ["simulatión.duration_s", "did you mean"]),
    ("param table", None, ["--set", "estimator.params.lipschitz={a=1}"], ["estimator.params.lipschitz"]),
    ("param nested list", None, ["--set", "controller.params.Kp=[[1,2],[3,4]]"], ["controller.params.Kp"]),
    ("param empty list", None, ["--set", "controller.params.Kp=[]"], ["controller.params.Kp"]),
    ("levant order huge", _edit("order = 3", "order = 1000000"), [], ["estimator.params.gains", "order 1000000"]),
    (
        "gpi normal string",
        None,
        ["--set", "estimator.name=gpi", "--set", 'estimator.params.initial_normal="ab"'],
        ["--set: estimator.params.initial_normal"],
    ),
    (
        "gpi gains string",
        None,
        ["--set", "estimator.name=gpi", "--set", 'estimator.params.gains="abc"'],
        ["--set: estimator.params.gains"],
    ),
    (
        "gpi p huge",
        None,
        ["--set", "estimator.name=gpi", "--set", "estimator.params.p=100000"],
        ["--set: estimator.params.p", "from 1 to 8"],
    ),
    (
        "gpi flag not bool",
        None,
        ["--set", "estimator.name=gpi", "--set", "estimator.params.estimate_normal=3"],
        ["--set: estimator.params.estimate_normal", "true or false"],
    ),
    (
        "no parameters",
        None,
        ["--set", "estimator.name=truth", "--set", "estimator.params.L=1"],
        ["estimator.params.L", "'truth' takes no parameters"],
    ),
    # issue 12's sensor and actuator keys
    ("negative counts", None, ["--set", "sensors.encoder_counts_per_rev=-4096"], ["encoder_counts_per_rev", ">= 0"]),
    ("counts per joint", None, ["--set", "sensors.encoder_counts_per_rev=[1, 2, 3]"], ["3 values for 2 joints"]),
    ("negative bandwidth", None, ["--set", "sensors.force_bandwidth_hz=-5"], ["sensors.force_bandwidth_hz", ">= 0"]),
    ("bandwidth above nyquist", None, ["--set", "sensors.force_bandwidth_hz=600"], ["force_bandwidth_hz", "Nyquist"]),
    ("motor above nyquist", None, ["--set", "actuators.bandwidth_hz=6000"], ["actuators.bandwidth_hz", "Nyquist"]),
    ("range zero", None, ["--set", "sensors.force_range_N=0"], ["sensors.force_range_N", "> 0"]),
    ("delay not whole", None, ["--set", "sensors.position_delay_steps=1.5"], ["position_delay_steps", "whole"]),
    ("delay negative", None, ["--set", "actuators.delay_steps=-1"], ["actuators.delay_steps", ">= 0"]),
    ("bad noise", None, ["--set", 'sensors.noise="pink"'], ["sensors.noise", "one of"]),
    ("torque limit zero", None, ["--set", "actuators.torque_limit_Nm=0"], ["actuators.torque_limit_Nm", "> 0"]),
    ("torque limits per joint", None, ["--set", "actuators.torque_limit_Nm=[1, 2, 3]"], ["3 values for 2 joints"]),
    (
        "record beyond memory",
        None,
        ["--set", "simulation.duration_s=1e6"],
        ["simulation.record_every", "of memory", "is available"],
    ),
    (
        "record beyond memory, tiny step",
        None,
        ["--set", "simulation.physics_dt_s=1e-300", "--set", "simulation.control_dt_s=1e-300"],
        ["simulation.record_every", "of memory"],
    ),
]


@pytest.mark.parametrize(("case", "text", "extra", "words"), CASES, ids=[c[0] for c in CASES])
def test_malformed_scenarios_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, text: str | None, extra: list[str], words: list[str]
) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(BASE if text is None else text)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()  # checked before anything was written


def _path_case(tmp: Path, case: str) -> Path:
    """A scenario path that is not a readable scenario file, made for the case."""
    p = tmp / "case.toml"
    if case == "a folder":
        p.mkdir()
    elif case == "a dangling link":
        p.symlink_to(tmp / "nowhere.toml")
    elif case == "a link loop":
        (tmp / "other.toml").symlink_to(p)
        p.symlink_to(tmp / "other.toml")
    elif case == "not a regular file":
        p = Path("/dev/null")
    elif case == "not utf-8":
        p.write_bytes(b"\xff\xfe name = 1")
    elif case == "nested tables":
        p.write_text("\n".join("[" + ".".join(["t"] * i) + "]" for i in range(1, 300)))
    elif case == "nested arrays":
        p.write_text("x = " + "[" * 3000 + "]" * 3000)
    return p


PATH_CASES = {
    "a folder": "is a folder",
    "a dangling link": "does not resolve",
    "a link loop": "does not resolve",
    "not a regular file": "not a regular file",
    "not utf-8": "cannot read it",
    "nested tables": "task.start: missing",
    "nested arrays": "nested too deeply",
}


@pytest.mark.parametrize("case", list(PATH_CASES))
def test_scenario_paths_that_are_not_scenario_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    path = _path_case(tmp_path, case)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(path) in err and PATH_CASES[case] in err, err
    assert not out.exists()


def test_a_bom_and_a_symlinked_scenario_are_read(tmp_path: Path) -> None:
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    link = tmp_path / "link.toml"
    link.symlink_to(resolve("paper-levant"))
    for p in (bom, link):
        assert main(["run", str(p), "--out", str(tmp_path / p.stem), *SHORT]) == 0


CLI_CASES = {
    "rrd is a folder": (["run", "paper-levant", "--rrd", "{tmp}"], ["--rrd", "is a folder"]),
    "rrd in no folder": (["run", "paper-levant", "--rrd", "{tmp}/no/r.rrd"], ["--rrd", "does not exist"]),
    "rrd under a file": (["run", "paper-levant", "--rrd", "{tmp}/file/r.rrd"], ["--rrd", "is not a folder"]),
    "bench repeats 0": (["bench", "--quick", "--repeats", "0"], ["--repeats", "must be >= 1"]),
    "validate states 0": (["validate-model", "paper", "--states", "0"], ["--states", "must be >= 1"]),
    "validate seed negative": (["validate-model", "paper", "--seed", "-1"], ["--seed", "must be >= 0"]),
    "validate not a number": (["validate-model", "paper", "--states", "many"], ["--states", "whole number"]),
    "no command": ([], ["no command given", "run", "sweep"]),
}


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_bad_command_lines_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    args, words = CLI_CASES[case]
    (tmp_path / "file").write_text("")
    out = tmp_path / "out"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if args and args[0] == "run":
        args += ["--out", str(out), *SHORT[:-2]]  # with the recording, not --no-rrd
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


@pytest.mark.parametrize("what", ["tip", "surface"])
def test_model_without_tip_or_surface(tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str) -> None:
    model = _model_without(tmp_path, what)
    path = tmp_path / "s.toml"
    path.write_text(_edit('file = "two_link_surface.xml"', f'file = "{model}"'))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "model.file" in err and model.name in err and what in err
    assert not (tmp_path / "out").exists()


def test_existing_or_unwritable_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["run", "paper-levant", "--out", str(out), *SHORT]) == 2
    assert "already exists" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]  # nothing written, nothing lost
    assert main(["run", "paper-levant", "--out", str(out), "--force", *SHORT]) == 0
    assert (out / "metrics.json").is_file() and (out / "keep.txt").read_text() == "mine"
    capsys.readouterr()
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    assert main(["run", "paper-levant", "--out", str(blocked / "sub"), *SHORT]) == 2
    assert "cannot be written" in capsys.readouterr().err


def _literal(v: object) -> str:
    """A Python value as a TOML literal."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def _flat(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


BAD_BY_KIND: dict[str, list[object]] = {
    "str": [3, [1, 2], True],
    "int": [1.5, "x", [1]],
    "float": ["x", True, [1.0], float("nan"), float("inf")],
    "bool": ["yes", 1, 0.5],
    "vec2": [[1.0], [1.0, 2.0, 3.0], "x", [float("nan"), 0.0]],
    "floats": ["x", [-1.0, 0.0], [True]],
    "numbers": ["x", [True], ["a"], [float("nan")]],
    "points": ["x", [[1.0]], [1.0, 2.0]],
    "table": ["x", 3],
}
MUTABLE = [k for k, f in SCHEMA.items() if f.kind in BAD_BY_KIND]


@st.composite
def mutation(draw: st.DrawFn) -> tuple[str, str, object]:
    """(how, key, value): a wrong-typed or out-of-range value, an unknown key, or a missing one."""
    how = draw(st.sampled_from(["bad value", "bad value", "unknown key", "missing", "bad param"]))
    if how == "bad value":
        key = draw(st.sampled_from(MUTABLE))
        f = SCHEMA[key]
        candidates = list(BAD_BY_KIND[f.kind])
        if f.kind == "float" and f.check is not None:
            candidates.append(-draw(st.floats(1e-6, 1e6)))  # every checked float key needs >= 0 or > 0
        if f.kind == "str" and f.check is not None:  # a string the key's own check rejects
            candidates.append(draw(st.text("abcxyz/. ", min_size=1, max_size=8).filter(f.check)))
        return how, key, draw(st.sampled_from(candidates))
    if how == "unknown key":
        section = draw(st.sampled_from(["simulation", "task", "surface", "sensors", "zzz"]))
        return how, f"{section}.{draw(st.text('qwvjk', min_size=3, max_size=8))}", 1.0
    if how == "missing":
        return how, draw(st.sampled_from([k for k, f in SCHEMA.items() if f.required])), None
    name = draw(st.sampled_from(["order", "lipschitz", "Kp", "Kv", "Ki", "kFi", "nonsense"]))
    table = "controller.params" if name[0] in "Kk" else "estimator.params"
    return how, f"{table}.{name}", draw(st.sampled_from([-1.0, 0.0, "x", float("nan"), [1.0, 2.0, 3.0], True]))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(m=mutation(), via_set=st.booleans())
def test_mutated_scenarios_are_rejected_without_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], m: tuple[str, str, object], via_set: bool
) -> None:
    how, key, value = m
    flat = _flat(tomllib.loads(BASE))
    extra: list[str] = []
    if how == "missing":
        flat = {k: v for k, v in flat.items() if k != key}
    elif via_set:
        extra = ["--set", f"{key}={_literal(value)}"]
    else:
        flat = {k: v for k, v in flat.items() if not (k.startswith(key + ".") or key.startswith(k + "."))}
        flat[key] = value
    path = tmp_path / "mutated.toml"
    path.write_text("\n".join(f"{k} = {_literal(v)}" for k, v in flat.items()) + "\n")
    out = tmp_path / f"never-{uuid.uuid4().hex}"  # tmp_path is shared by hypothesis' examples
    code = main(["run", str(path), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2, (m, via_set, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert key.split(".")[-1] in err or key in err, (key, err)
    assert not out.exists()


def _readable(out: Path) -> dict:
    metrics = json.loads((out / "metrics.json").read_text())
    z = read_series(out)
    assert len(z["t_s"]) > 1 and np.all(np.isfinite(z["t_s"]))
    assert rc.RrdReader(out / "recording.rrd").recordings()
    return metrics


def test_an_unstable_scenario_diverges_and_keeps_its_outputs(tmp_path: Path) -> None:
    out = tmp_path / "unstable"
    r = subprocess.run(
        [sys.executable, "-m", "mjforce", "run", "paper-levant-1khz", "--out", str(out), "--quiet",
         "--set", "controller.params.Kp=1e7", "--set", "simulation.duration_s=2"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    m = _readable(out)
    assert m["status"] == "diverged" and "joint velocity" in m["reason"]
    assert 0 < m["stopped_at_s"] < 2.0
    assert (out / "figures" / "joint_velocity.png").is_file()


def test_ctrl_c_stops_the_run_and_keeps_its_outputs(tmp_path: Path) -> None:
    from mjforce.scenario.build import build
    from mjforce.scenario.scenario import load

    # the run's kernels into numba's cache first: on a cold cache the signal would land while they
    # compile, which stops before the run ("nothing written": the CLI's own test of that case)
    build(load("paper-levant", ["simulation.duration_s=0.01", "outputs.figures=false"])).run()
    out = tmp_path / "stopped"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjforce", "run", "paper-levant", "--out", str(out), "--quiet",
         "--set", "simulation.duration_s=300", "--set", "task.tf_s=300", "--set", "outputs.figures=false"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 60
    while not out.exists() and time.time() < deadline:  # the folder appears when the run starts
        time.sleep(0.1)
    time.sleep(5.0)  # the kernels loaded from the cache and the loop under way (a 300 s run: ~30 s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    m = _readable(out)
    assert m["status"] == "interrupted" and 0 < m["stopped_at_s"] < 300


def test_contact_loss_warns_or_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "paper-levant-1khz", "--set", 'force.profile="constant"', "--set", "force.value_N=0", *SHORT]
    args[args.index("simulation.duration_s=0.2")] = "simulation.duration_s=2"
    assert main([*args, "--out", str(tmp_path / "warn")]) == 0
    assert "warning" in capsys.readouterr().err
    assert json.loads((tmp_path / "warn" / "metrics.json").read_text())["warnings"]
    code = main([*args, "--out", str(tmp_path / "fail"), "--set", "simulation.contact_loss_fails=true"])
    assert code == 1
    m = json.loads((tmp_path / "fail" / "metrics.json").read_text())
    assert m["status"] == "contact_lost" and m["contact_lost_s"] == pytest.approx(0.2)


def test_a_failing_plugin_ends_the_run_with_what_it_recorded() -> None:
    from mjforce.scenario.build import build
    from mjforce.scenario.scenario import load

    sim = build(load("paper-levant", ["simulation.duration_s=0.5"]))
    update = sim.estimator.update

    def broken(m):
        if m.t >= 0.1:
            raise ZeroDivisionError("the estimator broke")
        return update(m)

    sim.estimator.update = broken
    r = sim.run()
    assert r.status == "failed" and "ZeroDivisionError" in r.reason and "the estimator broke" in r.reason
    assert r.series["t_s"][-1] == pytest.approx(0.099) and len(r.series["t_s"]) == 100


def test_compare_marks_a_failing_scheme_and_runs_the_others(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "unstable.toml"
    bad.write_text(
        _edit("Kp = [1850.0, 1850.0]", "Kp = [1e7, 1e7]").replace(
            'description = "', 'name = "unstable"\ndescription = "'
        )
    )
    out = tmp_path / "cmp"
    code = main(["compare", str(bad), "paper-levant", "--out", str(out), *SHORT])
    assert code == 1
    table = (out / "comparison.md").read_text()
    assert "| status | diverged | ok |" in table
    assert json.loads((out / "paper-levant" / "metrics.json").read_text())["status"] == "ok"


def test_same_scenario_and_seed_give_identical_series(tmp_path: Path) -> None:
    noisy = ["--set", "sensors.position_noise_rad=1e-5", "--set", "sensors.force_noise_N=0.05"]
    for name in ("a", "b"):
        assert main(["run", "paper-gpi", "--out", str(tmp_path / name), *SHORT, *noisy]) == 0
    a, b = read_series(tmp_path / "a"), read_series(tmp_path / "b")
    assert set(a) == set(b)
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    assert not np.array_equal(a["q_meas_rad"], a["q_rad"])  # the noise is there, and seeded
    assert main(["run", "paper-gpi", "--out", str(tmp_path / "c"), *SHORT, *noisy, "--set", "seed=1"]) == 0
    c = read_series(tmp_path / "c")
    assert not np.array_equal(a["q_meas_rad"], c["q_meas_rad"])
