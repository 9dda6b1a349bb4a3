"""The force loop along the normal as a linear sampled model: what the force-bandwidth study draws.

The tip at rest on the surface, pushed along the normal: its effective mass with the tangent
free at the force loop's frequencies (above the tangential loop's), m = 1 / (n^T J H^-1 J^T n)
at the posture (the mass with the tangent held, n^T (J H^-1 J^T)^-1 n, 2.77 kg against 1.52 on
the study's posture, predicts parallel's bandwidth at 49 / 88 Hz where 76 / 155 are measured at
3e4 / 1e5 N/m); the joints' viscous damping and the joint-space laws' gains (hybrid, admittance)
are mapped through J^+ n, the joints' motion of a tip moving along the normal only (the model's
other simplification: the hybrid law's bandwidth is its worst prediction), d_j = n^T J^+T D J^+ n;
on the surface's spring K and damper c = 2 zeta sqrt(K m_0) (mjforce.world.contact: m_0 the
tip's mass at the plan's start, where the damper is tuned). With x the penetration (m) and u
the law's push into the surface (N):

    m x'' = u - K x - (c + d_j) x',        f = K x + c x'                 (the contact force)

sampled at the control period T: the law reads f, x and x' at t_k (the true velocity: the
model is the law's loop with ideal sensing) and its push is held over [t_k, t_k+1), the loop's
zero-order hold, the plant integrated exactly over it (matrix exponential). Each law along the
normal (controllers/*.py; I += (f_d - f) T with the current sample, as the laws do):

    hybrid           u = f_d - kFi / |J_phi|^2 int (f - f_d) - k_p x - k_v x'   (eq. 29; the projected
                         position integral left out; k_p, k_v: Kp and Kv seen along the normal)
    explicit-force   u = f_c - D_n x',           f_c = f_d + kP_f (f_d - f) + kI_f I
    parallel         u = f_c - K_x x - D_x x'
    osc-hybrid       u = f_c - Lambda_nn Dn x',  Lambda_nn = n^T (J H^-1 J^T)^-1 n
    impedance        u = K_n (f_d / K_n + k_a I - x) - D_n x'
    admittance       u = f_d - k_n s_a - k_p x - k_v x' - k_w s_a' (no f_d without its feedforward),
                     M_a s_a'' + D_a s_a' + K_a s_a = f - f_d  (every period, backward Euler in s_a'
                     as the law; k_n, k_w: the inner loop's stiffness and damping along its
                     reference's motion)

The closed loop is X_k+1 = A X_k + B f_d,k, f_k = C X_k. Its frequency response from the desired
to the true force at z = exp(i 2 pi f T), its -3 dB bandwidth, and whether it is stable (every
eigenvalue of A inside the unit circle) are what a study point predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import expm

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation

#: the laws the model knows (controller names)
LAWS = ("hybrid", "explicit-force", "parallel", "osc-hybrid", "impedance", "admittance")
#: state: penetration x (m), its rate (m/s), the force integral I (N s), the admittance's s_a (m), s_a' (m/s)
N_STATE = 5


@dataclass(frozen=True)
class Posture:
    """The tip along the normal at one posture (SI): mass, joint damping, the law's gains there."""

    mass_kg: float
    start_mass_kg: float
    joint_damping_N_s_m: float
    dt_s: float
    law: str
    gains: dict[str, float]


def _along(v: np.ndarray, M: np.ndarray, w: np.ndarray) -> float:
    return float(v @ M @ w)


