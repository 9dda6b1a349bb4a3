"""Figures of a run (the paper's Figs. 2-11, plus force tracking) and of a comparison.

PNG files drawn with matplotlib's object API (``Figure``, which renders with
Agg on its own): no display needed, and the caller's pyplot backend (a
notebook's) is left as it was. Truth is drawn solid, estimates and
references dashed, with the same colours throughout.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mjforce.engine.metrics import failed_or_lost
from mjforce.world.surface import Circle, Surface

TRUTH, ESTIMATE, REFERENCE = "tab:blue", "tab:orange", "tab:green"


def _subplots(nrows: int = 1, ncols: int = 1, **kw) -> tuple[Figure, Any]:
    """pyplot's subplots without pyplot: a Figure of its own (nothing global, nothing to close)."""
    fig = Figure(figsize=kw.pop("figsize", None))
    return fig, fig.subplots(nrows, ncols, **kw)


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _time_plot(path: Path, title: str, ylabel: str, lines: list[tuple[np.ndarray, np.ndarray, dict]]) -> Path:
    """One panel of signals against time."""
    fig, ax = _subplots(figsize=(8, 3.5))
    for t, y, style in lines:
        ax.plot(t, y, **style)
    ax.set_title(title)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.legend(loc="best")
    return _save(fig, path)


def _surface(ax: Axes, surface: Surface | None) -> None:
    if surface is None:
        return
    if not isinstance(surface, Circle):  # a 3-D axes, or a profile in the arm's plane (a wave)
        for strip in surface.wireframe():
            ax.plot(*strip[:, : surface.dim].T, color="0.6", lw=0.8)
        return
    th = np.linspace(0, 2 * np.pi, 400)
    cx, cy = surface.centre
    ax.fill(cx + surface.radius * np.cos(th), cy + surface.radius * np.sin(th), color="0.85", zorder=0)
    ax.plot(
        cx + surface.radius * np.cos(th),
        cy + surface.radius * np.sin(th),
        color="0.4",
        lw=1,
        label="surface",
    )


