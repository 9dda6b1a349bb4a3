"""Issue 10: mjforce installs only its own import names and leaves no MUJOCO_LOG.TXT behind."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

import mjforce
from mjforce.engine.mujoco_warnings import MuJoCoWarning
from mjforce.outputs.files import read_series

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    # built from a copy: setuptools writes mjforce.egg-info into the tree it builds, and one in
    # the clone, half written, would shadow the installed metadata (its entry points) for the
    # other worker's tests while this one builds
    src = tmp_path_factory.mktemp("source") / "mjforce"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "runs", "__pycache__", ".*_cache"))  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(src)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    (whl,) = out.glob("mjforce-*.whl")
    return whl


@pytest.mark.slow
def test_the_wheel_holds_only_mjforce(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert top == {"mjforce", "mjforce-0.1.0.dist-info"}, top  # no data files beside the package
    assert "mjforce/estimators/gpi.py" in names and "mjforce/controllers/hybrid.py" in names
    assert "mjforce/models/two_link_surface.xml" in names  # the models as package data
    # every module in it is one of the tree's, no more (an old build/ folder carries old ones along)
    sources = {f"mjforce/{p.relative_to(ROOT / 'mjforce').as_posix()}" for p in (ROOT / "mjforce").rglob("*.py")}
    sources |= {f"mjforce/{p.relative_to(ROOT).as_posix()}" for d in ("estimators", "controllers")
                for p in (ROOT / d).rglob("*.py")}  # fmt: skip
    assert {n for n in names if n.endswith(".py")} == sources, {n for n in names if n.endswith(".py")} ^ sources
    entry_points = zipfile.ZipFile(wheel).read("mjforce-0.1.0.dist-info/entry_points.txt").decode()
    assert "gpi = mjforce.estimators.gpi:GPIObserver" in entry_points
    assert "hybrid = mjforce.controllers.hybrid:HybridController" in entry_points


@pytest.mark.slow
def test_a_regular_install_exposes_no_estimators_or_controllers_module(wheel: Path, tmp_path: Path) -> None:
    """A non-editable install into a fresh virtual environment, run from outside the clone."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    r = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--quiet", str(wheel)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    site = Path(subprocess.check_output([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                        text=True).strip())  # fmt: skip
    # mjforce's dependencies from this environment, after the venv's own site-packages: a plain
    # path line and their own .pth files (pinocchio's cmeel prefix), not this environment's
    # editable mjforce
    deps = Path(sysconfig.get_paths()["purelib"])
    (site / "deps.pth").write_text(f"{deps}\n")
    for pth in deps.glob("*.pth"):
        if not pth.name.startswith("__editable__"):
            (site / f"zz-{pth.name}").write_text(pth.read_text())
    probe = (
        "import importlib.util as u, mjforce, mjforce.estimators.gpi, mjforce.controllers.hybrid;"
        "from mjforce.plugins import registry;"
        "print(mjforce.__file__);"
        "print(u.find_spec('estimators'), u.find_spec('controllers'));"
        "print(registry.load(registry.ESTIMATORS, 'levant').__module__)"
    )
    r = subprocess.run([py, "-c", probe], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    where, specs, module = r.stdout.splitlines()
    assert where.startswith(str(site)), where  # the installed copy, not the clone
    assert specs == "None None"
    assert module == "mjforce.estimators.levant"
    r = subprocess.run([venv / "bin" / "mjforce", "list"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "gpi" in r.stdout and "hybrid" in r.stdout and "paper-levant" in r.stdout
    # the model file from the package's data, not the clone's models/
    r = subprocess.run([py, "-c", "from mjforce.world.model import MODELS_DIR; print(MODELS_DIR)"],
                       capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0 and r.stdout.strip().startswith(str(site)), (r.stdout, r.stderr)


def _unstable(d: mujoco.MjData) -> None:
    d.qvel[0] = 1e200


def test_mujoco_warnings_are_python_warnings_and_no_log_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>")
    d = mujoco.MjData(m)
    _unstable(d)
    with pytest.warns(MuJoCoWarning, match="MuJoCo: Nan, Inf or huge value in QVEL"):
        mujoco.mj_step(m, d)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mjforce.__version__


def test_a_run_lists_mujocos_warnings_and_writes_no_log_file(tmp_path: Path) -> None:
    """A controller that asks for an absurd torque: MuJoCo warns, the run says so, no log file."""
    script = (
        "import sys, numpy as np\n"
        "from mjforce.scenario.scenario import load\n"
        "from mjforce.scenario.build import build\n"
        "from mjforce.outputs.files import run_scenario\n"
        "sc = load('paper-levant', ['simulation.duration_s=0.2', 'outputs.figures=false'])\n"
        "sim = build(sc)\n"
        "sim.controller.update = lambda u: np.full(2, 1e200)\n"
        "o = run_scenario(sc, __import__('pathlib').Path('out'), sim=sim)\n"
        "print(o.metrics['status']); print(o.metrics['reason']); print(o.metrics['warnings'])\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    status, reason, warnings = r.stdout.splitlines()
    # MuJoCo refuses the torque (and would silently apply zero): the run has diverged
    assert status == "diverged" and "mjWARN_BADCTRL" in reason
    assert "MuJoCo: Nan, Inf or huge value in CTRL" in warnings
    assert "WARNING" not in r.stdout  # MuJoCo's own print to stdout is gone too
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert np.isfinite(read_series(tmp_path / "out")["t_s"]).all()


def test_the_repository_tracks_no_log_file() -> None:
    tracked = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT).stdout.split()
    assert "MUJOCO_LOG.TXT" not in tracked
    assert "MUJOCO_LOG.TXT" in (ROOT / ".gitignore").read_text().split()
