"""Shared fixtures: the robots are loaded once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjforce.world.model import EXAMPLE_ROBOTS, Robot, load_robot


@pytest.fixture(scope="session")
def paper() -> Robot:
    return load_robot("paper")


@pytest.fixture(scope="session", params=["paper", *EXAMPLE_ROBOTS])
def any_robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


_LOG = Path("MUJOCO_LOG.TXT")  # MuJoCo's default log, in the directory the tests run from
_LOG_BEFORE = _LOG.exists()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the session if anything in it made MuJoCo write its log file (issue 10)."""
    if not _LOG_BEFORE and _LOG.exists():
        print(f"\nerror: the tests left {_LOG.absolute()}: a MuJoCo warning bypassed mjforce's handler")
        session.exitstatus = 1


# -- a cold cache compiled once, on both cores -------------------------------------------------
_WARM = """
import sys
from mjforce.scenario.build import build
from mjforce.scenario.scenario import load
for name in sys.argv[1:]:
    for loop in ("fast", "python"):
        build(load(name, ["simulation.duration_s=0.02", f'simulation.loop="{loop}"'])).run()
"""


def _kernels_of(name: str) -> tuple:
    """What a built-in compiles: its plugins, and whether it runs the whole tasks' code."""
    from mjforce.engine.normals import SOURCES
    from mjforce.scenario.build import FREEFORM_KEYS
    from mjforce.scenario.scenario import load

    sc = load(name)
    whole = sc["task.approach_m"] is not None or sc["surface.kind"] in FREEFORM_KEYS
    return (sc["estimator.name"], sc["controller.name"], sc["observer.name"],
            whole or sc["controller.normal_source"] in SOURCES)  # fmt: skip


def pytest_configure(config: pytest.Config) -> None:
    """On xdist's controller, with numba's cache cold (a fresh clone, or changed sources): compile
    every built-in's kernels first, on as many processes as there are workers, each combination
    of kernels on one of them. Otherwise the workers, each starting with the common scenarios,
    compile the same combinations at once (measured: a cold suite 6 min 8 s, a third of its CPU
    time numba's)."""
    import subprocess
    import sys

    workers = getattr(config.option, "numprocesses", None)
    if hasattr(config, "workerinput") or not isinstance(workers, int) or workers < 2:
        return
    from mjforce.compiled.kernel import cache_dir
    from mjforce.scenario.scenario import built_in_names

    if cache_dir().exists():
        return
    groups: dict[tuple, list[str]] = {}
    for name in built_in_names():
        groups.setdefault(_kernels_of(name), []).append(name)
    shares: list[list[str]] = [[] for _ in range(workers)]
    for names in sorted(groups.values(), key=len, reverse=True):  # the largest groups first, each to the lightest share
        min(shares, key=len).extend(names)
    procs = [subprocess.Popen([sys.executable, "-c", _WARM, *share]) for share in shares if share]
    for p in procs:
        p.wait()


# -- the longest tests first -----------------------------------------------------------------
#: each over 10 s, most of it in one process (a subprocess, Ray's start): run first, so that the
#: other worker takes the many short tests meanwhile and neither waits on one at the end
#: (pytest-xdist hands tests out in collection order)
LONGEST = (
    "test_no_compiled_stage_reads_or_writes_out_of_bounds",
    "test_bench_quick_writes_json",
    "test_ray_runs_the_same_trials",
    "test_the_ray_engine_gives_the_same_results",
    "test_every_built_in_study_loads",
    "test_a_tuning_writes_a_runnable_best_and_repeats_and_resumes",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # a stable sort: the rest keep their order
    items.sort(key=lambda item: getattr(item, "originalname", item.name) not in LONGEST)
