"""A whole task's phases in the loop (``mjforce.world.task.ContactTask``): contact detected,
the force control switched on and off, and the transition's figures (compiled; run by the
sources stage on both paths).

Phase 0, approach: the plan's position reference alone; the desired force is 0 and the
normal the controller gets is the plan's (no estimator has seen a surface yet). Contact is
detected when the force the controller uses (measured or estimated: ``force_source``)
exceeds ``task.contact_threshold_N``; then phase 1, in contact: until the slide begins the
reference is held where it begins (on the plan's surface: the approach's path below it is
for a surface that is not found there), the desired force ramps from the force at detection
to the plan's over ``task.force_ramp_s`` (a step would be an impact of its own; a ramp from
the threshold instead lets the UR5 bounce off after its impact's spike), the normal is the
scheme's, and every step the joint reference is moved along the plan's normal n_p to the
tip's depth, qd <- qd + J^+ n_p delta with delta = n_p . (x(q) - x_d) and J^+ = J^T (J J^T)^-1
of the tip's Jacobian at the measured q (to first order the joint motion that moves the tip
along n_p alone), so that across the surface only the force is controlled (the plan does not
know where the surface is; its depth error would otherwise be a force error through Kp). A
robot with joints to spare (n > d: the UR5, the Panda) keeps, through the contact, the spare
joints' part of the reference where the approach had it at the detection: with c the approach's
reference minus the held one at that step, the move is qd <- qd + J^+ (n_p delta - J c) + c,
whose tip motion is J^+ n_p delta's and whose null-space part is (I - J^+ J) c. Without c the
held reference's spare joints jump to the slide's at the detection (the approach holds the
tool's orientation, J^+ n_p delta moves by least norm): on the UR5 4 mrad at a wrist joint, a
12 N m step through Kp at first touch on top of the impact (37 N against 21 N, with the true
velocity). c stays one joint vector; its null-space part is taken at the current posture, so
through the slide the tool keeps a fixed small rotation from the plan's orientation (3 mrad on
the UR5) besides what J^+ n_p delta turns it by as the depth changes. Moving by the plan's own
inverse kinematics along n_p at every depth instead (u delta, u the orientation-holding joint
direction, J u = n_p) was tried and dropped: the loop's stiffness is then Kp (I - u n_p^T J);
with J^+ it is Kp (I - J^+ n_p n_p^T J), both oblique projections unless n_p is an eigenvector of
J J^T, u's the more (||P - P^T|| / ||P|| 0.94-0.95 along the UR5's slide against 0.25-0.38),
and the slide's force error grew from 0.03-0.05 N RMS to 0.3-0.7 N between 3 and 8 s
(measured; whether the asymmetry is the cause was not shown). At
the plan's retract time, phase 2: the desired force 0, the plan's normal, the last move delta
kept, so the tool leaves from where it is.

The figures, all from the truth (MuJoCo's contact and force, the true normal) at every
control step: first touch (MuJoCo's contact found), the peak force from then until the slide
begins, the settling time (from first touch to the last time before the slide that the force
was outside +-10 % of the plan's force), the contact losses (contact found, then lost, from
first touch until the retract), and the RMS angle between the normal the controller used and
the true one over the slide.

params: [on, threshold N, ramp s, t_slide s, t_retract s, first phase, the plan's joints (n) and
tip (d) where the slide begins]; state: [phase, t_detect, f_detect, delta m, t_touch, peak N,
t_last_out, losses, was in contact, sum of squared normal errors deg^2, their count, the peak
force over every physics step N, then c (n, rad)].

An impact on a stiff contact is over within a few physics steps (the rigid contact's time
constant is 0.2 ms), so the peak is taken at every physics step too (``impact``, called
before each, from MuJoCo's contact sensor), not only at the control instants.
"""

from __future__ import annotations

import math

import numpy as np

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit, matrix, part
from mjforce.compiled.linalg import pinv_times
from mjforce.world.surface import distance_normal, unit_normal

