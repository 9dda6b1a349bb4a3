"""The GPI scheme's closed loop in contact, linearised: is it stable, and how damped?

docs/results.md ("Why the paper's GPI gains fail here") derives, for p = 2 and the normal
direction alone, the observer-error polynomial
s^4 + (a + 4L) s^3 + (4aL + 6L^2) s^2 + 4L^3 s + L^4 (``normal_polynomial``).
``predict`` builds the whole loop instead, for n joints, at one posture, in
continuous time or at a control period:

- the arm on the rigid, frictionless surface (eq. 1 with phi = 0): only the
  tangent motion q = q* + N sigma remains, N spanning null(J_phi),
  N^T H N sigma'' = N^T (tau - D q'); with surface friction (``slide`` = mu t)
  the reaction acts along J^T (J_phix - mu t) while the tip slides along t, and
  N^T sees its tangential part; with ``stuck`` friction holds the tip along the
  surface too (J q'' = 0: the planar arm cannot move at all);
- the GPI observer (eqs. 12-17) with the exact discretisation the estimator
  uses (``estimators.gpi.discretize``): the last torque and the model term
  u = H^-1 (tau - D q^_2 - g) held over the period, q a ramp;
- the force estimate of eq. (19), linearised: lambda^ = J_phix J^-T H z^_1;
- the hybrid law (eqs. 29-34) with its integrals as the controller sums them
  (the current sample), the force from the observer or from the sensor.

It is a linearisation about the arm at rest at that posture, holding lambda_d:
H, J, J_phi and g are frozen there (the terms they add scale with the contact
force times a link length, ~10 N m/rad here, against Kp = 1000 N m/rad), the
surface gradient estimate is taken as converged (eq. 20 is not modelled), the
clutch is over, and the joints' Coulomb friction is left out. Continuous time
is the limit of a vanishing control period, the paper's setting.

A discrete loop is stable when every eigenvalue z of its one-period map has
|z| < 1; each mode's s = ln(z) / dt gives its frequency and damping ratio.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg import expm, null_space

from mjforce.controllers.hybrid import HybridConfig
from mjforce.estimators.gpi import GPIConfig, discretize, observer_gains
from mjforce.plugins.params import per_joint
from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Surface

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation
    from mjforce.study.study import Study


@dataclass(frozen=True)
class Mode:
    """One eigenvalue of the loop, as a continuous-time pole s (1/s)."""

    s: complex

    @property
    def frequency_hz(self) -> float:
        return abs(self.s.imag) / (2 * math.pi)

    @property
    def damping(self) -> float:
        """Damping ratio -Re(s) / |s| (1 for a real pole, < 0 unstable)."""
        return -self.s.real / abs(self.s) if self.s != 0 else 0.0

    @property
    def decay_time_s(self) -> float:
        """1 / -Re(s): the time its amplitude takes to fall by e (inf if it does not)."""
        return math.inf if self.s.real >= 0 else -1.0 / self.s.real


@dataclass(frozen=True)
class Prediction:
    """The linearised loop at one posture.

    Attributes:
        stable: every mode decays (|z| < 1 at a control period; Re s < 0 in continuous time).
        spectral_radius: max |z| of the one-period map (continuous time: exp(max Re s)).
        modes: every mode, slowest first.
        slowest: the mode that decays last (the largest Re s).
        least_damped: the oscillating mode with the smallest damping ratio (or slowest, if none oscillates).
    """

    stable: bool
    spectral_radius: float
    modes: tuple[Mode, ...]

    @property
    def slowest(self) -> Mode:
        return self.modes[0]

    @property
    def least_damped(self) -> Mode:
        oscillating = [m for m in self.modes if abs(m.s.imag) > 1e-9]
        return min(oscillating, key=lambda m: m.damping) if oscillating else self.slowest


def _gain_matrix(name: str, v: float | tuple[float, ...], n: int) -> np.ndarray:
    """A diagonal gain of eq. (29), from one number or one per joint."""
    return np.diag(per_joint(name, v, n))


def with_Lambda(gpi: GPIConfig, Lambda: float) -> GPIConfig:
    """The observer's configuration with its pole set to Lambda on every joint (explicit gains dropped)."""
    return dataclasses.replace(gpi, Lambda=Lambda, gains=None)


