"""Rerun recordings of runs: estimates against truth, the arm, the surface and the forces.

A run's time series are sent to Rerun as columns (``rr.send_columns``) on the
timeline ``sim_time``: all at once after a headless run, or in chunks of
``chunk_s`` simulated seconds while the run goes on when a viewer is
attached (``--spawn`` / ``--connect``). Nothing is logged per step.

Entities, under one prefix per scenario (``/<scenario>/...``, so that the
schemes of a ``compare`` sit side by side in one recording):

    world/surface                 the circle (static)
    world/tip_path/desired        the planned path (static)
    world/tip_path/actual         the path the tip took (static, at most 5000 points)
    world/arm, world/joints       the links and joints
    world/tip                     the tip point
    world/force/true|estimated|observer   the contact force as an arrow (1 mm per N)
    world/normal/estimated|observer       the estimated surface normal (3 cm long)
    position/joint<i>/true|desired, velocity/joint<i>/true|estimated,
    velocity_error/joint<i>, torque/joint<i>
    force/desired|true|estimated|observer|measured   (observer: the scenario's [observer])
    position_error/x|y|norm       tip minus desired, m

The time series hold every recorded row; the 3-D scene (the world/ entities
but the static ones) one row in every WORLD_PERIOD_S of simulated time (10 ms:
a 100 Hz animation to scrub through), which halves the time a recording
takes to write and shrinks its file, with nothing lost that a plot shows.

A default blueprint is saved with the recording: the spatial view beside the
time-series panels, truth and estimate in the same panel with fixed colours.
"""

from __future__ import annotations

import os
import shutil
import socket
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

# Rerun's own log lines (its Rust side) without terminal colour codes: they may land in a log file
os.environ.setdefault("RUST_LOG_STYLE", "never")
import rerun as rr
import rerun.blueprint as rrb

from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Surface

TIMELINE = "sim_time"
SEND_BLOCK = 20_000  #: rows sent to Rerun at a time
PATH_POINTS = 5_000  #: points at most in the drawn path of the tip
WORLD_PERIOD_S = 0.01  #: the 3-D scene is sent at this period of simulated time (or every row, if sparser)
LIVE_FLUSH_S = 10.0  #: the longest wait for a live viewer to take the data
FORCE_SCALE_M_PER_N = 1e-3
NORMAL_LENGTH_M = 0.03
TRUTH, ESTIMATE, DESIRED, MEASURED = (31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189)
EXTRA = [(214, 39, 40), (140, 86, 75), (227, 119, 194), (127, 127, 127)]
SCHEMES = [(31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14)]
ARM = (200, 200, 210)


@dataclass(frozen=True)
class RecordingOptions:
    """Where a recording goes.

    Attributes:
        path: the .rrd file, or None for no file.
        spawn: start a Rerun viewer and stream to it (needs a display).
        connect: the gRPC address of a running viewer to stream to, or None.
        chunk_s: simulated seconds per chunk when streaming live.
    """

    path: Path | None = None
    spawn: bool = False
    connect: str | None = None
    chunk_s: float = 0.5

    @property
    def live(self) -> bool:
        return self.spawn or self.connect is not None

    @property
    def enabled(self) -> bool:
        return self.path is not None or self.live


def _panel(origin: str, name: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, name=name)


def _world_view(prefix: str, name: str, dim: int = 2) -> rrb.Spatial3DView:
    """The arm's plane seen from +z, y up (the paper's x-y coordinates); a 3-D robot from the
    front, above and to the side, z up."""
    if dim == 2:
        eye = rrb.EyeControls3D(position=(0.25, 0.15, 0.75), look_target=(0.25, 0.15, 0.0), eye_up=(0.0, 1.0, 0.0))
    else:
        eye = rrb.EyeControls3D(position=(1.4, -0.9, 0.9), look_target=(0.3, 0.05, 0.2), eye_up=(0.0, 0.0, 1.0))
    return rrb.Spatial3DView(origin=f"/{prefix}/world", name=name, eye_controls=eye, line_grid=False)


def scheme_layout(prefix: str, n: int, dim: int = 2) -> rrb.Container:
    """One scheme: the spatial view beside velocity, force, error and torque panels."""
    p = f"/{prefix}"
    velocity = [_panel(f"{p}/velocity/joint{j + 1}", f"joint {j + 1} velocity [rad/s]") for j in range(n)]
    return rrb.Horizontal(
        _world_view(prefix, f"{prefix}: {'arm' if dim == 2 else 'robot'}, surface, forces", dim),
        rrb.Vertical(
            *velocity,
            _panel(f"{p}/force", "contact force [N]"),
            rrb.Tabs(
                _panel(f"{p}/velocity_error", "velocity error [rad/s]"),
                _panel(f"{p}/position_error", "position error [m]"),
                _panel(f"{p}/torque", "torque [N m]"),
                _panel(f"{p}/position", "joint position [rad]"),
            ),
        ),
        column_shares=[2, 3],
        name=prefix,
    )