def run_figures(s: dict[str, np.ndarray], title: str, surface: Surface | None, out: Path) -> list[Path]:
    """Write the figures of one run into ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    t, n = s["t_s"], s["q_rad"].shape[1]
    paths = []

    d = s["x_m"].shape[1]
    fig, axes = _subplots(d, 1, sharex=True, figsize=(8, 2.5 * d))
    for i, (ax, c) in enumerate(zip(axes, "xyz"[:d], strict=True)):
        ax.plot(t, s["x_m"][:, i], color=TRUTH, label=f"{c} (MuJoCo)")
        ax.plot(t, s["xd_m"][:, i], "--", color=REFERENCE, label=f"{c} desired")
        ax.set_ylabel(f"{c} [m]")
        ax.legend(loc="best")
    axes[0].set_title(f"Position tracking in Cartesian coordinates, {title}")
    axes[-1].set_xlabel("time [s]")
    paths.append(_save(fig, out / "cartesian_tracking.png"))

    fig, axes = _subplots(n, 1, sharex=True, figsize=(8, 2.5 * n), squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(t, s["qdot_rad_s"][:, j], color=TRUTH, label=f"q{j + 1} dot true")
        ax.plot(t, s["qdot_hat_rad_s"][:, j], "--", color=ESTIMATE, label=f"q{j + 1} dot estimated")
        ax.set_ylabel("[rad/s]")
        ax.legend(loc="best")
    axes[0, 0].set_title(f"Joint velocity, {title}")
    axes[-1, 0].set_xlabel("time [s]")
    paths.append(_save(fig, out / "joint_velocity.png"))

    err = s["qdot_hat_rad_s"] - s["qdot_rad_s"]
    lines = [(t, err[:, j], {"label": f"joint {j + 1}"}) for j in range(n)]
    paths.append(
        _time_plot(
            out / "velocity_error.png", f"Velocity estimation error (estimate - true), {title}", "[rad/s]", lines
        )
    )
    # from the planned point carried onto the true surface (the desired one where the plan is on it)
    e = 1e3 * (s["x_m"] - s.get("x_target_m", s["xd_m"]))
    lines = [(t, e[:, i], {"label": f"e_{c}"}) for i, c in enumerate("xyz"[:d])]
    paths.append(
        _time_plot(out / "position_error.png", f"Position tracking error (actual - desired), {title}", "[mm]", lines)
    )
    if "task_phase" in s and np.isfinite(s["task_phase"]).any():
        paths.append(_phases_figure(s, t, title, out))

    if d == 3:
        three = {"desired": s["xd_m"], "actual (MuJoCo)": s["x_m"]}
        paths.append(_path_3d(surface, three, title, out / "path_3d.png", s))
        return [*paths, _force_figure(s, t, title, out)]
    fig, ax = _subplots(figsize=(6, 5))
    _surface(ax, surface)
    ax.plot(s["xd_m"][:, 0], s["xd_m"][:, 1], "--", color=REFERENCE, label="desired")
    ax.plot(s["x_m"][:, 0], s["x_m"][:, 1], color=TRUTH, label="actual (MuJoCo)")
    pad = 0.03
    ax.set_xlim(np.nanmin(s["x_m"][:, 0]) - pad, np.nanmax(s["x_m"][:, 0]) + pad)
    ax.set_ylim(np.nanmin(s["x_m"][:, 1]) - pad, np.nanmax(s["x_m"][:, 1]) + pad)
    ax.set_aspect("equal")
    ax.set_title(f"Position tracking in the xy plane, {title}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best")
    paths.append(_save(fig, out / "xy_path.png"))
    paths.append(_force_figure(s, t, title, out))
    return paths


def _force_figure(s: dict[str, np.ndarray], t: np.ndarray, title: str, out: Path) -> Path:
    lines = [
        (t, s["force_d_N"], {"ls": "--", "color": REFERENCE, "label": "desired lambda_d"}),
        (t, s["force_N"], {"color": TRUTH, "label": "true (MuJoCo)"}),
    ]
    if np.isfinite(s["force_hat_N"]).any():
        lines.append((t, s["force_hat_N"], {"ls": ":", "color": ESTIMATE, "label": "estimated"}))
    if np.isfinite(s["force_obs_N"]).any():
        lines.append((t, s["force_obs_N"], {"ls": "-.", "color": ESTIMATE, "label": "observer's estimate"}))
    return _time_plot(out / "force.png", f"Force tracking, {title}", "normal force [N]", lines)


def _phases_figure(s: dict[str, np.ndarray], t: np.ndarray, title: str, out: Path) -> Path:
    """A whole task (approach, contact, slide, retract): the force, the angle between the normal
    the controller used and the true one, and the phase, over the run (the first touch marked)."""
    fig, axes = _subplots(3, 1, sharex=True, figsize=(8, 7.5), height_ratios=(3, 2, 1))
    axes[0].plot(t, s["force_d_N"], "--", color=REFERENCE, label="desired (after the switch)")
    axes[0].plot(t, s["force_N"], color=TRUTH, label="true (MuJoCo)")
    axes[0].plot(t, s["force_used_N"], ":", color=ESTIMATE, label="used by the controller")
    axes[0].set_ylabel("normal force [N]")
    cos = np.clip(np.sum(s["normal_used"] * s["normal"], axis=1), -1.0, 1.0)
    axes[1].plot(t, np.degrees(np.arccos(cos)), color=ESTIMATE, label="normal used vs true")
    axes[1].set_ylabel("angle [deg]")
    axes[2].plot(t, s["task_phase"], color="0.3", drawstyle="steps-post")
    axes[2].set_yticks([0, 1, 2], ["approach", "contact", "retract"])
    touch = np.flatnonzero(s["in_contact"])
    for ax in axes:
        if touch.size:
            ax.axvline(t[touch[0]], color="0.6", lw=0.8, ls="--")
    for ax in axes[:2]:
        ax.legend(loc="best")
    axes[0].set_title(f"Contact phases, {title} (dashed: first touch)")
    axes[-1].set_xlabel("time [s]")
    return _save(fig, out / "task_phases.png")


def _path_3d(
    surface: Surface | None,
    paths: dict[str, np.ndarray],
    title: str,
    out: Path,
    run: dict[str, np.ndarray] | None = None,
) -> Path:
    """Left: the whole scene, the robot's links at the start, middle and end of the run (from
    ``run``'s joint origins); right: the tip paths over the surface, zoomed, with the contact
    force drawn as arrows along the normal (1 mm per N) every tenth of the run."""
    fig = Figure(figsize=(12, 6))
    pts = np.concatenate(list(paths.values()))
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.02) + 0.03
    scene = pts
    if run is not None:
        scene = np.concatenate([pts, run["joints_m"].reshape(-1, 3)])
    slo, shi = np.nanmin(scene, axis=0), np.nanmax(scene, axis=0)
    smid, shalf = (slo + shi) / 2, float(np.max(shi - slo)) / 2 + 0.05
    for col, (c, h) in enumerate(((smid, shalf), (mid, half))):
        ax = fig.add_subplot(1, 2, col + 1, projection="3d")
        if surface is not None:
            for strip in surface.wireframe():
                inside = np.all(np.abs(strip - c) <= h, axis=1)
                ax.plot(*np.where(inside[:, None], strip, np.nan).T, color="0.75", lw=0.6)
        for i, (label, x) in enumerate(paths.items()):
            ax.plot(x[:, 0], x[:, 1], x[:, 2], "--" if i == 0 else "-", label=label, lw=1.5)
        if run is not None and col == 0:
            rows = len(run["t_s"])
            for k, shade in zip((0, rows // 2, rows - 1), ("0.7", "0.45", "0.2"), strict=True):
                chain = np.vstack([run["joints_m"][k], run["x_m"][k]])
                ax.plot(*chain.T, "-o", color=shade, ms=3, lw=2, label=f"robot at t = {run['t_s'][k]:.1f} s")
        if run is not None and col == 1:
            ks = np.linspace(0, len(run["t_s"]) - 1, 11).astype(int)
            f = run["normal"][ks] * run["force_N"][ks, None] * 1e-3
            x = run["x_m"][ks]
            ax.quiver(*x.T, *f.T, color=TRUTH, lw=1, label="contact force (1 mm/N)")
        for setter, v in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), c, strict=True):
            setter(v - h, v + h)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"Tip path, {title}")
    return _save(fig, out)


def comparison_figures(runs: dict[str, dict[str, np.ndarray]], surface: Surface | None, out: Path) -> list[Path]:
    """The schemes on shared axes: errors, force and path."""
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = _subplots(3, 1, sharex=True, figsize=(9, 8))
    for name, s in runs.items():
        t = s["t_s"]
        axes[0].plot(t, np.linalg.norm(s["qdot_hat_rad_s"] - s["qdot_rad_s"], axis=1), label=name)
        axes[1].plot(t, 1e3 * np.linalg.norm(s["x_m"] - s["xd_m"], axis=1), label=name)
        axes[2].plot(t, s["force_N"] - s["force_d_N"], label=name)
    axes[0].set_ylabel("|velocity error| [rad/s]")
    axes[1].set_ylabel("|position error| [mm]")
    axes[2].set_ylabel("force error [N]")
    axes[2].set_xlabel("time [s]")
    axes[0].set_title("Schemes compared (errors against MuJoCo ground truth)")
    for ax in axes:
        ax.legend(loc="best")
    paths = [_save(fig, out / "compare_errors.png")]

    first = next(iter(runs.values()))
    lines = [(first["t_s"], first["force_d_N"], {"ls": "--", "color": "k", "label": "desired"})]
    lines += [(s["t_s"], s["force_N"], {"label": f"{name} true"}) for name, s in runs.items()]
    paths.append(_time_plot(out / "compare_force.png", "Force tracking, schemes compared", "normal force [N]", lines))

    if first["x_m"].shape[1] == 3:
        three = {"desired": first["xd_m"], **{name: s["x_m"] for name, s in runs.items()}}
        paths.append(_path_3d(surface, three, "schemes compared", out / "compare_path_3d.png", first))
        return paths
    fig, ax = _subplots(figsize=(6, 5))
    _surface(ax, surface)
    ax.plot(first["xd_m"][:, 0], first["xd_m"][:, 1], "--", color="k", label="desired")
    for name, s in runs.items():
        ax.plot(s["x_m"][:, 0], s["x_m"][:, 1], label=name)
    xs = np.concatenate([s["x_m"] for s in runs.values()])
    ax.set_xlim(np.nanmin(xs[:, 0]) - 0.03, np.nanmax(xs[:, 0]) + 0.03)
    ax.set_ylim(np.nanmin(xs[:, 1]) - 0.03, np.nanmax(xs[:, 1]) + 0.03)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Path in the xy plane, schemes compared")
    ax.legend(loc="best")
    paths.append(_save(fig, out / "compare_xy_path.png"))
    return paths


def _categories(rows: list[dict], a: str, metrics: tuple[str, ...], out: Path, value) -> list[Path]:
    """One axis of names (the scenarios of a study): per metric, one panel per name with each
    seed's value, their mean and +- one standard deviation, each on its own scale so that the
    spread over seeds shows beside values that differ by decades between the names."""
    names = list(dict.fromkeys(r[a] for r in rows))
    paths = []
    for key in metrics:
        fig, axs = _subplots(1, len(names), figsize=(3.2 * len(names), 3.6), squeeze=False)
        for ax, name in zip(axs[0], names, strict=True):
            mine = [r for r in rows if r[a] == name]
            seeds = np.array([r["seed"] for r in mine])
            vals = np.array([value(r, key) for r in mine])
            ax.plot(seeds, vals, "o", ms=4, color=ESTIMATE)
            for r in mine:
                if failed_or_lost(r):
                    ax.plot(r["seed"], np.nanmin(vals) if np.isfinite(vals).any() else 0, "rx", ms=8)
            if np.isfinite(vals).any():
                mu, sd = np.nanmean(vals), np.nanstd(vals)
                ax.axhline(mu, color="k", lw=1)
                ax.axhspan(mu - sd, mu + sd, color="k", alpha=0.1)
                ax.set_title(f"{name}\n{mu:.4g} +- {sd:.2g}", fontsize=9)
            else:
                ax.set_title(f"{name}\n(no run ended ok)", fontsize=9)
            ax.set_xlabel("seed")
            ax.grid(True, alpha=0.3)
        axs[0][0].set_ylabel(key)
        fig.tight_layout()
        paths.append(_save(fig, out / f"{key}.png"))
    return paths


_OVERLAY_STYLES = ({"ls": "-", "lw": 2.0}, {"ls": "--", "lw": 1.5}, {"ls": ":", "lw": 1.5}, {"ls": "-.", "lw": 1.5},
                   {"ls": (0, (5, 1)), "lw": 1.0}, {"ls": (0, (1, 3)), "lw": 1.0})  # fmt: skip


def _index(values: list, v: float) -> float:
    """v as a fractional cell index on a heat map's axis (log-interpolated if the values are
    all positive and span a decade, as a logspace axis does)."""
    vals = np.asarray(values, dtype=float)
    if vals.min() > 0 and vals.max() / vals.min() >= 10 and v > 0:
        vals, v = np.log(vals), math.log(v)
    return float(np.interp(v, vals, np.arange(len(vals)), left=-0.5, right=len(vals) - 0.5))


def _draw_overlay(ax: Axes, overlay: dict, along: list, across: list, along_x: bool) -> None:
    for (label, where), style in zip(overlay["lines"].items(), _OVERLAY_STYLES, strict=False):
        pts = [(_index(along, where[c]), i) for i, c in enumerate(across) if np.isfinite(where.get(c, np.nan))]
        if not pts:
            continue
        pos, row = np.array(pts).T
        # each row a cell high: the line spans it, joined to the next row's
        line = np.repeat(pos, 2), np.ravel(np.column_stack([row - 0.5, row + 0.5]))
        # white, outlined in black: seen on the map's colours and on its empty (NaN) cells
        ax.plot(*(line if along_x else line[::-1]), color="white", **style, label=label,
                path_effects=[patheffects.withStroke(linewidth=3.5, foreground="black")])  # fmt: skip
    ax.legend(fontsize=7, loc="upper right", framealpha=0.6)


def theory_scatter(title: str, x_label: str, y_label: str, pairs: list[tuple[float, float, str]], path: Path) -> Path:
    """Predicted (x) against measured (y), one marker per point, with the line y = x."""
    path.parent.mkdir(parents=True, exist_ok=True)
    x, y = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    fig, ax = _subplots(figsize=(6, 5))
    ax.plot(x, y, "o")
    lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
    ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="measured = predicted")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def study_figures(
    rows: list[dict],
    axes: list[str],
    metrics: tuple[str, ...],
    out: Path,
    overlay: dict | None = None,
    title: str = "",
) -> list[Path]:
    """One axis: each metric against it (mean and spread over seeds; points that did not
    end ok marked); two axes: a heat map per metric, cells that did not end ok marked.
    overlay: lines to draw along one axis, {"axis": key, "lines": {label: {other axis's
    value (None with one axis): position on the axis}}, "curves": {metric: {label: (xs, ys)}}}
    (``mjforce.study.theories``; curves on one-axis figures only).
    title: what the figures are of (a scenario's name when a study has several)."""
    head = f"{title}: " if title else ""
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    if not rows or not axes or len(axes) > 2:
        return paths

    def value(r: dict, key: str) -> float:
        v = r.get(key)
        return float(v) if isinstance(v, int | float) and r["status"] == "ok" else np.nan

    def log_scale(vals: np.ndarray) -> bool:  # only where every value can be drawn on it
        vals = vals[np.isfinite(vals)]
        return vals.size > 1 and vals.min() > 0 and vals.max() / vals.min() >= 10

    if len(axes) == 1 and not all(isinstance(r[axes[0]], int | float) for r in rows):
        return _categories(rows, axes[0], metrics, out, value)
    if len(axes) == 1:
        a = axes[0]
        xs = sorted({r[a] for r in rows})
        for key in metrics:
            by = {x: [value(r, key) for r in rows if r[a] == x] for x in xs}
            mean = np.array([np.nanmean(v) if np.isfinite(v).any() else np.nan for v in by.values()])
            if not np.isfinite(mean).any():
                continue  # no point has this metric (a known normal has no estimate error): no empty figure
            spread = np.array([np.nanstd(v) if np.isfinite(v).any() else np.nan for v in by.values()])
            marked = [x for x in xs if any(r[a] == x and failed_or_lost(r) for r in rows)]
            fig, ax = _subplots(figsize=(7, 4))
            ax.errorbar(xs, mean, yerr=spread if np.nanmax(spread, initial=0) > 0 else None, marker="o", capsize=3)
            if marked:
                ax.plot(marked, [np.nanmin(mean) if np.isfinite(mean).any() else 0] * len(marked), "rx", ms=10,
                        label="diverged, lost contact or failed")  # fmt: skip
                ax.legend()
            if overlay and overlay["axis"] == a:
                for (label, where), style in zip(overlay["lines"].items(), _OVERLAY_STYLES, strict=False):
                    if np.isfinite(where.get(None, np.nan)) and min(xs) <= where[None] <= max(xs):
                        ax.axvline(where[None], color="k", **style, label=label)
                    elif np.isfinite(where.get(None, np.nan)):  # off the axis: say where
                        ax.plot([], [], color="k", **style, label=f"{label} at {where[None]:.3g} (off the axis)")
                for label, (cx, cy) in overlay.get("curves", {}).get(key, {}).items():
                    ax.plot(cx, cy, color="C3", lw=1.5, label=label)
                ax.legend(fontsize=8)
            if all(isinstance(x, int | float) for x in xs) and log_scale(np.array(xs, dtype=float)):
                ax.set_xscale("log")
            if log_scale(mean):
                ax.set_yscale("log")
            ax.set_xlabel(a)
            ax.set_ylabel(key)
            if title:
                ax.set_title(title, fontsize=10)
            ax.grid(True, alpha=0.3)
            paths.append(_save(fig, out / f"{key}.png"))
        return paths
    a, b = axes
    xs, ys = sorted({r[a] for r in rows}), sorted({r[b] for r in rows})
    for key in metrics:
        grid = np.full((len(ys), len(xs)), np.nan)
        marks = np.zeros_like(grid, dtype=bool)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                cell = [r for r in rows if r[a] == x and r[b] == y]
                vals = [value(r, key) for r in cell]
                if np.isfinite(vals).any():
                    grid[i, j] = np.nanmean(vals)
                marks[i, j] = any(failed_or_lost(r) for r in cell)
        if not np.isfinite(grid).any():
            continue  # no point has this metric: no empty map
        fig, ax = _subplots(figsize=(7, 5))
        finite = grid[np.isfinite(grid)]
        norm = None
        if finite.size and finite.min() > 0 and finite.max() / finite.min() >= 10:
            from matplotlib.colors import LogNorm

            norm = LogNorm(finite.min(), finite.max())
        im = ax.imshow(grid, origin="lower", aspect="auto", norm=norm, cmap="viridis")
        for i, j in zip(*np.nonzero(marks), strict=True):
            ax.text(j, i, "x", ha="center", va="center", color="red", fontsize=14)
        if overlay and overlay["axis"] in (a, b):
            _draw_overlay(ax, overlay, xs if overlay["axis"] == a else ys, ys if overlay["axis"] == a else xs,
                          along_x=overlay["axis"] == a)  # fmt: skip
        ax.set_xticks(range(len(xs)), [f"{x:.3g}" if isinstance(x, float) else str(x) for x in xs], rotation=45)
        ax.set_yticks(range(len(ys)), [f"{y:.3g}" if isinstance(y, float) else str(y) for y in ys])
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(f"{head}{key}\n(x: diverged, failed, or > 0.2 s out of contact)", fontsize=10)
        fig.colorbar(im, ax=ax, label=key)
        paths.append(_save(fig, out / f"{key}.png"))
    return paths