@dataclass(frozen=True)
class _Loop:
    """The loop's pieces at one posture (perturbations about rest there)."""

    n: int
    m: int  # observer states per joint
    N: np.ndarray  # n x r, the tangent directions (r = n - 1)
    P: np.ndarray  # r x n: N^T H N sigma'' = P (tau - D q'), the surface's reaction eliminated
    H: np.ndarray  # the model's (the observer's)
    D: np.ndarray  # the model's viscous friction, N m s/rad
    Hp: np.ndarray  # the plant's (MuJoCo's): H unless a model error is given
    Dp: np.ndarray
    Kp: np.ndarray
    Kv: np.ndarray
    B: np.ndarray  # n x r, an orthonormal basis of range(Q^): Q^ Ki int e1 = B w
    BtQKi: np.ndarray  # r x n: w' = B^T Q^ Ki e1
    kFi_dir: np.ndarray  # J_phi^+ kFi, n
    force_row: np.ndarray  # lambda^ = force_row . z_1 (one z_1 per joint)
    lam_sensor: tuple[np.ndarray, np.ndarray]  # true lambda = a . tau + b . q', the sensor's
    gains: np.ndarray


def _loop(
    dyn: Dynamics,
    surface: Surface,
    q: np.ndarray,
    gpi: GPIConfig,
    hybrid: HybridConfig,
    stuck: bool = False,
    slide: np.ndarray | None = None,
    plant: Dynamics | None = None,
) -> _Loop:
    n = dyn.n
    d = surface.dim
    H, J = dyn.mass_matrix(q), dyn.tip_jacobian(q)[:d]
    normal = surface.normal(dyn.tip_position(q)[:d])  # J_phix, outward
    Jphi = J.T @ normal  # eq. (30)
    Jphi_pinv = Jphi / (Jphi @ Jphi)  # eq. (31)
    Q = np.eye(n) - np.outer(Jphi_pinv, Jphi)  # eq. (32)
    Ki = _gain_matrix("Ki", hybrid.Ki, n)
    # eq. (19) at rest in contact: w_x = J^-T H z_1 = J_phix^T lambda, so |w_x| ~ J_phix . w_x
    if n == d:
        force_row = normal @ np.linalg.solve(J.T, H)
    else:
        force_row = normal @ np.linalg.solve(J @ J.T, J @ H)
    Hp = H if plant is None else plant.mass_matrix(q)  # the arm's own inertia: the reaction and the motion
    Hinv = np.linalg.inv(Hp)
    B = _range(Q)
    if not stuck:
        # the constrained arm's multiplier: J_phi q'' = 0 in H q'' = tau - D q' + G lambda, with
        # G = J^T (J_phix - mu t) when the tip slides along t with Coulomb friction mu (slide =
        # mu t), G = J_phi without
        G = Jphi if slide is None else J.T @ (normal - slide)
        c = -(Hinv @ Jphi) / (Jphi @ Hinv @ G)
        N = null_space(Jphi[None, :])
        P = N.T + np.outer(N.T @ G, c)
    else:
        # friction holds the tip: J q'' = 0 in H q'' = tau - D q' + J^T f, lambda = J_phix . f
        c = -normal @ np.linalg.solve(J @ Hinv @ J.T, J @ Hinv)
        N = null_space(J)
        # the position integral moves only along what the arm can still do; the rest of it
        # is a constant torque, not a mode
        B = B @ _range_of(B.T @ Q @ Ki @ N) if N.shape[1] else B[:, :0]
        P = N.T
    return _Loop(
        n=n,
        m=gpi.p + 2,
        N=N,
        P=P,
        H=H,
        D=dyn.D,
        Hp=Hp,
        Dp=dyn.D if plant is None else plant.D,
        Kp=_gain_matrix("Kp", hybrid.Kp, n),
        Kv=_gain_matrix("Kv", hybrid.Kv, n),
        B=B,
        BtQKi=B.T @ Q @ Ki,
        kFi_dir=Jphi_pinv * hybrid.kFi,
        force_row=force_row,
        lam_sensor=(c, -(c @ (dyn.D if plant is None else plant.D))),
        gains=observer_gains(gpi, n),
    )