def blueprint(prefixes: Sequence[str], n: int, dim: int = 2) -> rrb.Blueprint:
    """One tab per scheme; with several, a first tab of the schemes side by side. dim: the
    task space's (2 for the planar arm, 3 for a robot on a 3-D surface)."""
    tabs = [scheme_layout(p, n, dim) for p in prefixes]
    if len(prefixes) > 1:

        def across(leaves: list[str], name: str) -> rrb.TimeSeriesView:
            # one colour per scheme here, where the schemes share a panel
            paths = {f"/{p}/{leaf}": (i, p, leaf) for i, p in enumerate(prefixes) for leaf in leaves}
            overrides = {
                path: rr.SeriesLines(colors=[SCHEMES[i % len(SCHEMES)]], names=f"{p} {leaf}")
                for path, (i, p, leaf) in paths.items()
            }
            return rrb.TimeSeriesView(contents=list(paths), name=name, overrides=overrides)

        side = rrb.Vertical(
            rrb.Horizontal(*(_world_view(p, p, dim) for p in prefixes)),
            rrb.Horizontal(
                across(["position_error/norm"], "|position error| [m]"),
                across(["force/true"], "true force [N]"),
                across([f"velocity_error/joint{j + 1}" for j in range(n)], "velocity error [rad/s]"),
            ),
            name="side by side",
        )
        tabs.insert(0, side)
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True)


def _3d(x: np.ndarray) -> np.ndarray:
    """Task-space points to world points (..., 3): the planar arm's (..., 2) at z = 0."""
    if x.shape[-1] == 3:
        return x
    return np.concatenate([x[..., :2], np.zeros((*x.shape[:-1], 1))], axis=-1)


def viewer_executable() -> str | None:
    """The ``rerun`` viewer that rerun-sdk installed beside this Python, else the one on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else shutil.which("rerun")


def viewer_reachable(url: str, timeout_s: float = 2.0) -> bool:
    """True if something listens at the host and port of a rerun+http://host:port/... address."""
    parts = urlsplit(url.replace("rerun+", "", 1))
    try:
        with socket.create_connection((parts.hostname or "127.0.0.1", parts.port or 9876), timeout=timeout_s):
            return True
    except OSError:
        return False


class Recorder:
    """One Rerun recording stream with its sinks and blueprint; ``close()`` when done."""

    def __init__(self, options: RecordingOptions, prefixes: Sequence[str], n: int, name: str, dim: int = 2) -> None:
        self.options = options
        self.rec = rr.RecordingStream("mjforce", recording_id=f"{name}-{time.time_ns()}")
        self.rec.send_recording_name(name)
        bp = blueprint(prefixes, n, dim)
        sinks: list[rr.LogSinkLike] = []
        if options.path is not None:
            options.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(options.path)))
        if options.spawn:
            # a viewer listening on the default port, the one rerun-sdk installed beside Python
            rr.spawn(connect=False, recording=self.rec, executable_path=viewer_executable())
            sinks.append(rr.GrpcSink())
        if options.connect is not None:
            sinks.append(rr.GrpcSink(options.connect))
        self.rec.set_sinks(*sinks, default_blueprint=bp)
        self.seconds = 0.0  # wall time spent logging

    def run_logger(self, prefix: str, dyn: Dynamics, surface: Surface | None, desired_path: np.ndarray) -> RunLogger:
        return RunLogger(self, prefix, dyn, surface, desired_path)

    def flush(self) -> str:
        """Wait for the sinks to take what was logged; "" or what went wrong (a live viewer
        that went away must neither hang the run nor cost its other outputs)."""
        t0 = time.perf_counter()
        problem = ""
        try:
            self.rec.flush(timeout_sec=LIVE_FLUSH_S if self.options.live else 1e38)
        except RuntimeError as e:
            problem = f"the Rerun viewer did not take all the data ({e})"
        self.seconds += time.perf_counter() - t0
        return problem

    def close(self) -> str:
        """Flush and end the recording; "" or what went wrong. A file that did not get its
        footer (a full disk) is renamed ``*.incomplete``: no truncated file looks whole."""
        problem = self.flush()
        self.rec.disconnect()
        path = self.options.path
        if path is not None and path.exists() and not rrd_is_whole(path):
            kept = path.with_name(path.name + ".incomplete")
            os.replace(path, kept)
            problem = "; ".join(filter(None, [problem, f"{path}: not written whole (a full disk?); kept as {kept}"]))
        return problem


