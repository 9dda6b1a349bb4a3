"""The figures of merit of one run, computed from its time series (metrics.json).

Over the evaluation window [t_eval, t_end] (t_eval = 1 s by default), SI
units in the names. Position error is the tip's Cartesian distance from its
reference; force error is the true (MuJoCo) contact force minus lambda_d;
estimate errors compare each estimate with the ground truth recorded at
the same instant.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjforce.simulation import CONTACT_GRACE_S  # contact_lost_s counts the time out of contact after it


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _max_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def compute(
    series: dict[str, np.ndarray], t_eval_s: float, control_dt_s: float, contact_task: bool = True
) -> dict[str, Any]:
    """The metrics; force and contact ones are None for a free-motion task (no contact asked).

    ``control_dt_s`` is the time one recorded row stands for (the control period times
    ``simulation.record_every``).
    """
    t = series["t_s"]
    w = t >= t_eval_s
    if not np.any(w):  # a run that stopped before the window: use what there is
        w = np.ones_like(t, dtype=bool)
    pos = np.linalg.norm(series["x_m"] - series["xd_m"], axis=1)
    force = series["force_N"] - series["force_d_N"]
    vel = np.linalg.norm(series["qdot_hat_rad_s"] - series["qdot_rad_s"], axis=1)
    vel_joint = series["qdot_hat_rad_s"] - series["qdot_rad_s"]
    f_hat = series["force_hat_N"] - series["force_N"]
    cos = np.clip(np.sum(series["normal_hat"] * series["normal"], axis=1), -1.0, 1.0)
    normal_deg = np.degrees(np.arccos(cos))
    out_of_contact = (~series["in_contact"]) & (t >= CONTACT_GRACE_S)
    m = {
        "t_eval_s": t_eval_s,
        "rms_position_error_m": _rms(pos[w]),
        "max_position_error_m": _max_abs(pos[w]),
        "rms_force_error_N": _rms(force[w]),
        "max_force_error_N": _max_abs(force[w]),
        "rms_force_estimate_error_N": _rms(f_hat[w]),
        "max_force_estimate_error_N": _max_abs(f_hat[w]),
        "rms_velocity_error_rad_s": _rms(vel[w]),
        "max_velocity_error_rad_s": _max_abs(vel[w]),
        "rms_velocity_error_per_joint_rad_s": [_rms(vel_joint[w, j]) for j in range(vel_joint.shape[1])],
        "rms_normal_estimate_error_deg": _rms(normal_deg[w]),
        "contact_lost_s": float(np.count_nonzero(out_of_contact) * control_dt_s),
        "max_penetration_m": _max_abs(np.maximum(series["penetration_m"], 0.0)),
    }
    if not contact_task:
        for key in ("rms_force_error_N", "max_force_error_N", "contact_lost_s"):
            m[key] = None
    return m
