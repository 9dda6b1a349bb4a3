"""Normal estimators for a surface the plan does not know: ``controller.normal_source`` =
"force", "motion" or "fused", run by the loop's sources stage on both paths (compiled).

Each keeps an estimate n^ (a unit task-space vector), starting at the plan's normal at the
task's start (not the truth), and updates it only in contact (the whole task's phase 1, or
always for a task that starts in contact). With v^ = J(q) qdot^ the tip's velocity as the
scheme's own estimator gives it, and its direction trusted where the tip moves faster than
``speed_m_s`` and at about the plan's speed (within half of it: not in an impact's transient,
nor while the plan stands still, nor in the slips of a stick-slip, at several times the plan's
speed where it starts slowly) and within 30 degrees of the estimate's tangent plane
(``ALONG``). So the motion counts only once the plan moves faster than 2/3 of ``speed_m_s``
(the tip above ``speed_m_s``, within half the plan's speed). (The speed's band was half the
plan's plus ``speed_m_s``; at the UR5's slow start on
a hollow, where the joints' Coulomb friction makes the tip stick and slip at 3-8 mm/s against
the plan's 1-5, the slips passed, their velocity tilted 10-20 degrees by the compliant
contact's pressing in and lifting out, and the normal turned by 14 degrees.)

- force: the measured force vector f with its part along the motion removed,
  m = f - (f . v^/|v^|) v^/|v^|: on an isotropic Coulomb surface the friction lies along
  the motion, so what is left is the normal force (Nasiri and Wang 2024 compensate the
  friction so, with the commanded velocity; the estimated one is tangent to the *true*
  surface, which the commanded one on a nominal plan is not). Where the tip does not move so,
  the friction may point anywhere within its cone: m is used then only until the tip first
  slides (at first contact there is nothing better), and n^ held after. n^ follows m/|m|
  through a first-order low-pass of ``bandwidth_hz``, so it lags a normal turning at the rate
  kappa v (curvature times speed) by kappa v / (2 pi bandwidth) rad.
- motion: the tip's velocity is tangent to the surface: n^ made normal to v^ (its part
  along v^ removed), through the same low-pass. In 3-D one direction of motion leaves the
  normal's tilt across the path unseen: it stays where it was (the plan's).
- fused: both: each step n^ is pulled towards the force's m, then towards itself made
  normal to v^, each through the same low-pass: two measurements of one normal, so along the
  path (which the motion sees) it follows at twice the bandwidth, and across it (which only
  the force sees, in 3-D) at the force's. (A filter that turns n^ as the direction of motion
  turns, without lag, was tried first: on a compliant contact the tip's own oscillation turns
  its velocity, and so the normal, in a loop that does not settle.)

params: [mode (FORCE, MOTION, FUSED), alpha = 1 - exp(-2 pi bandwidth dt), speed_m_s, force
floor N]; state: [n^ (d), 1 once the tip has slid].
"""

from __future__ import annotations

import math

import numpy as np

from mjforce.compiled import signals as S
from mjforce.compiled.kernel import jit, matrix, part

#: the estimators' names (``normal_source``; their modes are their places in NORMAL_SOURCES)
SOURCES = ("force", "motion", "fused")
FORCE, MOTION, FUSED = 4.0, 5.0, 6.0
#: below this measured force (N) its direction is not trusted
FORCE_FLOOR_N = 0.5
#: the tip's motion is taken to be along the surface if its direction is within 30 degrees of
#: the estimate's tangent plane (|cos| to the normal below sin 30): an impact, a bounce or a
#: press moves the tip along the normal, which says nothing of the surface's tilt
ALONG = 0.5


def params(mode: float, bandwidth_hz: float, speed_m_s: float, dt: float) -> np.ndarray:
    return np.array([mode, 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz * dt), speed_m_s, FORCE_FLOOR_N])


@jit
def _unit(v: np.ndarray) -> bool:
    """v normalised in place; False (v unchanged) if it has no direction."""
    norm2 = 0.0
    for a in range(v.shape[0]):
        norm2 += v[a] * v[a]
    if not norm2 > 1e-30 or not math.isfinite(norm2):
        return False
    inv = 1.0 / math.sqrt(norm2)
    for a in range(v.shape[0]):
        v[a] *= inv
    return True


@jit
def _normal_to(v: np.ndarray, u: np.ndarray) -> None:
    """v minus its part along the unit vector u, in place."""
    along = 0.0
    for a in range(v.shape[0]):
        along += v[a] * u[a]
    for a in range(v.shape[0]):
        v[a] -= along * u[a]


@jit
def estimate(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray, update: bool,
             out: np.ndarray) -> None:  # fmt: skip
    """One step of the estimator (module docstring) into ``out``; ``update`` False holds n^."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    mode, alpha, v_min, f_min = params[0], params[1], params[2], params[3]
    est = state[:d]
    if update:
        J, qhat, qd_dot = matrix(part(bus, L, S.J, d * n), d, n), part(bus, L, S.QDOT_HAT, n), part(bus, L, S.QD_DOT, n)
        v = np.zeros(d)
        speed2, plan2 = 0.0, 0.0
        for a in range(d):
            acc, planned = 0.0, 0.0
            for j in range(n):
                acc += J[a, j] * qhat[j]
                planned += J[a, j] * qd_dot[j]
            v[a] = acc
            speed2 += acc * acc
            plan2 += planned * planned
        # the motion's direction is trusted where the tip moves as the plan says, not in an
        # impact's transient or where the plan stands still
        speed, plan = math.sqrt(speed2), math.sqrt(plan2)
        moving = math.isfinite(speed2) and speed > v_min and abs(speed - plan) < 0.5 * plan
        if moving:  # along the surface, as far as the estimate can tell (not pressing in or bouncing off)
            _unit(v)
            across = 0.0
            for a in range(d):
                across += v[a] * est[a]
            moving = abs(across) < ALONG
        m = np.zeros(d)
        have = False
        if mode == FORCE or mode == FUSED:
            f = part(bus, L, S.F_MEAS_VEC, d)
            f2 = 0.0
            for a in range(d):
                m[a] = f[a]
                f2 += f[a] * f[a]
            # at rest friction can take any direction within its cone: the force's direction is
            # the best there is until the tip first slides, and is not used once it has (held)
            if moving:
                state[d] = 1.0
            if math.isfinite(f2) and f2 > f_min * f_min and (moving or state[d] == 0.0):
                if moving:
                    _normal_to(m, v)  # the friction, along the motion, out
                have = _unit(m)
        else:  # motion: the estimate made normal to the motion
            for a in range(d):
                m[a] = est[a]
            if moving:
                _normal_to(m, v)
                have = _unit(m)
        if have:
            for a in range(d):
                est[a] += alpha * (m[a] - est[a])
            _unit(est)
        if mode == FUSED and moving:  # the second measurement: the estimate made normal to the motion
            for a in range(d):
                m[a] = est[a]
            _normal_to(m, v)
            if _unit(m):
                for a in range(d):
                    est[a] += alpha * (m[a] - est[a])
                _unit(est)
    for a in range(d):
        out[a] = est[a]
