"""The GPI observer (paper eqs. 12-22): velocity, contact force and surface gradient.

Per joint, with q~_1 = q_1 - q^_1 and the extended states z^_1 .. z^_p of the
lumped disturbance z_1 (eq. 6: z_1 = H^-1 J_phi^T lambda, plus whatever the
model leaves out, e.g. Coulomb friction),

    q^_1'  = q^_2 + lambda_{p+1} q~_1                               (12)
    q^_2'  = H^-1(q_1) (tau - N^(q_1, q^_2)) + z^_1 + lambda_p q~_1  (13)
    z^_i'  = z^_{i+1} + lambda_{p-i} q~_1,   i = 1 .. p-1             (14-16)
    z^_p'  = lambda_0 q~_1                                           (17)

with N^ = C(q_1, q^_2) q^_2 + D q^_2 + g(q_1) (eq. 13 uses the estimated
velocity; docs/design.md, "The paper's equations as implemented"). The gains
are the coefficients of a Hurwitz polynomial s^{p+2} + lambda_{p+1} s^{p+1} + ... +
lambda_0, by default (s + Lambda)^{p+2}.

Force (eq. 19): lambda^ = || J^-T(q_1) H(q_1) z^_1 ||, the norm of the force vector J^-T H z^_1
(``Estimate.force_vector``, which a controller with a known normal can project instead).
Surface gradient (eq. 20): d/dt J^_phix^T = gamma / (lambda^ + epsilon) Q^_x J^-T H z^_1,
Q^_x = I - J^_phix^T J^_phix, kept unit length.
Friction-aware force and gradient (an option, not the paper's): with surface
friction the estimated force J^-T H z^_1 holds the friction force too. While
the tip slides, Coulomb friction acts along the sliding direction, so the
force tilts from the normal by atan(mu) and eq. (20) follows it; while the
tip sticks, the friction takes any tangential load within the cone, and the
force's direction says nothing about the normal (eq. 20 then drifts with the
load, and the loop through the hybrid law can grow: docs/friction-and-errors.md, "Sliding with
friction"). With ``friction_aware`` the sliding direction comes from the
tip's motion, not from the velocity estimate (whose error at a moderate pole
is as large as a slow slide): t^ = x - x_f, x = the model's tip position at
the measured q and x_f its first-order low-pass with time constant
``sliding_window_s`` (x - x_f ~ v T_w while sliding, a chord of the path).
When |x - x_f| / T_w exceeds ``sliding_speed_m_s``, the force's part along t^
is removed before eqs. (19)-(20); below it (the tip sticks) the force is its
part along the current gradient estimate and eq. (20) holds still.
Contact transitions (``transition_aware``, with ``friction_aware``; for tasks that
approach a surface and press into it): two motions are not slides. Before contact
the chord is the approach's, and the low-pass remembers it for ~3 T_w after the
tip has stopped on the surface, so the first force would lose its part along the
approach and eq. (20) swing across (63 degrees on the wave built-in): while the
estimated force |J^-T H z^_1| is below epsilon_N the tip is taken as free and x_f
restarts at x. And while the force builds up the tip sinks into the contact along
its normal, within atan(mu) of the force, where a slide's chord lies 90 degrees -
atan(mu) from it: a chord more along the estimated force than across it (|c . w| >
|c x w|, an angle under 45 degrees, the most margin for any mu < 1) is the
contact's compression or release, and the tip counts as sticking. epsilon_N thus
also marks free space: a free-space force estimate above it (a payload error)
keeps the chord from restarting.
Joints' Coulomb friction (an option, not the paper's): N^ holds the model's viscous D q^_2;
with ``model_coulomb`` it also holds the model's Coulomb term Fc tanh(q^_2 / v_c) (v_c =
``coulomb_velocity_rad_s``, a smooth sign, for the velocity estimate crosses zero with noise),
which the paper leaves in the disturbance z_1 and so in the estimated contact force: its part
along the surface tilts eq. (20)'s gradient by about atan(t . J^-T tau_F / lambda) (2 degrees on
the paper arm, 8 on the UR5: docs/surfaces.md).
Clutch (eqs. 21-22): the outputs q^_2 and z^_i are multiplied by
sin^8(pi t / (2 t_c)) for t <= t_c (the internal states are not).

Discretisation (our choice; the paper gives none): over each control period
the observer is linear in its own state with two inputs, the model term
u = H^-1(tau - N^) held constant (the torque is held, the model terms are
evaluated at the start of the step) and the measured q_1 taken as a ramp
between consecutive samples. Both are integrated exactly with the matrix
exponential of the error dynamics, which are Hurwitz, so the discrete
observer is stable at any control period. The gradient update is explicit
Euler followed by renormalisation.

Default p = 2: the disturbance changes along the task (the posture and the
desired force vary), and p = 2 makes the internal model exact for a
disturbance that is locally a ramp, at the price of one more state than
p = 1; larger p raises the order of the high-gain dynamics and their peaking.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from mjforce.plugins import (
    Estimate,
    Estimator,
    EstimatorContext,
    Kernel,
    Measurement,
    dot,
    flag,
    floats,
    jit,
    matrix,
    matvec,
    part,
    per_joint,
    positive,
    positive_number,
    solve,
    solve_into,
    transpose_solve,
    transpose_solve_into,
    transpose_solve_work,
)
from mjforce.plugins import signals as S

#: the most extended states: beyond it (s + Lambda)^(p+2) has coefficients that span so many
#: decades that the observer's discretisation loses its precision
MAX_P = 8


def hurwitz_gains(p: int, Lambda: float) -> np.ndarray:
    """lambda_{p+1}, ..., lambda_0: the coefficients of (s + Lambda)^{p+2} below s^{p+2}."""
    m = p + 2
    return np.array([math.comb(m, j) * Lambda ** (m - j) for j in range(m - 1, -1, -1)])


def clutch(t: float, clutch_time_s: float) -> float:
    """sin^8(pi t / (2 t_c)) for 0 <= t <= t_c, 1 afterwards (eqs. 21-22)."""
    if clutch_time_s <= 0 or t >= clutch_time_s:
        return 1.0
    if t <= 0:
        return 0.0
    s = math.sin(math.pi * t / (2 * clutch_time_s))
    s2 = s * s
    return (s2 * s2) * (s2 * s2)  # products, not pow(): the same bits in compiled code


def observer_gains(config: GPIConfig, n: int) -> np.ndarray:
    """n x (p + 2): each joint's lambda_{p+1} .. lambda_0, the explicit gains or those of
    (s + Lambda_j)^{p+2}."""
    if config.gains is not None:
        return np.tile(np.asarray(config.gains, dtype=float), (n, 1))
    return np.array([hurwitz_gains(config.p, lam) for lam in per_joint("Lambda", config.Lambda, n)])


def discretize(gains: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One joint's observer over one control period of dt s, exactly (the module's
    "Discretisation"): x_{k+1} = Phi x_k + g_u u_k + g_prev q_k + g_q q_{k+1}, with
    x = (q^_1, q^_2, z^_1 .. z^_p), u held over the period and q a ramp between its samples."""
    m = len(gains)
    A = np.diag(np.ones(m - 1), 1)  # chain of integrators
    F = A - np.outer(gains, np.eye(m)[0])  # error dynamics A - L C
    G = np.column_stack([np.eye(m)[1], gains])  # inputs (u, q1)
    # exp([[F, G, 0], [0, 0, I], [0, 0, 0]] dt): ZOH and ramp responses in one go
    big = np.zeros((m + 4, m + 4))
    big[:m, :m], big[:m, m : m + 2], big[m : m + 2, m + 2 :] = F, G, np.eye(2)
    E = expm(big * dt)
    Phi, Ga, Gb = E[:m, :m], E[:m, m : m + 2], E[:m, m + 2 :]
    return Phi, Ga[:, 0], Ga[:, 1] - Gb[:, 1] / dt, Gb[:, 1] / dt


