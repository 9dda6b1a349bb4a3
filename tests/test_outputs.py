"""What a run writes can be trusted (issue 30): a folder written again holds only the new run,
the API writes what the CLI writes, the series once in a compact columnar file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc

import mjforce
from mjforce.cli import main
from mjforce.outputs.files import read_series

SHORT = ["--set", "simulation.duration_s=0.3", "--set", "simulation.t_eval_s=0.1", "--quiet"]


def _entities(rrd: Path) -> set[str]:
    return {str(c.entity_path) for c in rc.RrdReader(rrd).stream()}


def _sets(*pairs: str) -> list[str]:
    return [a for p in pairs for a in ("--set", p)]


def test_a_forced_rerun_leaves_nothing_of_the_earlier_run(tmp_path: Path) -> None:
    """paper-gpi over an earlier paper-levant run, without figures and recording: none of the
    levant run's figures, recording or CSV stays beside the new metrics; a file of the user's does."""
    out = tmp_path / "lev"
    assert main(["run", "paper-levant", "--out", str(out), *SHORT, *_sets("outputs.csv=true")]) == 0
    assert (out / "figures").is_dir() and (out / "recording.rrd").is_file() and (out / "timeseries.csv").is_file()
    (out / "notes.txt").write_text("mine")
    assert main(["run", "paper-gpi", "--out", str(out), "--force", "--no-rrd", *SHORT,
                 *_sets("outputs.figures=false")]) == 0  # fmt: skip
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))  # the folder's manifest aside
    assert names == ["metrics.json", "notes.txt", "scenario.json", "timeseries.parquet"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "paper-gpi" and m["outputs"] == "complete"


def test_force_removes_only_what_mjforce_wrote(tmp_path: Path) -> None:
    """--force into a folder mjforce never wrote: nothing of it goes, whatever its names (a user's
    figures/, results.csv, an earlier run kept in a subfolder); into one it wrote, only that."""
    out = tmp_path / "mine"
    (out / "figures" / "sub").mkdir(parents=True)
    (out / "figures" / "my_plot.png").write_bytes(b"png")
    (out / "results.csv").write_text("mine\n")
    assert main(["run", "paper-levant", "--out", str(out / "kept-run"), *SHORT]) == 0  # an earlier run, kept here
    before = {p.relative_to(out) for p in out.rglob("*")}
    assert main(["run", "paper-gpi", "--out", str(out), "--force", "--no-rrd", *SHORT]) == 0
    after = {p.relative_to(out) for p in out.rglob("*")}
    assert before <= after  # nothing the folder held is gone
    assert main(["run", "paper-levant", "--out", str(out), "--force", "--no-rrd", *SHORT,
                 *_sets("outputs.figures=false")]) == 0  # fmt: skip
    now = {p.relative_to(out) for p in out.rglob("*")}
    assert before <= now and not (out / "figures" / "xy_path.png").exists()  # paper-gpi's figures went
    assert json.loads((out / "metrics.json").read_text())["scenario"] == "paper-levant"


def test_force_over_a_folder_written_before_the_manifest(tmp_path: Path) -> None:
    """A run folder of an earlier version (no manifest): its files and figures go, a user's stay."""
    out = tmp_path / "old"
    assert main(["run", "paper-levant", "--out", str(out), *SHORT]) == 0
    (out / ".mjforce-folder.json").unlink()
    (out / "timeseries.npz").write_bytes(b"npz")
    (out / "notes.txt").write_text("mine")
    assert main(["run", "paper-gpi", "--out", str(out), "--force", "--no-rrd", *SHORT,
                 *_sets("outputs.figures=false")]) == 0  # fmt: skip
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "metrics.json", "notes.txt", "scenario.json", "timeseries.parquet"]  # fmt: skip


