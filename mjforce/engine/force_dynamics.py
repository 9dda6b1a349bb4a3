"""The force loop's dynamics, measured from every control step: a force step's rise time,
overshoot and settling time, and a chirp's frequency response and bandwidth (metrics.json).

Both compare the true contact force (MuJoCo's) with the profile that asked for it
(``mjforce.world.task.ForceProfile``), over the profile's own window, at every control step
(compiled: ``accumulate``, from the metrics' accumulation; recorded or not).

- **Step** (``force.profile = "step"``: f_0, then f_1 = f_0 + step_N from step_at_s): over
  STEP_WINDOW_S from the step, the rise time from the first time the force passes
  f_0 + 10 % of the step to the first time it passes f_0 + 90 % (``force_rise_time_s``; each
  time interpolated linearly between the control steps around it, so a force that jumps
  within one control period rises in 0.8 of it: the figure's resolution), the
  overshoot beyond f_1 as a share of the step (``force_overshoot_pct``, >= 0), and the settling
  time, from the step to the last time the force was outside f_1 +- SETTLE_BAND of the step
  (``force_settle_time_s``; None unless it then held the band for the window's last
  SETTLE_HOLD_S: a ripple that is inside the band just at the window's end has not settled).
- **Chirp** (``force.profile = "chirp"``): the Fourier sums U_k = sum u_j e^(-i w_k t_j) and
  Y_k of the desired and the true force's parts about the base, u = lambda_d - f_0 and
  y = f - f_0, at N_FREQUENCIES frequencies f_k spaced logarithmically across the sweep, each
  over a Hann window centred where the sweep is at f_k, t_k, of half-width the longer of
  WINDOW_PERIODS periods of f_k and one spacing of the sweep (a disturbance at f_k, say the
  path's or a differentiator's ripple, counts only while the sweep is near f_k, not over the
  whole sweep as in one DFT of it; the low frequencies, which the exponential sweep passes in
  a few periods, take the whole sweep); the frequency response is H(f_k) = Y_k / U_k (``force_response``: f Hz, |H|,
  phase deg), and ``force_bandwidth_Hz`` is where |H| first falls below -3 dB (1/sqrt 2),
  interpolated in log f (None if it never does within the sweep: the bandwidth is above it).

One block holds the parameters, then the state (``block``; the metrics' accumulator ends with
it): [kind (0 none, 1 step, 2 chirp), t_0 s, t_1 s (the window, run time), f_0 N, size N (the
step's size, the chirp's amplitude), K, then the K frequencies Hz]; then for a step [t_10, t_90,
the peak as a share of the step, t_last_out, steps seen, the last step's share and time], for a chirp
[U re (K), U im, Y re, Y im].
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from mjforce.compiled.kernel import jit
from mjforce.world.task import CHIRP_TAPER

NONE, STEP, CHIRP = 0.0, 1.0, 2.0
#: how long after the step its figures are taken, s
STEP_WINDOW_S = 0.5
#: the settling band, a share of the step's size (the common 5 % settling time)
SETTLE_BAND = 0.05
#: the band held at least this long at the window's end, s, for the step to have settled
SETTLE_HOLD_S = 0.1
#: the chirp's frequencies where its response is taken
N_FREQUENCIES = 40
#: a frequency's window holds at least this many of its periods each side of t_k
WINDOW_PERIODS = 3.0
_HEAD = 6
(_T10, _T90, _PEAK, _T_OUT, _SEEN, _PREV, _T_PREV) = range(7)
#: -3 dB
HALF_POWER = 1.0 / math.sqrt(2.0)


def params(profile: Any, t_offset_s: float) -> np.ndarray:
    """The parameters for a task's force profile (``ForceProfile``; its time is run time minus
    ``t_offset_s``, a whole task's slide start); kind NONE for the other profiles."""
    kind = getattr(profile, "kind", "")
    if kind == "step":
        t0 = profile.step_at_s + t_offset_s
        return np.array([STEP, t0, t0 + STEP_WINDOW_S, profile.value_N, profile.step_N, 0.0])
    if kind == "chirp":
        # the frequencies the untapered part of the sweep passes (its window: the whole sweep)
        T, edge = profile.chirp_duration_s, CHIRP_TAPER
        t0 = profile.chirp_start_s + t_offset_s
        ratio = profile.chirp_f1_Hz / profile.chirp_f0_Hz
        f = np.geomspace(profile.chirp_f0_Hz * ratio**edge, profile.chirp_f0_Hz * ratio ** (1.0 - edge), N_FREQUENCIES)
        head = [CHIRP, t0, t0 + T, profile.value_N, profile.chirp_amplitude_N, N_FREQUENCIES]
        return np.concatenate([head, f])
    return np.array([NONE, 0.0, 0.0, 0.0, 0.0, 0.0])