def rrd_is_whole(path: Path) -> bool:
    """True if a recording file ends with Rerun's footer (it was written to its end)."""
    import rerun.chunk as rc

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc.RrdReader(path)
        except Exception:  # not a recording at all
            return False
    return not any("truncated" in str(w.message) or "no footer" in str(w.message) for w in caught)


class RunLogger:
    """Sends one run's rows [k0, k1) as columns; static entities once, at the start."""

    def __init__(
        self, recorder: Recorder, prefix: str, dyn: Dynamics, surface: Surface | None, desired_path: np.ndarray
    ) -> None:
        t0 = time.perf_counter()
        self.recorder, self.rec, self.p, self.dyn = recorder, recorder.rec, f"/{prefix}", dyn
        self.sent = 0
        self.world_every = 0  # rows per 3-D scene row, known from the first two rows
        rec, p = self.rec, self.p
        # the planar arm's gravity is along -y; a 3-D robot's along -z
        up = (
            rr.ViewCoordinates.RIGHT_HAND_Y_UP
            if surface is None or surface.dim == 2
            else rr.ViewCoordinates.RIGHT_HAND_Z_UP
        )
        rec.log(f"{p}/world", up, static=True)
        if surface is not None:
            rec.log(f"{p}/world/surface", rr.LineStrips3D(surface.wireframe(), colors=[(150, 150, 150)]), static=True)
        rec.log(
            f"{p}/world/tip_path/desired",
            rr.LineStrips3D([_3d(desired_path)], colors=[DESIRED], radii=0.0015),
            static=True,
        )
        rec.log(f"{p}/world/arm", rr.LineStrips3D.from_fields(colors=[ARM], radii=0.006), static=True)
        rec.log(f"{p}/world/joints", rr.Points3D.from_fields(colors=[(90, 90, 100)], radii=0.012), static=True)
        rec.log(f"{p}/world/tip", rr.Points3D.from_fields(colors=[TRUTH], radii=0.006), static=True)
        styles = {
            "position/joint{j}/true": (TRUTH, "true"),
            "position/joint{j}/desired": (DESIRED, "desired"),
            "velocity/joint{j}/true": (TRUTH, "true"),
            "velocity/joint{j}/estimated": (ESTIMATE, "estimated"),
            "velocity_error/joint{j}": (None, "estimate - true"),
            "torque/joint{j}": (None, "torque"),
        }
        for j in range(dyn.n):
            for leaf, (colour, label) in styles.items():
                colour = colour or EXTRA[j % len(EXTRA)]
                rec.log(
                    f"{p}/{leaf.format(j=j + 1)}",
                    rr.SeriesLines(colors=[colour], names=f"joint {j + 1} {label}"),
                    static=True,
                )
        for leaf, colour in (("desired", DESIRED), ("true", TRUTH), ("estimated", ESTIMATE), ("measured", MEASURED)):
            rec.log(f"{p}/force/{leaf}", rr.SeriesLines(colors=[colour], names=f"{leaf} force"), static=True)
        for leaf, colour in zip((*"xyz"[: surface.dim if surface is not None else 2], "norm"), EXTRA, strict=False):
            rec.log(f"{p}/position_error/{leaf}", rr.SeriesLines(colors=[colour], names=f"e_{leaf}"), static=True)
        recorder.seconds += time.perf_counter() - t0

    def _scalars(self, path: str, times: rr.TimeColumn, values: np.ndarray) -> None:
        if np.all(np.isnan(values)):
            return  # a signal this run does not have (e.g. no force estimate)
        self.rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))

    def send(self, S: dict[str, np.ndarray], k1: int) -> None:
        """Send rows [sent, k1) of the run's arrays, in blocks that bound the memory it takes."""
        if k1 <= self.sent:
            return
        while self.sent < k1:
            self._send_block(S, min(k1, self.sent + SEND_BLOCK))
        t0 = time.perf_counter()
        # the path so far, as one static strip of at most PATH_POINTS points (drawing only)
        every = max(1, k1 // PATH_POINTS)
        path = np.concatenate([S["x_m"][:k1:every], S["x_m"][k1 - 1 : k1]])
        self.rec.log(
            f"{self.p}/world/tip_path/actual", rr.LineStrips3D([_3d(path)], colors=[TRUTH], radii=0.001), static=True
        )
        self.recorder.seconds += time.perf_counter() - t0

    def _send_block(self, S: dict[str, np.ndarray], k1: int) -> None:
        k0 = self.sent
        t0 = time.perf_counter()
        p = self.p
        sl = slice(k0, k1)
        times = rr.TimeColumn(TIMELINE, duration=S["t_s"][sl])
        for j in range(self.dyn.n):
            J = f"joint{j + 1}"
            self._scalars(f"{p}/position/{J}/true", times, S["q_rad"][sl, j])
            self._scalars(f"{p}/position/{J}/desired", times, S["qd_rad"][sl, j])
            self._scalars(f"{p}/velocity/{J}/true", times, S["qdot_rad_s"][sl, j])
            self._scalars(f"{p}/velocity/{J}/estimated", times, S["qdot_hat_rad_s"][sl, j])
            self._scalars(f"{p}/velocity_error/{J}", times, S["qdot_hat_rad_s"][sl, j] - S["qdot_rad_s"][sl, j])
            self._scalars(f"{p}/torque/{J}", times, S["tau_Nm"][sl, j])
        self._scalars(f"{p}/force/desired", times, S["force_d_N"][sl])
        self._scalars(f"{p}/force/true", times, S["force_N"][sl])
        self._scalars(f"{p}/force/estimated", times, S["force_hat_N"][sl])
        self._scalars(f"{p}/force/observer", times, S["force_obs_N"][sl])
        self._scalars(f"{p}/force/measured", times, S["force_meas_N"][sl])
        err = S["x_m"][sl] - S["xd_m"][sl]
        for i, c in enumerate("xyz"[: err.shape[1]]):
            self._scalars(f"{p}/position_error/{c}", times, err[:, i])
        self._scalars(f"{p}/position_error/norm", times, np.linalg.norm(err, axis=1))

        self._send_world(S, k0, k1)
        self.sent = k1
        self.recorder.seconds += time.perf_counter() - t0

    def _send_world(self, S: dict[str, np.ndarray], k0: int, k1: int) -> None:
        """The 3-D scene of rows [k0, k1): one row every WORLD_PERIOD_S (the rows k with
        k % world_every == 0, so that blocks join up)."""
        if self.world_every == 0:
            t = S["t_s"]
            self.world_every = max(1, round(WORLD_PERIOD_S / (t[1] - t[0]))) if k1 > 1 else 1
        every = self.world_every
        sl = slice(k0 + (-k0) % every, k1, every)
        rec, p = self.rec, self.p
        times = rr.TimeColumn(TIMELINE, duration=S["t_s"][sl])
        x = _3d(S["x_m"][sl])
        joints = S["joints_m"][sl]
        rows = len(x)
        if rows == 0:
            return
        rec.send_columns(
            f"{p}/world/arm",
            indexes=[times],
            columns=rr.LineStrips3D.columns(strips=np.concatenate([joints, x[:, None]], axis=1)).partition([1] * rows),
        )
        rec.send_columns(
            f"{p}/world/joints",
            indexes=[times],
            columns=rr.Points3D.columns(positions=joints.reshape(-1, 3)).partition([joints.shape[1]] * rows),
        )
        rec.send_columns(f"{p}/world/tip", indexes=[times], columns=rr.Points3D.columns(positions=x))
        self._arrow("force/true", times, x, _3d(S["normal"][sl] * S["force_N"][sl, None] * FORCE_SCALE_M_PER_N))
        f_hat = S["force_hat_N"][sl, None] * FORCE_SCALE_M_PER_N
        self._arrow("force/estimated", times, x, _3d(S["normal_hat"][sl] * f_hat))
        self._arrow("normal/estimated", times, x, _3d(S["normal_hat"][sl] * NORMAL_LENGTH_M))
        f_obs = S["force_obs_N"][sl, None] * FORCE_SCALE_M_PER_N
        self._arrow("force/observer", times, x, _3d(S["normal_obs"][sl] * f_obs))
        self._arrow("normal/observer", times, x, _3d(S["normal_obs"][sl] * NORMAL_LENGTH_M))

    def _arrow(self, leaf: str, times: rr.TimeColumn, origins: np.ndarray, vectors: np.ndarray) -> None:
        if np.all(np.isnan(vectors)):
            return
        colour = TRUTH if leaf.endswith("true") else ESTIMATE
        vectors = np.nan_to_num(vectors)
        self.rec.send_columns(
            f"{self.p}/world/{leaf}",
            indexes=[times],
            columns=rr.Arrows3D.columns(origins=origins, vectors=vectors),
        )
        if self.sent == 0:
            self.rec.log(f"{self.p}/world/{leaf}", rr.Arrows3D.from_fields(colors=[colour], radii=0.002), static=True)