def test_a_forced_compare_drops_the_runs_it_does_not_have(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    three = ["compare", "paper-levant", "paper-gpi", "gpi-lambda50", "--out", str(out), "--no-rrd", *SHORT,
             *_sets("outputs.figures=false")]  # fmt: skip
    assert main(three) == 0
    assert (out / "gpi-lambda50" / "metrics.json").is_file()
    assert main(["compare", "paper-levant", "paper-gpi", "--out", str(out), "--force", *SHORT,
                 *_sets("outputs.figures=false")]) == 0  # fmt: skip
    assert not (out / "gpi-lambda50").exists()
    assert "gpi-lambda50" not in (out / "comparison.md").read_text()
    # one recording of both, written this time
    names = _entities(out / "recording.rrd")
    assert any(p.startswith("/paper-levant/") for p in names) and any(p.startswith("/paper-gpi/") for p in names)


def test_a_forced_study_leaves_none_of_the_earlier_points(tmp_path: Path) -> None:
    study = tmp_path / "s.toml"
    body = 'scenario = "paper-levant"\n[set]\n"simulation.duration_s" = 0.2\n[axes]\n"estimator.params.lipschitz" = '
    study.write_text(body + "[1e5, 1e6, 1e7]\n")
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"]) == 0
    assert (tmp_path / "out" / "points" / "point-0002").is_dir()
    study.write_text(body + "[1e5, 1e6]\n")
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "1", "--force", "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "out" / "points").iterdir()) == ["point-0000", "point-0001"]


def test_the_api_writes_the_recording_the_cli_writes(tmp_path: Path) -> None:
    sets = {"simulation.duration_s": 0.3, "outputs.figures": False}
    r = mjforce.run("paper-levant", out=tmp_path / "api", set=sets)
    assert rc.RrdReader(tmp_path / "api" / "recording.rrd").recordings()
    assert r.warnings == r.metrics["warnings"]
    mjforce.run("paper-levant", out=tmp_path / "none", set=sets, recording=False)
    assert not (tmp_path / "none" / "recording.rrd").exists()
    mjforce.run("paper-levant", out=tmp_path / "there", set=sets, recording=tmp_path / "elsewhere.rrd")
    assert (tmp_path / "elsewhere.rrd").is_file() and not (tmp_path / "there" / "recording.rrd").exists()
    with pytest.raises(ValueError, match="give out too"):
        mjforce.run("paper-levant", set=sets, recording=tmp_path / "x.rrd")
    runs = mjforce.compare(["paper-levant", "paper-gpi"], out=tmp_path / "cmp", set=sets)
    assert set(runs) == {"paper-levant", "paper-gpi"}
    paths = _entities(tmp_path / "cmp" / "recording.rrd")
    assert any(p.startswith("/paper-gpi/") for p in paths) and any(p.startswith("/paper-levant/") for p in paths)


def test_the_series_are_written_once_and_read_back_the_same(tmp_path: Path) -> None:
    """One compact file (no .npz, no CSV unless asked), read back to the bit by mjforce, and
    read as a table by pandas and by polars."""
    import pandas as pd
    import polars as pl

    r = mjforce.run("paper-levant", out=tmp_path / "run", set={"simulation.duration_s": 0.5}, recording=False)
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert "timeseries.parquet" in files and not {"timeseries.npz", "timeseries.csv"} & files
    back = mjforce.read_series(tmp_path / "run")
    assert set(back) == set(r.series)
    for k, a in r.series.items():
        assert back[k].shape == a.shape and back[k].dtype == a.dtype and np.array_equal(back[k], a, equal_nan=True), k
    table = pd.read_parquet(tmp_path / "run" / "timeseries.parquet")
    assert list(table.columns) == list(r.dataframe().reset_index().columns)
    assert np.array_equal(table["q_rad[1]"].to_numpy(), r.series["q_rad"][:, 1])
    frame = pl.read_parquet(tmp_path / "run" / "timeseries.parquet")
    assert frame.height == len(r.series["t_s"]) and np.array_equal(frame["force_N"].to_numpy(), r.series["force_N"])


def test_a_moving_run_writes_under_a_quarter_megabyte_per_simulated_second(tmp_path: Path) -> None:
    """README's figure: paper-levant-1khz along a 20 s path, every step recorded: the series in
    under half of the raw float64 bytes that timeseries.npz held, under 0.25 MB per simulated second."""
    sets = {"simulation.duration_s": 20.0, "task.tf_s": 20.0, "outputs.figures": False}
    r = mjforce.run("paper-levant-1khz", out=tmp_path / "run", set=sets, recording=False)
    raw = sum(a.nbytes for a in r.series.values())
    size = (tmp_path / "run" / "timeseries.parquet").stat().st_size
    assert size < 0.5 * raw and size / 20.0 < 0.25e6, (size, raw)


def test_read_series_refuses_a_file_mjforce_did_not_write(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": [1.0, 2.0]}), tmp_path / "other.parquet")
    with pytest.raises(mjforce.InputError, match="not a time series written by mjforce"):
        read_series(tmp_path / "other.parquet")
    with pytest.raises(mjforce.InputError, match="nothing-here: no such file or folder"):
        read_series(tmp_path / "nothing-here")
    (tmp_path / "broken.parquet").write_text("not parquet")
    with pytest.raises(mjforce.InputError, match="cannot be read as a time series"):
        read_series(tmp_path / "broken.parquet")


def test_csv_is_written_on_request_with_the_parquet_columns(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "paper-levant", "--out", str(out), "--no-rrd", *SHORT, *_sets("outputs.csv=true")]) == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    import pyarrow.parquet as pq

    assert header == pq.read_schema(out / "timeseries.parquet").names


def test_a_stopped_compare_says_which_schemes_it_did_not_run(tmp_path: Path) -> None:
    asked = [0]

    def stop() -> str:
        asked[0] += 1
        return "SIGTERM: terminated by a timeout, a job scheduler or kill" if asked[0] > 3 else ""

    sets = {"simulation.duration_s": 0.2, "outputs.figures": False}
    runs = mjforce.compare(["paper-levant", "paper-gpi"], out=tmp_path / "cmp", set=sets, stop=stop, recording=False)
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert list(runs) == ["paper-levant"] and "| status | interrupted | not run |" in md
    assert not (tmp_path / "cmp" / "figures").exists()  # outputs.figures = false holds for the compare's too


def test_the_comparison_header_says_the_window_its_metrics_cover(tmp_path: Path) -> None:
    mjforce.compare(
        ["paper-levant", "paper-gpi"], out=tmp_path / "c", set={"simulation.duration_s": 0.5}, recording=False
    )
    md = (tmp_path / "c" / "comparison.md").read_text()
    assert (
        md.startswith("Average performance over [0 s, 0.5 s]") and "| metrics window [s] | 0 to 0.5 | 0 to 0.5 |" in md
    )
    assert "| RMS force estimate error [N] | n/a (measured) |" in md  # paper-levant's force is the sensor's