def block(p: np.ndarray) -> np.ndarray:
    """The parameters and the fresh state, one block."""
    if p[0] == STEP:
        st = np.array([np.nan, np.nan, -np.inf, np.nan, 0.0, 0.0, 0.0])
    else:
        st = np.zeros(4 * int(p[5]))
    return np.concatenate([p, st])


def split(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the parameters, the state) of a block."""
    m = _HEAD + int(b[5])
    return b[:m], b[m:]


@jit
def accumulate(b: np.ndarray, t: float, f: float, f_d: float) -> None:
    """One control step into the block b: t s, the true force f N, the desired f_d N."""
    m = _HEAD + int(b[5])
    p, st = b[:m], b[m:]
    kind = p[0]
    if kind == NONE or not (p[1] <= t <= p[2]) or not math.isfinite(f):
        return
    f0, size = p[3], p[4]
    if kind == STEP:
        rise = (f - f0) / size if size != 0.0 else math.nan
        prev = st[_PREV]
        for level, slot in ((0.1, _T10), (0.9, _T90)):
            if not math.isfinite(st[slot]) and rise >= level:
                # where the line from the last step's share to this one's crosses the level
                first = st[_SEEN] == 0.0 or rise == prev
                st[slot] = t if first else t - (t - st[_T_PREV]) * (rise - level) / (rise - prev)
        st[_SEEN] += 1.0
        st[_PREV], st[_T_PREV] = rise, t
        st[_PEAK] = max(st[_PEAK], rise)
        if abs(rise - 1.0) > SETTLE_BAND:
            st[_T_OUT] = t
        return
    K = int(p[5])
    u, y = f_d - f0, f - f0
    # the sweep is at f_k at t_k = t_0 + T (edge + k spacing), the untapered part's share (1 - 2 edge)
    T = p[2] - p[1]
    spacing = (1.0 - 2.0 * CHIRP_TAPER) / (K - 1)
    for k in range(K):
        f_k = p[_HEAD + k]
        half = max(WINDOW_PERIODS / f_k, spacing * T)
        x = (t - p[1] - T * (CHIRP_TAPER + k * spacing)) / half
        if abs(x) >= 1.0:
            continue
        hann = math.cos(0.5 * math.pi * x) ** 2
        w = 2.0 * math.pi * f_k * t
        c, s = hann * math.cos(w), -hann * math.sin(w)
        st[k] += u * c
        st[K + k] += u * s
        st[2 * K + k] += y * c
        st[3 * K + k] += y * s


def response(p: np.ndarray, st: np.ndarray) -> list[list[float]]:
    """A chirp's measured frequency response: rows [f Hz, |H|, phase deg], at the frequencies the
    run reached (one that ended early, diverged, has none past its end)."""
    K = int(p[5])
    U = st[:K] + 1j * st[K : 2 * K]
    Y = st[2 * K : 3 * K] + 1j * st[3 * K :]
    return [[float(f), float(abs(y / u)), float(np.degrees(np.angle(y / u)))]
            for f, u, y in zip(p[_HEAD:], U, Y, strict=True) if u != 0]  # fmt: skip


def bandwidth_Hz(rows: list[list[float]]) -> float | None:
    """Where |H| first falls below HALF_POWER, interpolated in log f (None: never, in the sweep)."""
    for (fa, ga, _), (fb, gb, _) in itertools.pairwise(rows):
        if gb < HALF_POWER <= ga:
            x = (ga - HALF_POWER) / (ga - gb)
            return float(math.exp(math.log(fa) + x * (math.log(fb) - math.log(fa))))
    if rows and rows[0][1] < HALF_POWER:
        return float(rows[0][0])  # below -3 dB from the sweep's first frequency: at most that
    return None


def figures(b: np.ndarray, dt: float) -> dict[str, Any]:
    """metrics.json's figures from a block (None where the profile does not give them)."""
    p, st = split(b)
    out: dict[str, Any] = {"force_rise_time_s": None, "force_overshoot_pct": None, "force_settle_time_s": None,
                           "force_bandwidth_Hz": None}  # fmt: skip
    if p[0] == STEP and st[_SEEN] > 0:
        if math.isfinite(st[_T10]) and math.isfinite(st[_T90]):
            out["force_rise_time_s"] = float(st[_T90] - st[_T10])
        out["force_overshoot_pct"] = float(100.0 * max(0.0, st[_PEAK] - 1.0))
        t_out = st[_T_OUT]
        reached_end = p[1] + (st[_SEEN] - 1) * dt >= p[2] - 0.5 * dt
        if reached_end and not math.isfinite(t_out):
            out["force_settle_time_s"] = 0.0
        elif reached_end and t_out <= p[2] - SETTLE_HOLD_S:
            out["force_settle_time_s"] = float(t_out + dt - p[1])
    elif p[0] == CHIRP and np.any(st != 0.0):
        rows = response(p, st)
        out["force_bandwidth_Hz"] = bandwidth_Hz(rows)
        out["force_response"] = rows
    return out