@dataclass(frozen=True)
class GPIConfig:
    """Parameters of the GPI observer.

    Attributes:
        p: number of extended states z_1 .. z_p, >= 1.
        Lambda: pole of (s + Lambda)^{p+2}, rad/s; one number or one per joint (paper: 20).
        gains: explicit lambda_{p+1} .. lambda_0 (p + 2 numbers, the same for every joint,
            s^{p+2} + gains[0] s^{p+1} + ... Hurwitz); overrides Lambda.
        clutch_time_s: the clutching time of eqs. (21)-(22), s; 0 disables the clutch.
        gamma: adaptation gain of eq. (20), 1/s.
        epsilon_N: the small constant of eq. (20), N.
        initial_normal: J^_phix at t = 0, a task-space vector (normalised here).
        estimate_normal: run eq. (20); if False the normal stays at initial_normal.
        friction_aware: remove the estimated force's part along the tip's sliding direction (the
            friction) before eqs. (19)-(20), and hold eq. (20) while the tip sticks (module docstring).
        sliding_speed_m_s: the tip speed, m/s, from which the tip counts as sliding.
        sliding_window_s: time constant, s, of the low-pass whose lag gives the sliding direction.
        transition_aware: with friction_aware, the approach's chord is forgotten below epsilon_N
            and a chord within 45 degrees of the force is pressing, not sliding (module docstring).
        model_coulomb: eq. (13)'s model term with the model's Coulomb friction (module docstring).
        coulomb_velocity_rad_s: v_c of its smooth sign tanh(q^_2 / v_c), rad/s.
    """

    p: int = 2
    Lambda: float | tuple[float, ...] = 20.0
    gains: tuple[float, ...] | None = None
    clutch_time_s: float = 0.1
    gamma: float = 20.0
    epsilon_N: float = 1.0
    initial_normal: tuple[float, ...] = (0.0, 1.0)
    estimate_normal: bool = True
    friction_aware: bool = False
    sliding_speed_m_s: float = 1e-3
    sliding_window_s: float = 0.02
    transition_aware: bool = False
    model_coulomb: bool = False
    coulomb_velocity_rad_s: float = 0.01

    def __post_init__(self) -> None:
        if isinstance(self.p, bool) or not isinstance(self.p, int) or not 1 <= self.p <= MAX_P:
            raise ValueError(f"p must be a whole number from 1 to {MAX_P}, got {self.p!r}")
        positive("Lambda", self.Lambda)
        if self.gains is not None:
            g = floats("gains", self.gains)
            if g.shape != (self.p + 2,):
                raise ValueError(f"gains must be p + 2 = {self.p + 2} numbers, got {g.size}")
            positive("gains", g)
            roots = np.roots(np.concatenate([[1.0], g]))
            if np.max(roots.real) >= 0:
                raise ValueError("gains must make s^(p+2) + gains[0] s^(p+1) + ... Hurwitz")
        t_c = self.clutch_time_s
        if isinstance(t_c, bool) or not isinstance(t_c, int | float) or not (t_c >= 0 and math.isfinite(t_c)):
            raise ValueError(f"clutch_time_s must be >= 0, got {self.clutch_time_s!r}")
        positive_number("gamma", self.gamma)
        positive_number("epsilon_N", self.epsilon_N)
        flag("estimate_normal", self.estimate_normal)
        flag("friction_aware", self.friction_aware)
        positive_number("sliding_speed_m_s", self.sliding_speed_m_s)
        positive_number("sliding_window_s", self.sliding_window_s)
        flag("transition_aware", self.transition_aware)
        if self.transition_aware and not self.friction_aware:
            raise ValueError("transition_aware needs friction_aware = true (it changes how the sliding chord is read)")
        flag("model_coulomb", self.model_coulomb)
        positive_number("coulomb_velocity_rad_s", self.coulomb_velocity_rad_s)
        v = floats("initial_normal", self.initial_normal)
        if v.ndim != 1 or not np.all(np.isfinite(v)) or np.linalg.norm(v) == 0:
            raise ValueError(f"initial_normal must be a non-zero vector, got {self.initial_normal!r}")


