"""The signals of one control step, side by side in one float64 vector (the loop's "bus").

Every stage of a control step reads its inputs from this vector and writes its
outputs into it: the sensors write the truth and the measurements, the task
its references, the estimator its estimates, the controller the torque. The
recorded signals come first, so a recorded row is one slice, ``bus[:recorded]``;
the model terms and the last torque follow. Compiled kernels address a signal
by its index in ``Layout.offsets`` (the constants below), so the same kernel
serves any number of joints n and task dimension d.

| signal | series name | size | unit |
|---|---|---|---|
| T | t_s | 1 | s |
| Q, QDOT | q_rad, qdot_rad_s | n | rad, rad/s (MuJoCo's truth) |
| X, JOINTS | x_m, joints_m | d, 3 n | m (tip site; joint anchors, to draw the arm) |
| F, PENETRATION, IN_CONTACT | force_N, penetration_m, in_contact | 1 | N, m, 0/1 |
| NORMAL | normal | d | true unit outward normal at the tip |
| Q_MEAS, F_MEAS | q_meas_rad, force_meas_N | n, 1 | what the estimator sees (NaN force: no sensor) |
| QD, QD_DOT, QD_DDOT, XD, F_D | qd_rad, ... force_d_N | n, n, n, d, 1 | the task's references |
| QDOT_HAT, F_HAT, NORMAL_HAT | qdot_hat_rad_s, force_hat_N, normal_hat | n, 1, d | estimates (NaN: not estimated) |
| F_HAT_VEC | force_hat_vec_N | d | N, the estimated force on the tip as a vector (F_HAT its norm, eq. 19) |
| F_OBS, NORMAL_OBS, F_OBS_VEC | force_obs_N, normal_obs, force_obs_vec_N | 1, d, d | the observer's (NaN: none) |
| F_USED, NORMAL_USED | force_used_N, normal_used | 1, d | what the controller was given |
| TAU | tau_Nm | n | N m, the torque the controller commands for the next period |
| TAU_APPLIED | tau_applied_Nm | n | N m, what MuJoCo got at the period's first physics step |
| X_TARGET | x_target_m | d | m, the plan's point carried onto the true surface along its normal (XD if on it) |
| PHASE | task_phase | 1 | a whole task's phase: 0 approach, 1 in contact, 2 retract (NaN: none) |
| TAU_PREV | - | n | the torque commanded for the last period |
| H, J, TIP, G | - | n n, d n, d, n | model terms at Q_MEAS (Pinocchio; row-major) |
| Q_MODEL, V_MODEL, BIAS | - | n | (q, v) an estimator asks C(q, v) v + g(q) at; the loop's answer (next step) |
| QDOT_GIVEN, QDOT_OBS | - | n | the velocity given to the estimator (NaN: none); the observer's own (unused) |
| F_MEAS_VEC | - | d | N, the measured force on the tip as a vector (NaN: no sensor, or no contact frame) |
| KIN | - | 12 n | Pinocchio's placements of the joints at Q_MEAS (``mjforce.world.tip_terms``) |
| TIP_TERMS | - | d n + d + n + n n + 12 n | a task-space law's J, tip, g and H from KIN, and their work |

The observer (an optional second estimator, given the estimator's velocity) runs the same
kernels with the offsets ``observer_offsets`` makes: what a kernel reads as QDOT_GIVEN is the
estimator's QDOT_HAT, and what it writes as QDOT_HAT, F_HAT, NORMAL_HAT lands in QDOT_OBS,
F_OBS, NORMAL_OBS (and F_HAT_VEC in F_OBS_VEC).
"""

from __future__ import annotations

import numpy as np

# signal indices into Layout.offsets (where each lies in the step vector is SIGNALS' order: the
# recorded ones first)
(T, Q, QDOT, X, JOINTS, F, PENETRATION, IN_CONTACT, NORMAL, Q_MEAS, F_MEAS, QD, QD_DOT, QD_DDOT, XD, F_D,
 QDOT_HAT, F_HAT, NORMAL_HAT, F_OBS, NORMAL_OBS, F_USED, NORMAL_USED, TAU, TAU_APPLIED,
 TAU_PREV, H, J, TIP, G, Q_MODEL, V_MODEL, BIAS, QDOT_GIVEN, QDOT_OBS, F_HAT_VEC, F_OBS_VEC, X_TARGET, PHASE,
 F_MEAS_VEC, KIN, TIP_TERMS) = range(42)  # fmt: skip
N_SIGNALS = 42
#: Layout.offsets[N_JOINTS] is n, [DIM] is d, [RECORDED] the length of a recorded row
N_JOINTS, DIM, RECORDED = N_SIGNALS, N_SIGNALS + 1, N_SIGNALS + 2