def posture(sim: Simulation, q: np.ndarray | None = None) -> Posture:
    """The plant and the law's gains along the normal at q (default: the plan's end, at rest)."""
    from mjforce.scenario.build import plan_inv_masses

    law = _law_name(sim)
    if law not in LAWS:
        raise ValueError(f"no linear force-loop model for the controller {law!r}; known: {', '.join(LAWS)}")
    dyn, d = sim.robot.dynamics, sim.dim
    q = sim.task.reference(sim.task.tf).qd if q is None else q
    J = dyn.tip_jacobian(q)[:d]
    H = dyn.mass_matrix(q)
    n = sim.surface.normal(dyn.tip_position(q)[:d])
    Jpinv = np.linalg.pinv(J)  # J^+: the joints' motion of a tip moving along the normal only
    a = Jpinv @ n  # rad/m
    A_nn = float(n @ J @ np.linalg.solve(H, J.T) @ n)
    start_A, _ = plan_inv_masses(sim.robot, sim.surface, sim.task)
    damping = np.asarray(sim.robot.mj.dof_damping[: sim.robot.n], dtype=float)
    c, gains = sim.controller.config, {}
    if law == "hybrid":
        Jphi = J.T @ n
        gains = {"kF": c.kFi / float(Jphi @ Jphi), "k_p": _along(a, np.diag(np.broadcast_to(c.Kp, (sim.robot.n,))), a),
                 "k_v": _along(a, np.diag(np.broadcast_to(c.Kv, (sim.robot.n,))), a)}  # fmt: skip
    elif law in ("explicit-force", "parallel", "osc-hybrid"):
        gains = {"kP": c.kP_f, "kI": c.kI_f, "K": c.K_x if law == "parallel" else 0.0}
        if law == "explicit-force":
            gains["D"] = c.D_n
        elif law == "parallel":
            gains["D"] = c.D_x
        else:
            Lam = np.linalg.inv(J @ np.linalg.solve(H, J.T))
            gains["D"] = float(n @ Lam @ n) * c.Dn
    elif law == "impedance":
        gains = {"K": c.K_n, "D": c.D_n, "k_a": c.k_a}
    else:  # admittance: its reference moves the joints by w s_a (controllers/admittance.py)
        Kp = np.broadcast_to(np.asarray(c.Kp, dtype=float), (sim.robot.n,))
        Kv = np.broadcast_to(np.asarray(c.Kv, dtype=float), (sim.robot.n,))
        k_n = 1.0 / float((J.T @ n) @ ((J.T @ n) / Kp))
        w = k_n * (J.T @ n) / Kp
        gains = {"k_n": k_n, "k_p": _along(a, np.diag(Kp), a), "k_v": _along(a, np.diag(Kv), a),
                 "k_w": float(a @ (Kv * w)), "M_a": c.M_a, "D_a": c.D_a, "K_a": c.K_a,
                 "every": float(max(1, round(c.outer_period_s / sim.config.control_dt_s))),
                 "ff": float(c.feedforward)}  # fmt: skip
    return Posture(1.0 / A_nn, 1.0 / start_A, _along(a, np.diag(damping), a), sim.config.control_dt_s, law, gains)


def _law_name(sim: Simulation) -> str:
    from mjforce.plugins import registry

    cls = type(sim.controller)
    return next((n for n in registry.names(registry.CONTROLLERS) if registry.load(registry.CONTROLLERS, n) is cls), "")


