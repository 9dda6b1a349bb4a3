"""The figures of merit of one run, computed from its time series (metrics.json).

Over the evaluation window [t_eval, t_end] (t_eval = 1 s by default), SI
units in the names. Position error is the tip's Cartesian distance from its
reference (and its part along the true surface, orthogonal to the true normal
at the tip: a path planned off the real surface cannot be followed across it);
force error is the true (MuJoCo) contact force minus lambda_d;
estimate errors compare each estimate with the ground truth recorded at
the same instant.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit, part
from mjforce.engine import force_dynamics

CONTACT_GRACE_S = 0.1  #: contact may be made during the first 0.1 s; contact_lost_s counts after it
#: a metrics window [t_eval, end] of fewer control steps falls back to the whole run (an RMS of a
#: handful of samples would read like a run's)
MIN_WINDOW_STEPS = 100
#: the metrics of a contact task: None in free motion (no contact asked for)
CONTACT_METRICS = ("rms_force_error_N", "max_force_error_N", "mean_force_error_N", "force_error_peak_to_peak_N",
                   "contact_lost_s")  # fmt: skip
#: the paper's task, met: contact kept after the grace time, RMS force and position errors at most these
TARGET_RMS_FORCE_ERROR_N = 2.0
TARGET_RMS_POSITION_ERROR_M = 1e-3


#: out of contact longer than this in all, a study point is drawn as failed (the default
#: simulation.contact_loss_limit_s)
STUDY_CONTACT_LOSS_S = 0.2


def failed_or_lost(m: dict) -> bool:
    """True if a run (its metrics.json, or a results.csv row) did not end ok, or was out of
    contact for more than STUDY_CONTACT_LOSS_S: the points a study's maps mark."""
    lost = m.get("contact_lost_s")
    flagged = m.get("contact_lost") in (True, "True", "true")  # metrics.json, or a results.csv cell
    return m.get("status") != "ok" or flagged or (isinstance(lost, int | float) and lost > STUDY_CONTACT_LOSS_S)


#: the targets of a whole task besides the others (its metrics.json's ``targets`` hold them)
WHOLE_TASK_TARGETS = ("impact_peak_force_N", "settle_time_s", "rms_normal_used_error_deg", "contact_losses")


def targets_of(m: dict) -> dict[str, float]:
    """The targets a run was judged against: its metrics.json's ``targets`` (the scenario's
    ``targets.*`` keys), or the paper's task's defaults."""
    t = m.get("targets") if isinstance(m.get("targets"), dict) else {}
    out = {
        "rms_force_error_N": float(t.get("rms_force_error_N", TARGET_RMS_FORCE_ERROR_N)),
        "rms_position_error_m": float(t.get("rms_position_error_m", TARGET_RMS_POSITION_ERROR_M)),
        "contact_lost_s": float(t.get("contact_lost_s", 0.0)),
    }
    # a whole task's (approach, contact, slide, retract): its transition too
    return out | {k: float(t[k]) for k in WHOLE_TASK_TARGETS if k in t}


def missed_targets(m: dict) -> list[str]:
    """What a run's metrics miss of its targets (empty: met), each as 'key value > bound'."""

    def over(key: str, bound: float) -> str:
        v = m.get(key)
        if not isinstance(v, int | float) or not math.isfinite(v):
            return f"{key} n/a"
        return f"{key} {v:.4g} > {bound:g}" if v > bound else ""

    if m.get("status", "ok") != "ok":
        return [f"status {m.get('status')}"]
    return [w for w in (over(k, b) for k, b in targets_of(m).items()) if w]


def meets_targets(m: dict) -> bool:
    """True if a run's metrics (metrics.json, or a results.csv row) meet its targets and it
    ended ok: contact kept after the grace time (at most ``contact_lost_s`` out), RMS force
    and position errors within their bounds."""
    return not missed_targets(m)


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _mean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else None


def _peak_to_peak(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(x) - np.min(x)) if x.size else None


