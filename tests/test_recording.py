"""Issue 5: Rerun recordings, read back from the .rrd file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun.chunk as rc

from mjforce.outputs.files import run_scenario
from mjforce.outputs.recording import WORLD_PERIOD_S, Recorder, RecordingOptions
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load

SHORT = ["simulation.duration_s=0.4", "simulation.t_eval_s=0.1", "outputs.figures=false"]


def _read(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """{entity: {"t": sim_time in s, column name: values}} of the time-indexed chunks."""
    out: dict[str, dict[str, list]] = {}
    for chunk in rc.RrdReader(path).stream():
        if chunk.is_static or "sim_time" not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        e = out.setdefault(chunk.entity_path, {})
        t = batch.column("sim_time").cast(pa.int64()).to_numpy() / 1e9
        e.setdefault("t", []).append(t)
        for name in batch.schema.names:
            if ":" in name:
                e.setdefault(name, []).append(batch.column(name).to_pylist())
    res: dict[str, dict[str, np.ndarray]] = {}
    for ent, cols in out.items():
        t = np.concatenate(cols["t"])
        order = np.argsort(t, kind="stable")
        res[ent] = {"t": t[order]}
        for name, parts in cols.items():
            if name != "t":
                res[ent][name] = [v for p in parts for v in p]
                res[ent][name] = [res[ent][name][i] for i in order]
    return res


def _record(tmp_path: Path, names: list[str], stop_after: int | None = None):
    scenarios = [load(n, SHORT) for n in names]
    sims = [build(sc) for sc in scenarios]
    rrd = tmp_path / "recording.rrd"
    recorder = Recorder(RecordingOptions(path=rrd), [sc.name for sc in scenarios], 2, "test")
    outcomes = {}
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return stop_after is not None and calls["n"] >= stop_after

    for sc, sim in zip(scenarios, sims, strict=True):
        outcomes[sc.name] = run_scenario(sc, tmp_path / sc.name, recorder=recorder, sim=sim, stop=stop)
    recorder.close()
    return rrd, outcomes


def test_recording_holds_every_step_exactly(tmp_path: Path) -> None:
    rrd, outcomes = _record(tmp_path, ["paper-gpi"])
    s = outcomes["paper-gpi"].result.series
    data = _read(rrd)
    p = "/paper-gpi"
    expected = {
        f"{p}/velocity/joint1/true": s["qdot_rad_s"][:, 0],
        f"{p}/velocity/joint2/estimated": s["qdot_hat_rad_s"][:, 1],
        f"{p}/velocity_error/joint1": s["qdot_hat_rad_s"][:, 0] - s["qdot_rad_s"][:, 0],
        f"{p}/position/joint2/desired": s["qd_rad"][:, 1],
        f"{p}/torque/joint1": s["tau_Nm"][:, 0],
        f"{p}/force/true": s["force_N"],
        f"{p}/force/desired": s["force_d_N"],
        f"{p}/force/estimated": s["force_hat_N"],
        f"{p}/position_error/x": s["x_m"][:, 0] - s["xd_m"][:, 0],
    }
    n = len(s["t_s"])
    assert n == 401
    for ent, values in expected.items():
        assert ent in data, ent
        assert len(data[ent]["t"]) == n, ent  # one row per control step
        assert np.allclose(data[ent]["t"], s["t_s"], rtol=0, atol=1e-9)  # sim_time is kept in ns
        got = np.array([v[0] for v in data[ent]["Scalars:scalars"]])
        assert np.array_equal(got, values), ent  # the run's own numbers, exactly
    # the 3-D scene: one row every WORLD_PERIOD_S (10 ms: every 10th of these 1 ms rows)
    every = round(WORLD_PERIOD_S / (s["t_s"][1] - s["t_s"][0]))
    assert every == 10
    for ent in (
        "world/arm",
        "world/joints",
        "world/tip",
        "world/force/true",
        "world/force/estimated",
        "world/normal/estimated",
    ):
        assert np.allclose(data[f"{p}/{ent}"]["t"], s["t_s"][::every], rtol=0, atol=1e-9), ent
    tips = np.array([v[0] for v in data[f"{p}/world/tip"]["Points3D:positions"]])
    assert np.array_equal(tips[:, :2], s["x_m"][::every].astype(np.float32)) and np.all(tips[:, 2] == 0)
    assert rc.RrdReader(rrd).blueprints(), "the default blueprint is in the file"
    static = {c.entity_path for c in rc.RrdReader(rrd).stream() if c.is_static}
    assert {f"{p}/world/surface", f"{p}/world/tip_path/desired", f"{p}/world/tip_path/actual"} <= static


def test_blocks_sent_while_running_join_up(tmp_path: Path) -> None:
    """A live run sends its rows in blocks: the 3-D scene keeps the same 10 ms grid across
    them, and the time series every row, as if sent at once."""
    sc = load("paper-gpi", SHORT)
    sim = build(sc)
    s = sim.run().series
    got = {}
    for label, cuts in (("once", [len(s["t_s"])]), ("blocks", [7, 33, 34, 250, len(s["t_s"])])):
        rrd = tmp_path / f"{label}.rrd"
        recorder = Recorder(RecordingOptions(path=rrd), [sc.name], 2, "test")
        logger = recorder.run_logger(sc.name, sim.robot.dynamics, sim.surface, sim.task.path())
        for k1 in cuts:
            logger.send(s, k1)
        recorder.close()
        got[label] = _read(rrd)
    p = f"/{sc.name}"
    for ent in ("world/tip", "world/arm", "velocity/joint1/estimated"):
        a, b = got["once"][f"{p}/{ent}"], got["blocks"][f"{p}/{ent}"]
        assert np.array_equal(a["t"], b["t"]), ent
    assert len(got["blocks"][f"{p}/world/tip"]["t"]) == len(range(0, len(s["t_s"]), 10))
    assert len(got["blocks"][f"{p}/velocity/joint1/estimated"]["t"]) == len(s["t_s"])


def test_compare_puts_both_schemes_in_one_recording(tmp_path: Path) -> None:
    rrd, _ = _record(tmp_path, ["paper-gpi", "paper-levant"])
    data = _read(rrd)
    for p in ("/paper-gpi", "/paper-levant"):
        assert len(data[f"{p}/velocity/joint1/estimated"]["t"]) == 401
    assert "/paper-levant/force/estimated" not in data  # the Levant scheme measures the force
    assert len(data["/paper-levant/force/measured"]["t"]) == 401


def test_a_run_stopped_early_is_still_readable(tmp_path: Path) -> None:
    rrd, outcomes = _record(tmp_path, ["paper-levant-1khz"], stop_after=3)  # stop() is asked every 50 steps
    o = outcomes["paper-levant-1khz"]
    assert o.result.status == "interrupted"
    n = len(o.result.series["t_s"])
    assert n == 101  # steps 0 .. 100
    data = _read(rrd)
    assert len(data["/paper-levant-1khz/velocity/joint1/true"]["t"]) == n
    assert rc.RrdReader(rrd).blueprints()


@pytest.mark.parametrize("flag", ["--no-rrd", "--rrd"])
def test_cli_recording_flags(tmp_path: Path, flag: str) -> None:
    import subprocess
    import sys

    out = tmp_path / "o"
    extra = [flag] if flag == "--no-rrd" else [flag, str(tmp_path / "elsewhere.rrd")]
    args = ["run", "paper-levant", "--out", str(out), "--quiet", *extra]
    for s in SHORT:
        args += ["--set", s]
    r = subprocess.run([sys.executable, "-m", "mjforce", *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert not (out / "recording.rrd").exists()
    if flag == "--rrd":
        assert rc.RrdReader(tmp_path / "elsewhere.rrd").recordings()


def test_connect_without_a_viewer_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    import socket

    from mjforce.cli import main

    with socket.socket() as s:  # a free loopback port, with nothing listening once closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "o"
    code = main(["run", "paper-levant", "--out", str(out), "--connect", f"rerun+http://127.0.0.1:{port}/proxy"])
    assert code == 2 and not out.exists()


def test_a_ur5_run_records_in_3d(tmp_path: Path) -> None:
    """A robot on a 3-D surface: the tip in world coordinates, the z error, the surface's
    wireframe, the robot's links; the time series per joint (six)."""
    sc = load("ur5-sphere-gpi", SHORT)
    sim = build(sc)
    rrd = tmp_path / "recording.rrd"
    recorder = Recorder(RecordingOptions(path=rrd), [sc.name], sim.robot.n, "test", sim.surface.dim)
    s = run_scenario(sc, tmp_path / "run", recorder=recorder, sim=sim).result.series
    recorder.close()
    data = _read(rrd)
    p = f"/{sc.name}"
    n = len(s["t_s"])
    got = np.array([v[0] for v in data[f"{p}/position_error/z"]["Scalars:scalars"]])
    assert np.array_equal(got, s["x_m"][:, 2] - s["xd_m"][:, 2])
    every = round(WORLD_PERIOD_S / (s["t_s"][1] - s["t_s"][0]))
    tips = np.array([v[0] for v in data[f"{p}/world/tip"]["Points3D:positions"]])
    assert np.array_equal(tips, s["x_m"][::every].astype(np.float32))
    assert len(data[f"{p}/velocity/joint6/estimated"]["t"]) == n
    strips = data[f"{p}/world/arm"]["LineStrips3D:strips"][0]
    assert len(strips[0]) == 7  # six joint origins and the tip
    static = {c.entity_path for c in rc.RrdReader(rrd).stream() if c.is_static}
    assert {f"{p}/world/surface", f"{p}/world/tip_path/desired"} <= static