(PHASE, T_DETECT, F_DETECT, DELTA, T_TOUCH, PEAK, T_LAST_OUT, LOSSES, WAS_IN, NERR2, NCOUNT,
 PEAK_PHYSICS) = range(12)  # fmt: skip
N_STATE = 12  #: then c, the spare joints' offset (n)
#: the settling band, a share of the plan's force
SETTLE_BAND = 0.1
#: Newton steps carrying the planned point onto the true surface along the plan's normal
TARGET_ITERATIONS = 6


def params(threshold_N: float, ramp_s: float, t_slide: float, t_retract: float, qd_slide: np.ndarray,
           xd_slide: np.ndarray) -> np.ndarray:  # fmt: skip
    """The parameters; ``qd_slide``, ``xd_slide``: the plan's joints (rad) and tip (m) where the
    slide begins (held from contact until then)."""
    head = [1.0, threshold_N, ramp_s, t_slide, t_retract, 1.0 if t_slide == 0.0 else 0.0]
    return np.concatenate([head, qd_slide, xd_slide])


def state(p: np.ndarray | tuple[float, ...], n: int) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    st = np.zeros(N_STATE + n)
    st[PHASE] = p[5] if p.size else 0.0
    st[T_DETECT], st[T_TOUCH], st[T_LAST_OUT] = (-math.inf if p.size and p[5] == 1.0 else math.nan), math.nan, math.nan
    return st


@jit
def _target(bus: np.ndarray, L: np.ndarray, truth: np.ndarray, n_p: np.ndarray) -> None:
    """X_TARGET: x_d + s n_p on the true surface (Newton on s)."""
    d = L[S.DIM]
    xd, out = part(bus, L, S.XD, d), part(bus, L, S.X_TARGET, d)
    nt = np.zeros(d)
    s = 0.0
    for _ in range(TARGET_ITERATIONS):
        for a in range(d):
            out[a] = xd[a] + s * n_p[a]
        dist = distance_normal(truth, out, nt)
        cosine = 0.0
        for a in range(d):
            cosine += nt[a] * n_p[a]
        if not (math.isfinite(dist) and cosine > 1e-6):
            break
        s -= dist / cosine
    for a in range(d):
        out[a] = xd[a] + s * n_p[a]