def _max_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def _angles_deg(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Row by row, the angle between unit vectors, degrees (NaN where the estimate is)."""
    return np.degrees(np.arccos(np.clip(np.sum(estimate * truth, axis=1), -1.0, 1.0)))


def compute(
    series: dict[str, np.ndarray],
    t_eval_s: float,
    control_dt_s: float,
    contact_task: bool = True,
    t_end_s: float = math.inf,
) -> dict[str, Any]:
    """The metrics; force and contact ones are None for a free-motion task (no contact asked).

    ``control_dt_s`` is the time one recorded row stands for (the control period times
    ``simulation.record_every``).
    """
    t = series["t_s"]
    w = (t >= t_eval_s) & (t < t_end_s)
    # (the rule of ``finish``, counted in recorded rows: the same with every step recorded)
    whole = np.count_nonzero(w) < MIN_WINDOW_STEPS and np.count_nonzero(w) < len(t)
    if whole:  # too short a window (or a run that stopped before it): the whole run
        w = np.ones_like(t, dtype=bool)
    err = series["x_m"] - series.get("x_target_m", series["xd_m"])
    pos = np.linalg.norm(err, axis=1)
    along_n = np.sum(err * series["normal"], axis=1)
    tangential = np.sqrt(np.maximum(pos * pos - along_n * along_n, 0.0))
    force = series["force_N"] - series["force_d_N"]
    vel = np.linalg.norm(series["qdot_hat_rad_s"] - series["qdot_rad_s"], axis=1)
    vel_joint = series["qdot_hat_rad_s"] - series["qdot_rad_s"]
    f_hat = series["force_hat_N"] - series["force_N"]
    normal_deg = _angles_deg(series["normal_hat"], series["normal"])
    f_obs = series["force_obs_N"] - series["force_N"]
    obs_deg = _angles_deg(series["normal_obs"], series["normal"])
    counted = t >= CONTACT_GRACE_S if t_end_s == math.inf else (t >= t_eval_s) & (t < t_end_s)
    out_of_contact = (~series["in_contact"]) & counted
    m = {
        "t_eval_s": t_eval_s,
        "metrics_window": "whole run" if whole else "from t_eval_s",
        "rms_position_error_m": _rms(pos[w]),
        "max_position_error_m": _max_abs(pos[w]),
        "rms_tangential_position_error_m": _rms(tangential[w]),
        "rms_force_error_N": _rms(force[w]),
        "max_force_error_N": _max_abs(force[w]),
        "mean_force_error_N": _mean(force[w]),
        "force_error_peak_to_peak_N": _peak_to_peak(force[w]),
        "rms_force_estimate_error_N": _rms(f_hat[w]),
        "mean_force_estimate_error_N": _mean(f_hat[w]),
        "max_force_estimate_error_N": _max_abs(f_hat[w]),
        "rms_velocity_error_rad_s": _rms(vel[w]),
        "max_velocity_error_rad_s": _max_abs(vel[w]),
        "rms_velocity_error_per_joint_rad_s": [_rms(vel_joint[w, j]) for j in range(vel_joint.shape[1])],
        "rms_normal_estimate_error_deg": _rms(normal_deg[w]),
        "rms_observer_force_error_N": _rms(f_obs[w]),
        "mean_observer_force_error_N": _mean(f_obs[w]),
        "max_observer_force_error_N": _max_abs(f_obs[w]),
        "rms_observer_normal_error_deg": _rms(obs_deg[w]),
        "contact_lost_s": float(np.count_nonzero(out_of_contact) * control_dt_s),
        "max_penetration_m": _max_abs(np.maximum(series["penetration_m"], 0.0)),
    }
    if not contact_task:
        m.update(dict.fromkeys(CONTACT_METRICS))
    return m


# -- the same metrics from every control step, accumulated by the loop ---------------------------
# per window (0: t >= t_eval, 1: the whole run) a block of sums, counts and maxima:
(_N, _POS2, _POS_MAX, _F2, _F_MAX, _FH_N, _FH2, _FH_MAX, _V2, _V_MAX, _NH_N, _NH2, _QM2, _FM_N, _FM2, _TA2, _TP2,
 _F1, _FH1, _F_N, _F_HI, _F_LO, _FO_N, _FO1, _FO2, _FO_MAX, _NO_N, _NO2) = range(28)  # fmt: skip
_BLOCK = 28  # then n per-joint sums of squared velocity errors
_OUT, _PEN = 0, 1  # after both windows: steps out of contact after the grace time, max penetration
_TAIL = 2  # then the force dynamics' block (``mjforce.engine.force_dynamics``)


def accumulator(n: int, dynamics: np.ndarray | None = None) -> np.ndarray:
    """The zeroed sums for ``accumulate``: two windows of (28 + n), then 2, then the force
    dynamics' block for the run's force profile (``force_dynamics.params``; None: none)."""
    p = force_dynamics.params(None, 0.0) if dynamics is None else dynamics
    return np.concatenate([np.zeros(2 * (_BLOCK + n) + _TAIL), force_dynamics.block(p)])


@jit
def _angle_deg(estimate: np.ndarray, truth: np.ndarray) -> float:
    """The angle between two unit vectors, degrees (NaN if the estimate is not there)."""
    cos = 0.0
    for a in range(truth.shape[0]):
        cos += estimate[a] * truth[a]
    return math.degrees(math.acos(min(1.0, max(-1.0, cos)))) if math.isfinite(cos) else np.nan


@jit
def accumulate(bus: np.ndarray, L: np.ndarray, acc: np.ndarray, t_eval_s: float, t_end_s: float) -> None:
    """Add one control step (every step, recorded or not) to the metrics' sums (the window:
    t_eval_s <= t <= t_end_s). The position error is from X_TARGET, the plan's point on the
    true surface (XD where the plan is on it)."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    t = bus[L[S.T]]
    x, xd = part(bus, L, S.X, d), part(bus, L, S.X_TARGET, d)
    qdot, qhat = part(bus, L, S.QDOT, n), part(bus, L, S.QDOT_HAT, n)
    nrm, nhat = part(bus, L, S.NORMAL, d), part(bus, L, S.NORMAL_HAT, d)
    pos2, along_n = 0.0, 0.0
    for a in range(d):
        pos2 += (x[a] - xd[a]) ** 2
        along_n += (x[a] - xd[a]) * nrm[a]
    tpos2 = pos2 - along_n * along_n  # the error's part along the true surface (orthogonal to its normal)
    f_err = bus[L[S.F]] - bus[L[S.F_D]]
    fh_err = bus[L[S.F_HAT]] - bus[L[S.F]]
    v2 = 0.0
    for j in range(n):
        v2 += (qhat[j] - qdot[j]) ** 2
    qm2, ta2 = 0.0, 0.0
    qm, tau, tau_a = part(bus, L, S.Q_MEAS, n), part(bus, L, S.TAU, n), part(bus, L, S.TAU_APPLIED, n)
    for j in range(n):
        qm2 += (qm[j] - bus[L[S.Q] + j]) ** 2
        ta2 += (tau_a[j] - tau[j]) ** 2
    fm_err = bus[L[S.F_MEAS]] - bus[L[S.F]]
    deg = _angle_deg(nhat, nrm)
    fo_err = bus[L[S.F_OBS]] - bus[L[S.F]]
    deg_obs = _angle_deg(part(bus, L, S.NORMAL_OBS, d), nrm)
    for w in range(2):
        if w == 0 and (t < t_eval_s or t >= t_end_s):
            continue
        b = acc[w * (_BLOCK + n) : (w + 1) * (_BLOCK + n)]
        b[_N] += 1.0
        if math.isfinite(tpos2):
            b[_TP2] += max(tpos2, 0.0)
        if math.isfinite(pos2):
            b[_POS2] += pos2
            b[_POS_MAX] = max(b[_POS_MAX], math.sqrt(pos2))
        if math.isfinite(f_err):
            b[_F1] += f_err
            b[_F2] += f_err * f_err
            b[_F_MAX] = max(b[_F_MAX], abs(f_err))
            b[_F_HI] = f_err if b[_F_N] == 0.0 else max(b[_F_HI], f_err)
            b[_F_LO] = f_err if b[_F_N] == 0.0 else min(b[_F_LO], f_err)
            b[_F_N] += 1.0
        if math.isfinite(fh_err):
            b[_FH_N] += 1.0
            b[_FH1] += fh_err
            b[_FH2] += fh_err * fh_err
            b[_FH_MAX] = max(b[_FH_MAX], abs(fh_err))
        if math.isfinite(v2):
            b[_V2] += v2
            b[_V_MAX] = max(b[_V_MAX], math.sqrt(v2))
            for j in range(n):
                b[_BLOCK + j] += (qhat[j] - qdot[j]) ** 2
        if math.isfinite(deg):
            b[_NH_N] += 1.0
            b[_NH2] += deg * deg
        if math.isfinite(fo_err):
            b[_FO_N] += 1.0
            b[_FO1] += fo_err
            b[_FO2] += fo_err * fo_err
            b[_FO_MAX] = max(b[_FO_MAX], abs(fo_err))
        if math.isfinite(deg_obs):
            b[_NO_N] += 1.0
            b[_NO2] += deg_obs * deg_obs
        b[_QM2] += qm2
        b[_TA2] += ta2
        if math.isfinite(fm_err):
            b[_FM_N] += 1.0
            b[_FM2] += fm_err * fm_err
    tail = acc[2 * (_BLOCK + n) :]
    # out of contact: after the grace time, or, for a whole task (a window that ends), in its slide
    counted = t >= CONTACT_GRACE_S if t_end_s == math.inf else t_eval_s <= t < t_end_s
    if counted and bus[L[S.IN_CONTACT]] == 0.0:
        tail[_OUT] += 1.0
    tail[_PEN] = max(tail[_PEN], bus[L[S.PENETRATION]])
    force_dynamics.accumulate(tail[_TAIL:], t, bus[L[S.F]], bus[L[S.F_D]])