#: (signal, series name or "" if not recorded, size as a function of (n, d))
SIGNALS: tuple[tuple[int, str, object], ...] = (
    (T, "t_s", lambda n, d: 1),
    (Q, "q_rad", lambda n, d: n),
    (QDOT, "qdot_rad_s", lambda n, d: n),
    (X, "x_m", lambda n, d: d),
    (JOINTS, "joints_m", lambda n, d: 3 * n),
    (F, "force_N", lambda n, d: 1),
    (PENETRATION, "penetration_m", lambda n, d: 1),
    (IN_CONTACT, "in_contact", lambda n, d: 1),
    (NORMAL, "normal", lambda n, d: d),
    (Q_MEAS, "q_meas_rad", lambda n, d: n),
    (F_MEAS, "force_meas_N", lambda n, d: 1),
    (QD, "qd_rad", lambda n, d: n),
    (QD_DOT, "qd_dot_rad_s", lambda n, d: n),
    (QD_DDOT, "qd_ddot_rad_s2", lambda n, d: n),
    (XD, "xd_m", lambda n, d: d),
    (F_D, "force_d_N", lambda n, d: 1),
    (QDOT_HAT, "qdot_hat_rad_s", lambda n, d: n),
    (F_HAT, "force_hat_N", lambda n, d: 1),
    (NORMAL_HAT, "normal_hat", lambda n, d: d),
    (F_HAT_VEC, "force_hat_vec_N", lambda n, d: d),
    (F_OBS, "force_obs_N", lambda n, d: 1),
    (NORMAL_OBS, "normal_obs", lambda n, d: d),
    (F_OBS_VEC, "force_obs_vec_N", lambda n, d: d),
    (F_USED, "force_used_N", lambda n, d: 1),
    (NORMAL_USED, "normal_used", lambda n, d: d),
    (TAU, "tau_Nm", lambda n, d: n),
    (TAU_APPLIED, "tau_applied_Nm", lambda n, d: n),
    (X_TARGET, "x_target_m", lambda n, d: d),
    (PHASE, "task_phase", lambda n, d: 1),
    (TAU_PREV, "", lambda n, d: n),
    (H, "", lambda n, d: n * n),
    (J, "", lambda n, d: d * n),
    (TIP, "", lambda n, d: d),
    (G, "", lambda n, d: n),
    (Q_MODEL, "", lambda n, d: n),
    (V_MODEL, "", lambda n, d: n),
    (BIAS, "", lambda n, d: n),
    (QDOT_GIVEN, "", lambda n, d: n),
    (QDOT_OBS, "", lambda n, d: n),
    (F_MEAS_VEC, "", lambda n, d: d),
    (KIN, "", lambda n, d: 12 * n),
    (TIP_TERMS, "", lambda n, d: d * n + d + n + n * n + 12 * n),
)

#: series whose rows have a shape other than (size,) or ()
_SHAPES = {JOINTS: lambda n, d: (n, 3)}
_SCALARS = {T, F, PENETRATION, IN_CONTACT, F_MEAS, F_D, F_HAT, F_OBS, F_USED, PHASE}


def observer_offsets(offsets: np.ndarray) -> np.ndarray:
    """The offsets the observer's kernel runs with: it reads the estimator's velocity as the one
    it is given and writes its estimates into the observer's signals."""
    out = offsets.copy()
    out[QDOT_GIVEN] = offsets[QDOT_HAT]
    out[QDOT_HAT], out[F_HAT], out[NORMAL_HAT] = offsets[QDOT_OBS], offsets[F_OBS], offsets[NORMAL_OBS]
    out[F_HAT_VEC] = offsets[F_OBS_VEC]
    return out


class Layout:
    """Where each signal lives in the step vector, for n joints and a d-dimensional task space."""

    def __init__(self, n: int, d: int) -> None:
        self.n, self.d = n, d
        self.offsets = np.zeros(N_SIGNALS + 3, dtype=np.int64)
        self.sizes: dict[int, int] = {}
        pos = 0
        for sig, series, size in SIGNALS:
            self.offsets[sig] = pos
            self.sizes[sig] = size(n, d)
            pos += self.sizes[sig]
            if series:
                self.recorded = pos
        self.size = pos
        self.offsets[N_JOINTS], self.offsets[DIM], self.offsets[RECORDED] = n, d, self.recorded

    def new(self) -> np.ndarray:
        """A step vector, every signal NaN (not there yet)."""
        return np.full(self.size, np.nan)

    def view(self, v: np.ndarray, sig: int) -> np.ndarray:
        """The signal's part of a step vector (or of the recorded rows, along the last axis)."""
        a = int(self.offsets[sig])
        return v[..., a : a + self.sizes[sig]]

    def row_shape(self, sig: int) -> tuple[int, ...]:
        if sig in _SHAPES:
            return _SHAPES[sig](self.n, self.d)
        return () if sig in _SCALARS else (self.sizes[sig],)

    def series(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The recorded rows (rows x recorded) as named series, views with their units' shapes."""
        out: dict[str, np.ndarray] = {}
        for sig, name, _ in SIGNALS:
            if not name:
                continue
            v = self.view(rows, sig).reshape(len(rows), *self.row_shape(sig))
            out[name] = v > 0.5 if sig == IN_CONTACT else v
        return out

    def series_spec(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """Every recorded series: (shape of one row, dtype)."""
        return {name: (self.row_shape(sig), bool if sig == IN_CONTACT else float) for sig, name, _ in SIGNALS if name}
