"""What a run will need, memory and disk, checked against the machine before anything is written.

A run records ``Simulation.record_rows`` rows of ``Simulation.row_bytes()``
bytes (one row per ``simulation.record_every`` control steps). From that:

- memory: the record itself, plus the copies the outputs make while they are
  written (figures, CSV, the Rerun recording), plus the loaded libraries:
  ``BASE_MEMORY + MEMORY_FACTOR x record``. Calibrated on this project's
  machines (docs/reference.md, "Long runs"): a 10-minute 1 kHz run records 183 MB and
  peaks at 890 MB resident; the model says 1.03 GB.
- disk: timeseries.parquet at most the record (zstd keeps 0.3-0.65 of it, measured on the
  built-ins); timeseries.csv (on request) about ``CSV_BYTES`` per value; recording.rrd about
  ``RRD_FACTOR`` x the record; figures a few MB.

A compare holds every run's record until its comparison figures are drawn,
so its memory is the sum over its runs. What does not fit is an ``InputError``
(exit 2) that says how much is needed and what to change.
"""

from __future__ import annotations

import math
import os
import shutil
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mjforce.engine.simulation import LONG_RUN_S, Simulation, duration_text
from mjforce.errors import InputError
from mjforce.scenario.scenario import Scenario

BASE_MEMORY = 300e6  #: bytes: Python, MuJoCo, Pinocchio, matplotlib, Rerun, loaded
MEMORY_FACTOR = 4.0  #: peak memory per byte recorded (the record and the outputs' copies)
CSV_BYTES = 24  #: bytes per value in timeseries.csv (a float64 written in full, and a comma)
RRD_FACTOR = 2.5  #: recording.rrd bytes per byte recorded (measured: 1.9)
FIGURES = 5e6  #: bytes of one run's PNG figures
PARQUET_HEADER = 1024  #: bytes of Parquet's metadata per column of timeseries.parquet (a bound)


@dataclass(frozen=True)
class Needs:
    """What one run needs, bytes."""

    memory: float
    series: float
    csv: float
    rrd: float
    figures: float


def needs(sc: Scenario, sim: Simulation, recording: bool) -> Needs:
    rows, row = sim.record_rows, sim.row_bytes()
    record = float(rows) * row
    values = sum(math.prod(shape) for shape, _ in sim.series_spec().values())
    return Needs(
        memory=MEMORY_FACTOR * record,
        series=record + PARQUET_HEADER * values,
        csv=float(rows) * values * CSV_BYTES if sc["outputs.csv"] else 0.0,
        rrd=RRD_FACTOR * record if recording else 0.0,
        figures=FIGURES if sc["outputs.figures"] else 0.0,
    )


def size(b: float) -> str:
    """Bytes for a person: '3.1 GB', '420 MB'."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b:.0f} B"


def available_memory() -> float | None:
    """Bytes of memory a new allocation can have now: MemAvailable, within a cgroup limit."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
    except OSError:
        try:
            avail = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = float(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            room = float(limit) - used
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


def free_disk(path: Path) -> tuple[float, int]:
    """(free bytes, device) of the file system that ``path`` is (or would be) on."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return float(shutil.disk_usage(p).free), os.stat(p).st_dev


def _fewer_rows(sc: Scenario, factor: float) -> str:
    every = max(sc["simulation.record_every"] + 1, math.ceil(sc["simulation.record_every"] * factor))
    return f"simulation.record_every >= {every}"


def check(runs: Sequence[tuple[Scenario, Simulation]], out: Path, rrd: Path | None) -> None:
    """Refuse (InputError) a set of runs whose record or files cannot fit on this machine.

    ``out`` is the output folder, ``rrd`` the recording's path (None: no recording file).
    """
    all_needs = [needs(sc, sim, rrd is not None) for sc, sim in runs]
    memory = BASE_MEMORY + sum(n.memory for n in all_needs)
    avail = available_memory()
    if avail is not None and memory > avail:
        # name the run that records most: changing it helps most
        i = max(range(len(runs)), key=lambda j: all_needs[j].memory)
        sc, sim = runs[i]
        room = max(avail - BASE_MEMORY - (sum(n.memory for n in all_needs) - all_needs[i].memory), 1.0)
        n = sim.record_rows
        rows = f"{n:,} rows x {sim.row_bytes()} bytes" if n < 10**12 else f"{n:.3g} rows x {sim.row_bytes()} bytes"
        raise InputError(
            f"{sc.where('simulation.record_every')}: simulation.record_every: the run records {rows}, "
            f"about {size(memory)} of memory with its outputs, and {size(avail)} is available; "
            f"set {_fewer_rows(sc, all_needs[i].memory / room)} or a shorter simulation.duration_s"
        )
    by_device: dict[int, list[tuple[str, float]]] = defaultdict(list)
    free: dict[int, float] = {}
    out_free, out_dev = free_disk(out)
    free[out_dev] = out_free
    for (sc, _), n in zip(runs, all_needs, strict=True):
        label = f"{sc.name}/" if len(runs) > 1 else ""
        by_device[out_dev] += [(f"{label}timeseries.parquet", n.series), (f"{label}figures", n.figures)]
        if n.csv:
            by_device[out_dev].append((f"{label}timeseries.csv", n.csv))
    if rrd is not None:
        rrd_free, rrd_dev = free_disk(rrd)
        free[rrd_dev] = rrd_free
        by_device[rrd_dev].append(("recording.rrd", sum(n.rrd for n in all_needs)))
    # what would make the files smaller, of what these runs write
    smaller = ["outputs.csv = false"] if any(n.csv for n in all_needs) else []
    smaller += ["outputs.figures = false"] if any(n.figures for n in all_needs) else []
    smaller += ["a larger simulation.record_every", *(["--no-rrd"] if rrd is not None else []), "or another --out"]
    for dev, parts in by_device.items():
        total = sum(b for _, b in parts)
        if total > free[dev]:
            where = out if dev == out_dev else rrd
            detail = ", ".join(f"{name} {size(b)}" for name, b in sorted(parts, key=lambda p: -p[1])[:4])
            raise InputError(
                f"{where}: the run's files need about {size(total)} ({detail}) and {size(free[dev])} is free there; "
                "set " + ", ".join(smaller)
            )


#: physics steps past which a run is worth a warning: about an hour at MuJoCo's few microseconds a step
#: the loop's typical cost on this project's machines (mjforce bench: MuJoCo's step of the planar
#: arm, and what a control step adds at the paper's rate), s; the run measures its own rate after
#: its first seconds and says again (mjforce.engine.simulation)
PHYSICS_STEP_S = 8e-6
CONTROL_STEP_S = 5e-6


def predicted_s(sim: Simulation) -> float:
    """The run's predicted wall time, s, from the typical per-step costs (the kernels' compiling aside)."""
    cfg = sim.config
    return float(cfg.steps) * (cfg.substeps * PHYSICS_STEP_S + CONTROL_STEP_S)


def long_run(sc: Scenario, sim: Simulation) -> str:
    """A word before a run predicted to take more than LONG_RUN_S, or ""."""
    t = predicted_s(sim)
    if t <= LONG_RUN_S:
        return ""
    steps = float(sim.config.steps) * sim.config.substeps
    return (
        f"{sc.name}: about {duration_text(t)} predicted ({steps:.3g} physics steps of "
        f"simulation.duration_s = {sc['simulation.duration_s']:g} s; ~{PHYSICS_STEP_S * 1e6:g} us each on this "
        "project's machines): the run says again after its first seconds; Ctrl-C stops it and writes what it has"
    )