def loop(p: Posture, stiffness_N_m: float, damping_ratio: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the sampled closed loop on a surface of this stiffness (module docstring)."""
    K, T, g = stiffness_N_m, p.dt_s, p.gains
    if p.law == "admittance" and g["every"] != 1:
        raise ValueError("the linear model takes the admittance at every control period (outer_period_s = 0)")
    c = 2.0 * damping_ratio * math.sqrt(K * p.start_mass_kg)
    Ac = np.array([[0.0, 1.0], [-K / p.mass_kg, -(c + p.joint_damping_N_s_m) / p.mass_kg]])
    Bc = np.array([0.0, 1.0 / p.mass_kg])
    M = np.zeros((3, 3))  # the zero-order hold's exact discretisation
    M[:2, :2], M[:2, 2] = Ac * T, Bc * T
    E = expm(M)
    Phi, Gam = E[:2, :2], E[:2, 2]

    def step(X: np.ndarray, f_d: float) -> np.ndarray:
        x, v, integral, s, sdot = X
        f = K * x + c * v
        integral = integral + (f_d - f) * T
        if p.law == "hybrid":
            u = f_d + g["kF"] * integral - g["k_p"] * x - g["k_v"] * v  # int (f - f_d) = -I
        elif p.law in ("explicit-force", "parallel", "osc-hybrid"):
            u = f_d + g["kP"] * (f_d - f) + g["kI"] * integral - g["K"] * x - g["D"] * v
        elif p.law == "impedance":
            u = g["K"] * (f_d / g["K"] + g["k_a"] * integral - x) - g["D"] * v
        else:  # admittance (every outer period; one control period here, as the study's built-ins)
            Ta = g["every"] * T
            if g["M_a"] > 0:  # backward Euler in the rate, as the law
                sdot = (sdot + (f - f_d - g["K_a"] * s) * Ta / g["M_a"]) / (1.0 + Ta * g["D_a"] / g["M_a"])
            else:
                sdot = (f - f_d - g["K_a"] * s) / g["D_a"]
            s = s + sdot * Ta
            u = g["ff"] * f_d - g["k_n"] * s - g["k_p"] * x - g["k_v"] * v - g["k_w"] * sdot
        xv = Phi @ np.array([x, v]) + Gam * u
        return np.array([xv[0], xv[1], integral, s, sdot])

    used = [0, 1, 3, 4] if p.law == "admittance" else [0, 1, 2]  # the law's states (no idle one at 1)
    eye = np.eye(N_STATE)
    A = np.column_stack([step(eye[i], 0.0)[used] for i in used])
    B = step(np.zeros(N_STATE), 1.0)[used]
    C = np.array([K, c, 0.0, 0.0, 0.0])[used]
    return A, B, C


def response(A: np.ndarray, B: np.ndarray, C: np.ndarray, freqs_Hz: np.ndarray, dt_s: float) -> np.ndarray:
    """The complex response from f_d to f at each frequency (the sampled force, as the metrics)."""
    out = np.empty(len(freqs_Hz), dtype=complex)
    eye = np.eye(len(B))
    for i, f in enumerate(freqs_Hz):
        z = np.exp(2j * np.pi * f * dt_s)
        out[i] = C @ np.linalg.solve(z * eye - A, B)
    return out


def stable(A: np.ndarray) -> bool:
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def bandwidth_Hz(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt_s: float, f_max_Hz: float) -> float | None:
    """Where the gain first falls below 1/sqrt(2), up to f_max_Hz (None: not below it there, or
    the loop unstable)."""
    if not stable(A):
        return None
    freqs = np.geomspace(0.01, f_max_Hz, 600)
    gain = np.abs(response(A, B, C, freqs, dt_s))
    below = np.nonzero(gain < 1.0 / math.sqrt(2.0))[0]
    if len(below) == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(freqs[0])
    lo, hi = gain[i - 1] - 1 / math.sqrt(2), gain[i] - 1 / math.sqrt(2)
    t = lo / (lo - hi)
    return float(math.exp(math.log(freqs[i - 1]) + t * (math.log(freqs[i]) - math.log(freqs[i - 1]))))


def unstable_band_N_m(
    p: Posture, damping_ratio: float = 1.0, lo: float = 1e2, hi: float = 1e10
) -> tuple[float, float] | None:
    """The first range of stiffness over [lo, hi] where the loop is unstable, its ends bisected in
    log K (hi if it stays unstable to there), or None where it is stable throughout."""
    ks = np.geomspace(lo, hi, 281)
    ok = [stable(loop(p, k, damping_ratio)[0]) for k in ks]
    if all(ok):
        return None
    i = ok.index(False)
    j = next((m for m in range(i, len(ks)) if ok[m]), None)

    def edge(a: float, b: float, a_stable: bool) -> float:
        for _ in range(40):
            mid = math.sqrt(a * b)
            if stable(loop(p, mid, damping_ratio)[0]) == a_stable:
                a = mid
            else:
                b = mid
        return math.sqrt(a * b)

    start = float(ks[0]) if i == 0 else edge(float(ks[i - 1]), float(ks[i]), True)
    end = float(ks[-1]) if j is None else edge(float(ks[j - 1]), float(ks[j]), False)
    return start, end