class GPIObserver(Estimator):
    """Model-based velocity, contact-force and surface-gradient observer."""

    Config = GPIConfig
    estimates_force = True
    estimates_normal = True

    def __init__(self, config: GPIConfig, context: EstimatorContext) -> None:
        super().__init__(config, context)
        n, p, dt = context.n, config.p, context.dt
        if len(config.initial_normal) != context.task_dim:
            raise ValueError(
                f"initial_normal must have {context.task_dim} entries (task space), got {len(config.initial_normal)}"
            )
        self.gains = observer_gains(config, n)  # n x (p+2): lambda_{p+1} .. lambda_0
        m = p + 2
        self._m = m
        # one block per joint in a block-diagonal system: x_flat[j m + i] is state i of joint j,
        # driven by the inputs w = (u_1..u_n, q_prev_1..q_prev_n, q_1..q_n)
        self._Phi = np.zeros((n * m, n * m))
        self._G = np.zeros((n * m, 3 * n))
        for j in range(n):
            Phi, g_u, g_prev, g_q = discretize(self.gains[j], dt)
            rows = slice(j * m, (j + 1) * m)
            self._Phi[rows, rows] = Phi
            self._G[rows, j], self._G[rows, n + j], self._G[rows, 2 * n + j] = g_u, g_prev, g_q
        self._w = np.zeros(3 * n)
        # friction_aware: the low-pass's factor per period, and |x - x_f|^2 at the sliding speed
        self._decay = math.exp(-dt / config.sliding_window_s)
        self._reach2 = (config.sliding_speed_m_s * config.sliding_window_s) ** 2
        self.reset()

    def reset(self) -> None:
        self._x = np.zeros(self.context.n * self._m)
        self._q_prev: np.ndarray | None = None
        v = np.asarray(self.config.initial_normal, dtype=float)
        self._normal = v / np.linalg.norm(v)
        self._x_slow: np.ndarray | None = None  # the tip position's low-pass (friction_aware)

    def _model_term(self, q: np.ndarray, qdot_hat: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """u = H^-1(q) (tau - C(q, q^2) q^2 - D q^2 - g(q)) of eq. (13) (and - Fc tanh(q^2 / v_c)
        with ``model_coulomb``)."""
        dyn = self.context.dynamics
        rhs = (tau - dyn.bias(q, qdot_hat)) - matvec(dyn.D, qdot_hat)
        if self.config.model_coulomb:  # math.tanh, as the kernel: the same bits on both paths
            vc = self.config.coulomb_velocity_rad_s
            rhs = rhs - dyn.coulomb * np.array([math.tanh(v / vc) for v in qdot_hat])
        return solve(dyn.mass_matrix(q), rhs)

    def update(self, m: Measurement) -> Estimate:
        q = np.asarray(m.q, dtype=float)
        n, mm = self.context.n, self._m
        first = self._q_prev is None
        if first:
            self._x[:] = 0.0
            self._x[::mm] = q
        else:
            w = self._w
            w[:n] = self._model_term(self._q_prev, self._x[1::mm], np.asarray(m.tau, dtype=float))
            w[n : 2 * n] = self._q_prev
            w[2 * n :] = q
            self._x = matvec(self._Phi, self._x) + matvec(self._G, w)
        self._q_prev = q.copy()

        s = clutch(m.t, self.config.clutch_time_s)
        qdot_hat = s * self._x[1::mm]
        z_hat = s * self._x.reshape(n, mm)[:, 2:].T  # p x n
        # eqs. (18)-(19): J^-T H z1 = J_phix^T lambda
        dyn, dim = self.context.dynamics, self.context.task_dim
        J = dyn.tip_jacobian(q)[:dim]
        Hz = matvec(dyn.mass_matrix(q), z_hat[0])
        # J^T w = Hz: square, or in the least-squares sense, (J J^T) w = J Hz
        w_x = transpose_solve(J, Hz)
        adapt = self.config.estimate_normal and not first
        if self.config.friction_aware:
            x = dyn.tip_position(q)[:dim]
            raw2 = dot(w_x, w_x)
            eps = self.config.epsilon_N
            if first or (self.config.transition_aware and raw2 < eps * eps):  # eps * eps: the kernel's bits
                self._x_slow = x.copy()  # the start, or free of the surface: the chord restarts
            else:  # exact first-order low-pass of the tip position, x held over the period
                self._x_slow = x + (self._x_slow - x) * self._decay
            chord = x - self._x_slow
            c2, cw = dot(chord, chord), dot(chord, w_x)
            pressing = self.config.transition_aware and 2.0 * cw * cw > c2 * raw2  # within 45 degrees of w
            if c2 > self._reach2 and not pressing:  # sliding: friction lies along the chord
                t_hat = chord / np.sqrt(c2)
                w_x = w_x - t_hat * dot(t_hat, w_x)
            else:  # sticking: the normal force is the part along the gradient estimate
                w_x = self._normal * max(dot(self._normal, w_x), 0.0)
                adapt = False
        force = float(np.sqrt(dot(w_x, w_x)))
        if adapt:
            jn = self._normal
            step = self.config.gamma / (force + self.config.epsilon_N) * (w_x - jn * dot(jn, w_x))
            jn = jn + self.context.dt * step  # eq. (20), explicit Euler
            self._normal = jn / np.sqrt(dot(jn, jn))
        return Estimate(qdot=qdot_hat, force_N=force, normal=self._normal.copy(), force_vector=w_x.copy(),
                        disturbance=z_hat)  # fmt: skip

    def kernel(self) -> Kernel:
        """The same update, compiled. params: [p, dt, gamma, epsilon, estimate_normal, clutch time,
        friction_aware, the low-pass factor, its reach^2, transition_aware, D (n x n), then per joint its block of Phi
        (m x m) and the input columns of u, q_prev and q (m each), then model_coulomb, v_c and Fc
        (n)]; state: [started, x (n m),
        q_prev (n), normal (d), H at q_prev (n n), the tip's low-pass (d), scratch]."""
        n, m, d = self.context.n, self._m, self.context.task_dim
        c = self.config
        blocks = []
        for j in range(n):
            rows = slice(j * m, (j + 1) * m)
            blocks += [self._Phi[rows, rows].ravel(), self._G[rows, j], self._G[rows, n + j], self._G[rows, 2 * n + j]]
        head = [c.p, self.context.dt, c.gamma, c.epsilon_N, float(c.estimate_normal), c.clutch_time_s,
                float(c.friction_aware), self._decay, self._reach2, float(c.transition_aware)]  # fmt: skip
        coulomb = [float(c.model_coulomb), c.coulomb_velocity_rad_s, *self.context.dynamics.coulomb]
        params = np.concatenate([head, self.context.dynamics.D.ravel(), *blocks, coulomb])
        state = np.zeros(1 + n * m + n + d + n * n + d + _scratch(n, d))
        state[1 + n * m + n : 1 + n * m + n + d] = self._normal
        terms = {"H", "J", "bias"} | ({"tip"} if c.friction_aware else set())
        return Kernel(_gpi_step, params, state, frozenset(terms))


def _scratch(n: int, d: int) -> int:
    """Floats of working space the kernel needs: u, Hz (n); rhs, w_x (e = max(n, d)); then J^-T's
    (``transpose_solve_work``), whose part after its e x e matrix is also the solver's."""
    e = max(n, d)
    return 2 * n + 2 * e + transpose_solve_work(n, d)


_clutch = jit(clutch)


@jit
def _gpi_step(bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """``GPIObserver.update`` (eqs. 12-22): one exact step of the observer, then force and normal."""
    n, d = L[S.N_JOINTS], L[S.DIM]
    m = int(params[0]) + 2
    dt, gamma, eps, estimate_normal, t_c = params[1], params[2], params[3], params[4], params[5]
    friction_aware, decay, reach2, transitions = params[6], params[7], params[8], params[9] != 0.0
    D = matrix(params[10 : 10 + n * n], n, n)
    blocks = params[10 + n * n :]
    x = matrix(state[1 : 1 + n * m], n, m)
    q_prev = state[1 + n * m : 1 + n * m + n]
    normal = state[1 + n * m + n : 1 + n * m + n + d]
    at = 1 + n * m + n + d
    H_prev = matrix(state[at : at + n * n], n, n)
    x_slow = state[at + n * n : at + n * n + d]
    w = state[at + n * n + d :]
    e = max(n, d)
    u, Hz, rhs, wx = w[:n], w[n : 2 * n], w[2 * n : 2 * n + e], w[2 * n + e : 2 * n + 2 * e]
    sq_work = w[2 * n + 2 * e :]  # J^-T's scratch, and the solver's
    work = sq_work[e * e :]
    q = part(bus, L, S.Q_MEAS, n)
    first = state[0] == 0.0
    if first:
        for j in range(n):
            x[j, :] = 0.0
            x[j, 0] = q[j]
    else:
        # eq. (13)'s model term over the period, at its start: u = H^-1 (tau - C q^2 - D q^2 - g)
        tau, bias = part(bus, L, S.TAU_PREV, n), part(bus, L, S.BIAS, n)
        size = m * m + 3 * m
        for i in range(n):
            dx = 0.0
            for j in range(n):
                dx += D[i, j] * x[j, 1]
            rhs[i] = (tau[i] - bias[i]) - dx
        if blocks[n * size] != 0.0:  # model_coulomb: [flag, v_c, Fc (n)] after the blocks
            coulomb = blocks[n * size :]
            for i in range(n):
                rhs[i] = rhs[i] - coulomb[2 + i] * math.tanh(x[i, 1] / coulomb[1])
        solve_into(H_prev, rhs[:n], u, work)
        for j in range(n):
            b = blocks[j * size : (j + 1) * size]
            Phi, gu, gp, gq = (
                matrix(b[: m * m], m, m),
                b[m * m : m * m + m],
                b[m * m + m : m * m + 2 * m],
                b[m * m + 2 * m :],
            )
            for i in range(m):  # (Phi x)_i + G_i w, into the scratch first: x is read throughout
                s = 0.0
                for c in range(m):
                    s += Phi[i, c] * x[j, c]
                work[i] = s + (gu[i] * u[j] + gp[i] * q_prev[j] + gq[i] * q[j])
            x[j, :] = work[:m]
    q_prev[:] = q
    # for the next step's model term: C(q, q^2) q^2 + g(q) at this sample, computed by the loop
    q_model, v_model = part(bus, L, S.Q_MODEL, n), part(bus, L, S.V_MODEL, n)
    for j in range(n):
        q_model[j], v_model[j] = q[j], x[j, 1]
    H = matrix(part(bus, L, S.H, n * n), n, n)
    H_prev[:, :] = H
    s = _clutch(bus[L[S.T]], t_c)
    qdot_hat = part(bus, L, S.QDOT_HAT, n)
    for j in range(n):
        qdot_hat[j] = s * x[j, 1]
    # eqs. (18)-(19): J^-T H z1 = J_phix^T lambda, with z1 clutched like every output
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * (s * x[j, 2])
        Hz[i] = acc
    transpose_solve_into(matrix(part(bus, L, S.J, d * n), d, n), Hz, wx[:d], sq_work)
    adapt = estimate_normal != 0.0 and not first
    if friction_aware != 0.0:  # the friction-aware force (module docstring): the chord x - x_f into rhs
        tip = part(bus, L, S.TIP, d)
        raw2 = 0.0
        for a in range(d):
            raw2 += wx[a] * wx[a]
        restart = first or (transitions and raw2 < eps * eps)  # free of the surface: the chord restarts
        chord2, cw = 0.0, 0.0
        for a in range(d):
            if restart:
                x_slow[a] = tip[a]
            else:
                x_slow[a] = tip[a] + (x_slow[a] - tip[a]) * decay
            rhs[a] = tip[a] - x_slow[a]
            chord2 += rhs[a] * rhs[a]
            cw += rhs[a] * wx[a]
        pressing = transitions and 2.0 * cw * cw > chord2 * raw2  # within 45 degrees of the force
        if chord2 > reach2 and not pressing:  # sliding
            length = math.sqrt(chord2)
            along = 0.0
            for a in range(d):
                rhs[a] = rhs[a] / length
                along += rhs[a] * wx[a]
            for a in range(d):
                wx[a] = wx[a] - rhs[a] * along
        else:  # sticking: the part along the gradient estimate, and eq. (20) holds still
            along = 0.0
            for a in range(d):
                along += normal[a] * wx[a]
            along = max(along, 0.0)
            for a in range(d):
                wx[a] = normal[a] * along
            adapt = False
    force = 0.0
    for a in range(d):
        force += wx[a] * wx[a]
    force = math.sqrt(force)
    if adapt:
        dot = 0.0
        for a in range(d):
            dot += normal[a] * wx[a]
        gain = gamma / (force + eps)
        norm2 = 0.0
        for a in range(d):
            normal[a] = normal[a] + dt * (gain * (wx[a] - normal[a] * dot))  # eq. (20), explicit Euler
            norm2 += normal[a] * normal[a]
        for a in range(d):
            normal[a] /= math.sqrt(norm2)
    state[0] = 1.0
    bus[L[S.F_HAT]] = force
    part(bus, L, S.NORMAL_HAT, d)[:] = normal
    part(bus, L, S.F_HAT_VEC, d)[:] = wx[:d]