@jit
def step(bus: np.ndarray, L: np.ndarray, p: np.ndarray, st: np.ndarray, plan: np.ndarray, truth: np.ndarray,
         f_plan: float) -> None:  # fmt: skip
    """The phase of this step, and what it changes of the references and the normal used (the
    module docstring), then the transition's figures. ``f_plan``: the plan's force now, N."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    t = bus[L[S.T]]
    threshold, ramp, t_slide, t_retract = p[1], p[2], p[3], p[4]
    f_used = bus[L[S.F_USED]]
    detected = st[PHASE] == 0.0 and f_used > threshold
    if detected:
        st[PHASE], st[T_DETECT], st[F_DETECT] = 1.0, t, f_used
    if st[PHASE] == 1.0 and t >= t_retract:
        st[PHASE] = 2.0
    phase = st[PHASE]
    bus[L[S.PHASE]] = phase
    xd = part(bus, L, S.XD, d)
    offset = st[N_STATE : N_STATE + n]  # c
    spare = n > d
    at = L[S.QD]
    if phase == 1.0 and t < t_slide:  # in contact before the slide: held where it begins
        if detected and spare:  # the approach's reference minus the one held from now (else c = 0)
            for j in range(n):
                offset[j] = bus[at + j] - p[6 + j]
        for j in range(n):
            bus[at + j] = p[6 + j]
            bus[L[S.QD_DOT] + j] = 0.0
            bus[L[S.QD_DDOT] + j] = 0.0
        for k in range(d):
            xd[k] = p[6 + n + k]
    n_p = np.zeros(d)
    unit_normal(plan, xd, n_p)
    if phase == 1.0:  # the tip's depth along the plan's normal
        tip = part(bus, L, S.TIP, d)
        delta = 0.0
        for k in range(d):
            delta += n_p[k] * (tip[k] - xd[k])
        st[DELTA] = delta
    if phase >= 1.0:  # qd <- qd + J^+ (n_p delta - J c) + c (delta kept in the retract)
        J = matrix(part(bus, L, S.J, d * n), d, n)
        r = n_p * st[DELTA]
        if spare:
            for k in range(d):
                for j in range(n):
                    r[k] -= J[k, j] * offset[j]
        move = pinv_times(J, r, np.empty(n), np.empty(d * d + d + d * (d + 1)))
        if spare:
            for j in range(n):
                move[j] += offset[j]
        qd = part(bus, L, S.QD, n)
        for j in range(n):
            if math.isfinite(move[j]):
                qd[j] += move[j]
    if phase == 1.0:
        u = min(1.0, (t - st[T_DETECT]) / ramp) if ramp > 0.0 else 1.0
        bus[L[S.F_D]] = st[F_DETECT] + (f_plan - st[F_DETECT]) * u if u < 1.0 else f_plan
    else:
        bus[L[S.F_D]] = 0.0
        part(bus, L, S.NORMAL_USED, d)[:] = n_p
    _target(bus, L, truth, n_p)
    # the figures, from the truth
    inside = bus[L[S.IN_CONTACT]] > 0.0
    f = bus[L[S.F]]
    if inside and not math.isfinite(st[T_TOUCH]):
        st[T_TOUCH] = t
    touched = math.isfinite(st[T_TOUCH])
    if touched and t < t_slide:
        st[PEAK] = max(st[PEAK], f)
        if abs(f - f_plan) > SETTLE_BAND * abs(f_plan):
            st[T_LAST_OUT] = t
    if touched and t < t_retract and st[WAS_IN] != 0.0 and not inside:
        st[LOSSES] += 1.0
    st[WAS_IN] = 1.0 if inside else 0.0
    if t_slide <= t < t_retract:
        nt, nu = part(bus, L, S.NORMAL, d), part(bus, L, S.NORMAL_USED, d)
        cosine = 0.0
        for k in range(d):
            cosine += nt[k] * nu[k]
        if math.isfinite(cosine):
            deg = math.degrees(math.acos(min(1.0, max(-1.0, cosine))))
            st[NERR2] += deg * deg
            st[NCOUNT] += 1.0


@jit
def impact(p: np.ndarray, st: np.ndarray, t: float, force: float) -> None:
    """Before a physics step: the contact force of the last one (MuJoCo's sensor) into the peak
    until the slide begins (t: the control step's time, s)."""
    if p.size and p[0] != 0.0 and t < p[3] and math.isfinite(force):
        st[PEAK_PHYSICS] = max(st[PEAK_PHYSICS], force)


def figures(p: np.ndarray, st: np.ndarray, dt: float) -> dict[str, float | int | None]:
    """metrics.json's figures of a whole task (None: not a whole task, or not reached)."""
    keys = ("contact_made_s", "impact_peak_force_N", "settle_time_s", "contact_losses", "rms_normal_used_error_deg")
    if not p.size or p[0] == 0.0:
        return dict.fromkeys(keys)
    touch = float(st[T_TOUCH]) if math.isfinite(st[T_TOUCH]) else None
    start_in_contact = p[5] == 1.0
    settle = None
    if touch is not None and not start_in_contact:
        settle = 0.0 if not math.isfinite(st[T_LAST_OUT]) else float(st[T_LAST_OUT] + dt - touch)
    return {
        "contact_made_s": touch,
        "impact_peak_force_N": float(max(st[PEAK], st[PEAK_PHYSICS]))
        if touch is not None and not start_in_contact
        else None,
        "settle_time_s": settle,
        "contact_losses": int(st[LOSSES]),
        "rms_normal_used_error_deg": math.sqrt(st[NERR2] / st[NCOUNT]) if st[NCOUNT] > 0 else None,
    }