def _range_of(A: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the column space of A."""
    U, sv, _ = np.linalg.svd(A, full_matrices=False)
    return U[:, : int(np.sum(sv > 1e-9 * sv[0]))] if sv.size and sv[0] > 0 else U[:, :0]


def _range(Q: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the range of the projection Q (rank n - 1)."""
    U, sv, _ = np.linalg.svd(Q)
    return U[:, : int(np.sum(sv > 1e-9 * sv[0]))]


@dataclass(frozen=True)
class _State:
    """X = (sigma (r), sigma' (r), observer x (n m, joint-major), w (r), DeltaF), and the
    signals of the loop as rows over X (perturbations): q - q*, q', q^_2, tau (eq. 29)."""

    size: int
    x0: int  # where the observer's states start
    w0: int
    f0: int
    dq: np.ndarray
    v: np.ndarray
    qhat2: np.ndarray
    tau: np.ndarray


def _state(lp: _Loop) -> _State:
    n, m, r = lp.n, lp.m, lp.N.shape[1]
    x0, w0 = 2 * r, 2 * r + n * m
    f0 = w0 + lp.B.shape[1]  # the position integral's states
    size = f0 + 1
    dq, v, qhat2 = np.zeros((n, size)), np.zeros((n, size)), np.zeros((n, size))
    dq[:, :r], v[:, r:x0] = lp.N, lp.N
    for j in range(n):
        qhat2[j, x0 + j * m + 1] = 1.0
    # eq. (29) perturbed: tau = -Kp (q - q*) - Kv q^_2 - Q^ Ki int e1 + J_phi^+ kFi DeltaF
    tau = -lp.Kp @ dq - lp.Kv @ qhat2
    tau[:, w0:f0] -= lp.B
    tau[:, f0] += lp.kFi_dir
    return _State(size, x0, w0, f0, dq, v, qhat2, tau)


def _observer_rows(lp: _Loop, st: _State, j: int) -> np.ndarray:
    """m x size: joint j's observer states as rows over X."""
    rows = np.zeros((lp.m, st.size))
    rows[:, st.x0 + j * lp.m : st.x0 + (j + 1) * lp.m] = np.eye(lp.m)
    return rows


def _estimated_force(lp: _Loop, st: _State, x_rows: np.ndarray) -> np.ndarray:
    """Eq. (19) linearised, lambda^ = force_row . z^_1, from rows of the observer states."""
    return sum(lp.force_row[j] * x_rows[st.x0 + j * lp.m + 2] for j in range(lp.n))


def _continuous(lp: _Loop, force_source: str) -> np.ndarray:
    """A of X' = A X."""
    st, N, r = _state(lp), lp.N, lp.N.shape[1]
    A = np.zeros((st.size, st.size))
    A[:r, r : 2 * r] = np.eye(r)
    A[r : 2 * r] = np.linalg.solve(N.T @ lp.Hp @ N, lp.P @ (st.tau - lp.Dp @ st.v))
    u = np.linalg.solve(lp.H, st.tau - lp.D @ st.qhat2)  # eq. (13)'s model term
    for j in range(lp.n):
        g = lp.gains[j]
        F = np.diag(np.ones(lp.m - 1), 1) - np.outer(g, np.eye(lp.m)[0])
        rows = slice(st.x0 + j * lp.m, st.x0 + (j + 1) * lp.m)
        A[rows] = F @ _observer_rows(lp, st, j) + np.outer(np.eye(lp.m)[1], u[j]) + np.outer(g, st.dq[j])
    A[st.w0 : st.f0] = lp.BtQKi @ st.dq
    if force_source == "sensor":
        a, b = lp.lam_sensor
        A[st.f0] = a @ st.tau + b @ st.v
    else:
        A[st.f0] = _estimated_force(lp, st, np.eye(st.size))
    return A


def _discrete(lp: _Loop, dt: float, force_source: str) -> np.ndarray:
    """The one-period map X_{k+1} = M X_k, each stage as the loop runs it: tau_k from the
    step's estimates; the arm under tau_k held (exact); the observer's exact step with u_k,
    q_k and q_{k+1}; then the integrals with the new sample (and, from the sensor, the force
    at t_{k+1} under tau_k)."""
    st, N, r = _state(lp), lp.N, lp.N.shape[1]
    Mr = N.T @ lp.Hp @ N
    big = np.zeros((2 * r + lp.n, 2 * r + lp.n))  # exp([[A_arm, B], [0, 0]] dt): tau held
    big[:r, r : 2 * r] = np.eye(r)
    big[r : 2 * r, r : 2 * r] = -np.linalg.solve(Mr, lp.P @ lp.Dp @ N)
    big[r : 2 * r, 2 * r :] = np.linalg.solve(Mr, lp.P)
    E = expm(big * dt)
    M = np.zeros((st.size, st.size))
    M[: 2 * r] = E[: 2 * r, : 2 * r] @ np.eye(2 * r, st.size) + E[: 2 * r, 2 * r :] @ st.tau
    dq_next, v_next = N @ M[:r], N @ M[r : 2 * r]
    u = np.linalg.solve(lp.H, st.tau - lp.D @ st.qhat2)
    for j in range(lp.n):
        Phi, g_u, g_prev, g_q = discretize(lp.gains[j], dt)
        rows = slice(st.x0 + j * lp.m, st.x0 + (j + 1) * lp.m)
        inputs = np.outer(g_u, u[j]) + np.outer(g_prev, st.dq[j]) + np.outer(g_q, dq_next[j])
        M[rows] = Phi @ _observer_rows(lp, st, j) + inputs
    M[st.w0 : st.f0] = np.eye(lp.B.shape[1], st.size, st.w0) + dt * lp.BtQKi @ dq_next
    if force_source == "sensor":
        a, b = lp.lam_sensor
        lam = a @ st.tau + b @ v_next
    else:
        lam = _estimated_force(lp, st, M)
    M[st.f0] = np.eye(1, st.size, st.f0)[0] + dt * lam
    return M


def predict(
    dyn: Dynamics,
    surface: Surface,
    q: np.ndarray,
    gpi: GPIConfig,
    hybrid: HybridConfig,
    dt: float | None = None,
    force_source: str = "estimator",
    stuck: bool = False,
    slide: np.ndarray | None = None,
    plant: Dynamics | None = None,
) -> Prediction:
    """The linearised GPI scheme at posture q (on the surface): continuous time when dt is
    None, else at a control period of dt s. force_source: "estimator" (eq. 19, the paper's
    GPI scheme) or "sensor". stuck: surface friction holds the tip (J q'' = 0, the tip
    constrained along the surface too), instead of the frictionless surface. slide: mu t,
    the tip sliding along the task-space tangent t with Coulomb friction mu (the reaction
    tilted to J_phix - mu t). plant: the arm as it is, when the observer's model (dyn) is not
    (mjforce.world.model_error): its inertia and friction move the arm, dyn's the observer."""
    if force_source not in ("estimator", "sensor"):
        raise ValueError(f"force_source must be 'estimator' or 'sensor', got {force_source!r}")
    lp = _loop(dyn, surface, np.asarray(q, dtype=float), gpi, hybrid, stuck, slide, plant)
    if dt is None:
        s = np.linalg.eigvals(_continuous(lp, force_source))
        radius = float(math.exp(max(s.real)))
        stable = bool(max(s.real) < 0)
    else:
        z = np.linalg.eigvals(_discrete(lp, dt, force_source))
        radius = float(max(abs(z)))
        stable = radius < 1.0
        s = np.log(z.astype(complex)) / dt
    modes = tuple(sorted((Mode(complex(x)) for x in s), key=lambda md: -md.s.real))
    return Prediction(stable, radius, modes)


def normal_polynomial(a: float, Lambda: float) -> np.ndarray:
    """docs/results.md's p = 2 normal-direction polynomial, highest power first:
    s^4 + (a + 4L) s^3 + (4aL + 6L^2) s^2 + 4L^3 s + L^4 (L = Lambda)."""
    L = Lambda
    return np.array([1.0, a + 4 * L, 4 * a * L + 6 * L**2, 4 * L**3, L**4])


def normal_gain(dyn: Dynamics, surface: Surface, q: np.ndarray, Kv: float) -> float:
    """a = Kv J_phi H^-1 J_phi^T / J_phi J_phi^T (1/s) at posture q."""
    d = surface.dim
    J = dyn.tip_jacobian(q)[:d]
    Jphi = J.T @ surface.normal(dyn.tip_position(q)[:d])
    return float(Kv * Jphi @ np.linalg.solve(dyn.mass_matrix(q), Jphi) / (Jphi @ Jphi))


def least_stable(
    dyn: Dynamics,
    surface: Surface,
    postures: np.ndarray,
    gpi: GPIConfig,
    hybrid: HybridConfig,
    dt: float | None = None,
    force_source: str = "estimator",
) -> tuple[Prediction, int]:
    """The prediction at the posture (a row of postures, e.g. the task's plan) whose slowest
    mode decays last, and that row's index."""
    preds = [predict(dyn, surface, q, gpi, hybrid, dt, force_source) for q in postures]
    i = max(range(len(preds)), key=lambda k: preds[k].slowest.s.real)
    return preds[i], i


def critical_Lambda(
    dyn: Dynamics,
    surface: Surface,
    postures: np.ndarray,
    gpi: GPIConfig,
    hybrid: HybridConfig,
    dt: float | None = None,
    force_source: str = "estimator",
    bracket: tuple[float, float] = (1.0, 1000.0),
    rel_tol: float = 1e-4,
) -> float:
    """The observer pole Lambda (rad/s, the same on every joint) at which the loop turns
    stable at every posture given: bisection between an unstable and a stable end of the
    bracket. NaN if both ends are stable, inf if neither is."""

    def stable(lam: float) -> bool:
        return least_stable(dyn, surface, postures, with_Lambda(gpi, lam), hybrid, dt, force_source)[0].stable

    lo, hi = bracket
    if stable(lo):
        return math.nan
    if not stable(hi):
        return math.inf
    while hi / lo > 1 + rel_tol:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi


def fit_mode(t_s: np.ndarray, signal: np.ndarray, from_s: float, window_s: float = 2.0) -> tuple[float, float]:
    """(growth rate 1/s, frequency Hz) of the oscillation that dominates a simulated signal
    after from_s, sampled evenly: the slope of the log of its RMS over windows of window_s
    (one every window_s / 2), and the peak of its spectrum once the trend is removed and the
    growth undone; to set beside a mode's Re s and frequency."""
    keep = t_s >= from_s
    t = t_s[keep]
    e = signal[keep] - np.polyval(np.polyfit(t, signal[keep], 1), t)
    starts = np.arange(t[0], t[-1] - window_s + 1e-9, window_s / 2)
    rms = [float(np.sqrt(np.mean(e[(t >= a) & (t < a + window_s)] ** 2))) for a in starts]
    growth = float(np.polyfit(starts + window_s / 2, np.log(np.maximum(rms, 1e-300)), 1)[0])
    x = e * np.exp(-growth * (t - t[0])) * np.hanning(len(t))
    spectrum = np.abs(np.fft.rfft(x, n=16 * len(t)))
    freqs = np.fft.rfftfreq(16 * len(t), d=float(np.mean(np.diff(t))))
    return growth, float(freqs[int(np.argmax(spectrum[1:])) + 1])


def plan_postures(sim: Simulation, step_s: float = 0.25) -> np.ndarray:
    """The planned postures over the metrics' window [t_eval, end], one every step_s."""
    cfg = sim.config
    return sim.task.table(np.arange(cfg.t_eval_s, cfg.duration_s + 1e-9, step_s)).qd


def scheme(sim: Simulation) -> tuple[GPIConfig, HybridConfig, str]:
    """The GPI observer's and hybrid law's configurations of a built scenario and the force
    source; ValueError if it is another scheme."""
    gpi, hybrid, source = sim.estimator.config, sim.controller.config, sim.config.force_source
    if not isinstance(gpi, GPIConfig) or not isinstance(hybrid, HybridConfig) or source not in ("estimator", "sensor"):
        raise ValueError("the stability prediction is for the gpi observer with the hybrid law and a force source")
    return gpi, hybrid, source


def least_damping(sim: Simulation, Lambda: float, postures: np.ndarray | None = None) -> float:
    """The smallest damping ratio of any mode of the scenario's loop over its plan (or the
    postures given), with the observer pole set to Lambda; < 0: unstable somewhere."""
    gpi, hybrid, source = scheme(sim)
    g = with_Lambda(gpi, Lambda)
    qs = plan_postures(sim) if postures is None else postures
    dyn, surf, dt = sim.robot.dynamics, sim.surface, sim.config.control_dt_s
    return min(min(m.damping for m in predict(dyn, surf, q, g, hybrid, dt, source).modes) for q in qs)


#: the damping ratios drawn on a study's map (0: the stability boundary)
DAMPING_LEVELS = (0.0, 0.1, 0.2)
LAMBDA_KEY = "estimator.params.Lambda"


def study_theory(study: Study, rows: list[dict], fine: int = 60) -> tuple[list[dict], dict]:
    """For a study over Lambda (and one other axis): per value of the other axis, the
    predicted critical Lambda and where the least damping ratio reaches each of
    DAMPING_LEVELS, beside what the simulated points show (the largest Lambda that
    failed or lost contact, the largest that missed the targets, and the smallest from which
    every larger one meets them). Returns (the rows of theory.csv, the figures' overlay:
    {"axis": LAMBDA_KEY, "lines": {label: {other value: Lambda}}})."""
    from mjforce.engine.metrics import failed_or_lost, meets_targets
    from mjforce.scenario.build import build

    others = [a.key for a in study.axes if a.key != LAMBDA_KEY and len(a.values) > 1]
    other = others[0] if len(others) == 1 else None
    lambdas = sorted({float(p.values[LAMBDA_KEY]) for p in study.points})
    grid = np.geomspace(lambdas[0], lambdas[-1], fine)
    table, lines = [], {f"predicted damping {z:g}" if z else "predicted stability boundary": {} for z in DAMPING_LEVELS}
    for value in sorted({p.values.get(other) for p in study.points}, key=lambda v: (v is None, v)):
        sim = build(next(p for p in study.points if p.values.get(other) == value).scenario)
        qs = plan_postures(sim)
        gpi, hybrid, source = scheme(sim)
        crit = critical_Lambda(sim.robot.dynamics, sim.surface, qs, gpi, hybrid, sim.config.control_dt_s, source,
                               bracket=(lambdas[0] / 4, lambdas[-1] * 4))  # fmt: skip
        zeta = np.array([least_damping(sim, lam, qs) for lam in grid])
        row: dict[str, Any] = {other: value} if other else {}
        row["predicted_critical_Lambda"] = crit
        for z, label in zip(DAMPING_LEVELS, lines, strict=True):
            at = crit if z == 0 else _first_crossing(grid, zeta, z)
            lines[label][value] = at
            if z:
                row[f"predicted_Lambda_damping_{z:g}"] = at
        mine = sorted((float(r[LAMBDA_KEY]), r) for r in rows if r.get(other) == value or other is None)
        bad = [lam for lam, r in mine if failed_or_lost(r)]
        missing = [lam for lam, r in mine if not meets_targets(r)]
        row["simulated_largest_Lambda_failed"] = max(bad) if bad else math.nan
        row["simulated_largest_Lambda_missing_targets"] = max(missing) if missing else math.nan
        above = [lam for lam, _ in mine if not missing or lam > max(missing)]
        row["simulated_smallest_Lambda_meeting_targets_from_on"] = min(above) if above else math.nan
        table.append(row)
    return table, {"axis": LAMBDA_KEY, "lines": lines}


def _first_crossing(x: np.ndarray, y: np.ndarray, level: float) -> float:
    """The first x where y rises through level (linear between samples), NaN if it does not."""
    for i in range(1, len(x)):
        if y[i - 1] < level <= y[i]:
            return float(x[i - 1] + (level - y[i - 1]) * (x[i] - x[i - 1]) / (y[i] - y[i - 1]))
    return float(x[0]) if y[0] >= level else math.nan


def summary(table: list[dict[str, Any]]) -> str:
    """The gpi-stability theory's theory.csv in a few lines: predicted against simulated, per row."""
    lines = ["theory (mjforce.study.stability) against the points:"]
    for row in table:
        head = ", ".join(f"{k} = {v:g}" for k, v in row.items() if not k.startswith(("predicted", "simulated")))
        lines.append(
            f"  {head or 'all points'}: predicted critical Lambda {row['predicted_critical_Lambda']:.3g}; "
            f"simulated: fails up to {row['simulated_largest_Lambda_failed']:.3g}, misses the targets up to "
            f"{row['simulated_largest_Lambda_missing_targets']:.3g}, meets them from "
            f"{row['simulated_smallest_Lambda_meeting_targets_from_on']:.3g} on"
        )
    return "\n".join(lines)