def finish(acc: np.ndarray, n: int, t_eval_s: float, control_dt_s: float, contact_task: bool = True) -> dict[str, Any]:
    """The metrics of ``compute``, from the sums of every step (the window falls back to the
    whole run if it holds fewer than MIN_WINDOW_STEPS control steps)."""
    whole = acc[_N] < MIN_WINDOW_STEPS and acc[_BLOCK + n + _N] > acc[_N]  # too short a window: the whole run
    win = acc[_BLOCK + n : 2 * (_BLOCK + n)] if whole else acc[: _BLOCK + n]
    tail = acc[2 * (_BLOCK + n) :]

    def rms(total: float, count: float) -> float | None:
        return math.sqrt(total / count) if count > 0 else None

    def mean(total: float, count: float) -> float | None:
        return total / count if count > 0 else None

    steps = win[_N]
    m = {
        "t_eval_s": t_eval_s,
        "metrics_window": "whole run" if whole else "from t_eval_s",
        "rms_position_error_m": rms(win[_POS2], steps),
        "max_position_error_m": float(win[_POS_MAX]) if steps else None,
        "rms_tangential_position_error_m": rms(win[_TP2], steps),
        "rms_force_error_N": rms(win[_F2], steps),
        "max_force_error_N": float(win[_F_MAX]) if steps else None,
        "mean_force_error_N": mean(win[_F1], steps),
        "force_error_peak_to_peak_N": float(win[_F_HI] - win[_F_LO]) if win[_F_N] else None,
        "rms_force_estimate_error_N": rms(win[_FH2], win[_FH_N]),
        "mean_force_estimate_error_N": mean(win[_FH1], win[_FH_N]),
        "max_force_estimate_error_N": float(win[_FH_MAX]) if win[_FH_N] else None,
        "rms_velocity_error_rad_s": rms(win[_V2], steps),
        "max_velocity_error_rad_s": float(win[_V_MAX]) if steps else None,
        "rms_velocity_error_per_joint_rad_s": [rms(win[_BLOCK + j], steps) for j in range(n)],
        "rms_normal_estimate_error_deg": rms(win[_NH2], win[_NH_N]),
        "rms_observer_force_error_N": rms(win[_FO2], win[_FO_N]),
        "mean_observer_force_error_N": mean(win[_FO1], win[_FO_N]),
        "max_observer_force_error_N": float(win[_FO_MAX]) if win[_FO_N] else None,
        "rms_observer_normal_error_deg": rms(win[_NO2], win[_NO_N]),
        "rms_position_measurement_error_rad": rms(win[_QM2], steps),
        "rms_force_measurement_error_N": rms(win[_FM2], win[_FM_N]),
        "rms_torque_actuation_error_Nm": rms(win[_TA2], steps),
        "contact_lost_s": float(tail[_OUT] * control_dt_s),
        "max_penetration_m": float(max(tail[_PEN], 0.0)),
        "metrics_steps": int(steps),
        **force_dynamics.figures(tail[_TAIL:], control_dt_s),
    }
    if not contact_task:
        m.update(dict.fromkeys(CONTACT_METRICS))
    return m
