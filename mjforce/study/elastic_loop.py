"""The hybrid law's joint loop on elastic joints, linearised and sampled: where it is unstable.

The truth's flexible joints (``mjforce.world.elastic``: Spong's reduced model) about a
posture q* of the plan, the tip pressed on the frictionless surface, whose contact is MuJoCo's
soft one along the normal: a spring k_c and damper b_c on the tip's penetration J_phi q
(eq. 30's row), in MuJoCo's units of acceleration (its solref and solimp: ``contact_spring``),
made forces by the tip's effective normal mass 1 / A_nn:

    H q''     = K (theta - q) + D (theta' - q') - D_l q' - J_phi^T (k_c J_phi q + b_c J_phi q') / A_nn
    J theta'' = tau - K (theta - q) - D (theta' - q')

H frozen at q*, K, D, J the joints' stiffness, spring damping and rotor inertia, D_l the links'
viscous friction. (With the contact held rigid instead, the motors' push along the normal is an
undamped spring on a held link; MuJoCo's contact damps it, and at the spring's frequencies,
hundreds of hertz, it is not rigid.) The law is eq. (29)'s joint loop, tau = -Kp y - Kv v, computed from the
encoders' angle y (theta on the motor side, q on the link side) and held over the control
period T (zero-order hold, applied from the sample it was computed at, as the loop does), with
v one of three velocities: the ideal derivative of y; its backward difference (y_k - y_(k-1)) / T;
or the GPI observer's q^_2 (eqs. 12-17, each joint's exact step as the estimator takes it:
``estimators.gpi.discretize``), whose model is the rigid arm, H q'' = tau - D q' + z, driven by
the torque and by y as if y were the link's angle.
The loop is stable when every eigenvalue of its one-period map lies inside the unit circle
(up to MARGINAL, for numbers' sake).

Left out, as slow beside the modes that set the boundary: the position integral (its pole
Ki / Kp ~ 1 1/s), the force integral (kFi / (J_phi J_phi^T), 2-7 1/s on the paper's path), and
gravity (its constant part sets the springs' static deflection; its gradient dg/dq, a stiffness
of the order of the links' weight times their reach, tens of N m/rad, is small beside Kp and K);
left out as nonlinear: the joints' Coulomb friction and Levant's sliding modes (the Levant
scheme has no linear model here: where it fails on the stable side of the backward difference's
line, its L is below what the motor's motion asks of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from scipy.linalg import expm

from mjforce.world.contact import pair_of

if TYPE_CHECKING:
    from mjforce.engine.simulation import Simulation
    from mjforce.study.study import Study

#: the velocities the law may be given (the module's docstring)
VELOCITIES = ("ideal", "difference", "gpi")
#: each one's name on the figures
VELOCITY_LABELS = {"ideal": "ideal velocity", "difference": "backward difference", "gpi": "GPI observer"}
STIFFNESS_KEY = "actuators.joint_stiffness_Nm_per_rad"
#: |z| up to 1 + MARGINAL counts as stable (the module's docstring)
MARGINAL = 1e-6


@dataclass(frozen=True)
class Plant:
    """The linear elastic arm at one posture (SI): the link inertia H (n x n), the constraint
    row J_phi (n), the contact's spring k_c (1/s^2) and damper b_c (1/s) with the tip's inverse
    normal mass A_nn (1/kg), and per joint K, D, J, D_l."""

    H: np.ndarray
    Jphi: np.ndarray
    k_c: float
    b_c: float
    A_nn: float
    K: np.ndarray
    D: np.ndarray
    J: np.ndarray
    D_link: np.ndarray

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of x' = A x + B tau, x = [q, theta, q', theta'] (deviations)."""
        n = len(self.K)
        K, D, Dl = np.diag(self.K), np.diag(self.D), np.diag(self.D_link)
        contact = np.outer(self.Jphi, self.Jphi) / self.A_nn
        Kx = np.block([[K + self.k_c * contact, -K], [-K, K]])
        Dx = np.block([[D + Dl + self.b_c * contact, -D], [-D, D]])
        Mx = np.block([[self.H, np.zeros((n, n))], [np.zeros((n, n)), np.diag(self.J)]])
        Minv = np.linalg.inv(Mx)
        A = np.block([[np.zeros((2 * n, 2 * n)), np.eye(2 * n)], [-Minv @ Kx, -Minv @ Dx]])
        B = np.vstack([np.zeros((2 * n, n)), Minv @ np.vstack([np.zeros((n, n)), np.eye(n)])])
        return A, B

    def encoder(self, motor_side: bool) -> tuple[np.ndarray, np.ndarray]:
        """(C, C_v): the encoders' angle y = C x and its derivative C_v x."""
        n = len(self.K)
        pos = np.hstack([np.zeros((n, n)), np.eye(n)]) if motor_side else np.hstack([np.eye(n), np.zeros((n, n))])
        zero = np.zeros_like(pos)
        return np.hstack([pos, zero]), np.hstack([zero, pos])


def one_period(plant: Plant, Kp: np.ndarray, Kv: np.ndarray, dt: float, motor_side: bool, velocity: str,
               observer: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
    """The closed loop's map over one control period (the module's docstring); ``observer``:
    GPI's gains (n x m, ``estimators.gpi.observer_gains``) and its model's joint damping (n),
    for velocity "gpi"."""
    A, B = plant.continuous()
    s, n = A.shape[0], B.shape[1]
    E = expm(np.block([[A, B], [np.zeros((n, s + n))]]) * dt)
    Phi, Gam = E[:s, :s], E[:s, s:]
    C, Cv = plant.encoder(motor_side)
    Kp, Kv = np.diag(Kp), np.diag(Kv)
    if velocity == "ideal":
        return Phi - Gam @ (Kp @ C + Kv @ Cv)
    if velocity == "difference":  # [x, y_(k-1)]: tau = -Kp C x - Kv (C x - y_(k-1)) / T
        G = Kp @ C + Kv @ C / dt
        top = np.hstack([Phi - Gam @ G, Gam @ Kv / dt])
        return np.vstack([top, np.hstack([C, np.zeros((n, n))])])
    if observer is None:
        raise ValueError("velocity 'gpi' needs the observer's gains")
    from mjforce.estimators.gpi import discretize

    gains, D_model = observer
    m = gains.shape[1]
    size = s + n * m
    X = np.eye(size)
    qhat2 = np.zeros((n, size))
    for j in range(n):
        qhat2[j, s + j * m + 1] = 1.0
    tau = -Kp @ C @ X[:s] - Kv @ qhat2  # rows over X = [x, each joint's (q^_1, q^_2, z^_1 ..)]
    M = np.zeros((size, size))
    M[:s] = Phi @ X[:s] + Gam @ tau
    y, y_next = C @ X[:s], C @ M[:s]
    u = np.linalg.solve(plant.H, tau - np.diag(D_model) @ qhat2)  # eq. (13)'s model term
    for j in range(n):
        Ph, g_u, g_prev, g_q = discretize(gains[j], dt)
        rows = slice(s + j * m, s + (j + 1) * m)
        M[rows] = Ph @ X[rows] + np.outer(g_u, u[j]) + np.outer(g_prev, y[j]) + np.outer(g_q, y_next[j])
    return M


def radius(plant: Plant, Kp: np.ndarray, Kv: np.ndarray, dt: float, motor_side: bool, velocity: str,
           observer: tuple[np.ndarray, np.ndarray] | None = None) -> float:  # fmt: skip
    """The spectral radius of the one-period map: <= 1 + MARGINAL stable."""
    M = one_period(plant, Kp, Kv, dt, motor_side, velocity, observer)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def plants(sim: Simulation, stiffness: float | None = None, step_s: float = 1.0) -> list[Plant]:
    """The built scenario's linear elastic arm at postures along its plan (one every step_s
    over the metrics' window), with every joint's stiffness set to ``stiffness`` if given (its
    damping as the scenario gives it: the same, or the same ratio)."""
    ej = sim.config.elastic
    if ej is None:
        raise ValueError("the elastic-joint prediction needs elastic joints (actuators.joint_stiffness_Nm_per_rad)")
    dyn, surf, n, mj = sim.robot.dynamics, sim.surface, sim.robot.n, sim.robot.mj
    if stiffness is not None:
        ej = ej.with_stiffness((float(stiffness),) * n)
    K = np.asarray(ej.stiffness_Nm_per_rad)
    damping = mj.dof_damping[:n]
    D_link = np.asarray(damping[:, 0] if np.ndim(damping) == 2 else damping, dtype=float)
    k_c, b_c = contact_spring(mj, pair_of(mj, sim.robot.surface_geom, sim.robot.tip_geom))
    out = []
    cfg = sim.config
    for q in sim.task.table(np.arange(cfg.t_eval_s, cfg.duration_s + 1e-9, step_s)).qd:
        x = dyn.tip_position(q)[: surf.dim]
        Jphi = dyn.tip_jacobian(q)[: surf.dim].T @ surf.normal(x)
        H = dyn.mass_matrix(q)
        out.append(Plant(H, Jphi, k_c, b_c, float(Jphi @ np.linalg.solve(H, Jphi)), K,
                         np.asarray(ej.damping_Nms_per_rad), np.asarray(ej.rotor_inertia_kg_m2), D_link))  # fmt: skip
    return out


def contact_spring(mj: mujoco.MjModel, pair: int) -> tuple[float, float]:
    """The tip-surface pair's effective spring d k (1/s^2) and damper d b (1/s) at full depth,
    from its solref and solimp: MuJoCo's soft constraint follows a + d (b v + k r) = (1 - d) a_0,
    b = 2 / (d_max timeconst), k = d / (d_max^2 timeconst^2 dampratio^2) for (timeconst,
    dampratio) > 0, b = -solref[1] / d_max, k = -solref[0] d / d_max^2 for (-stiffness, -damping).
    The (1 - d) a_0 part (1 % of the unconstrained acceleration at the built-ins' d = 0.99) is left out."""
    ref, d = mj.pair_solref[pair], float(mj.pair_solimp[pair, 1])  # d_max: the impedance at full depth
    if ref[0] > 0:
        k, b = d / (d * d * ref[0] ** 2 * ref[1] ** 2), 2.0 / (d * ref[0])
    else:
        k, b = -float(ref[0]) * d / (d * d), -float(ref[1]) / d
    return d * k, d * b


def gains(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """The joint loop's Kp and Kv as the run's law applies them (a damping limit's scaling in);
    ValueError for a law without them."""
    c = sim.controller
    if not (hasattr(c, "Kp") and hasattr(c, "Kv")):
        raise ValueError(f"the elastic-joint prediction is for a joint-space law (hybrid), not {type(c).__name__}")
    n = sim.robot.n
    return np.broadcast_to(np.asarray(c.Kp, dtype=float), (n,)), np.broadcast_to(np.asarray(c.Kv, dtype=float), (n,))


def observer_of(sim: Simulation) -> tuple[np.ndarray, np.ndarray] | None:
    """The run's GPI observer's gains and its model's joint damping, or None for another estimator."""
    from mjforce.estimators.gpi import GPIConfig, observer_gains

    config = sim.estimator.config
    if not isinstance(config, GPIConfig):
        return None
    return observer_gains(config, sim.robot.n), np.diag(sim.robot.dynamics.D).astype(float)


def worst_radius(sim: Simulation, stiffness: float, velocity: str, postures: list[Plant] | None = None) -> float:
    """The largest spectral radius over the plan's postures at this stiffness."""
    Kp, Kv = gains(sim)
    cfg = sim.config
    motor = cfg.elastic is not None and cfg.elastic.motor_encoders
    ps = plants(sim, stiffness) if postures is None else postures
    obs = observer_of(sim)
    return max(radius(p, Kp, Kv, cfg.control_dt_s, motor, velocity, obs) for p in ps)


def boundaries(K: np.ndarray, r: np.ndarray) -> list[tuple[float, bool]]:
    """Where r crosses 1 + MARGINAL along K (log-linear between samples), and whether the loop
    is stable above that K."""
    out, level = [], 1.0 + MARGINAL
    for i in range(1, len(K)):
        if (r[i - 1] <= level) != (r[i] <= level):
            a, b = math.log(K[i - 1]), math.log(K[i])
            out.append((float(math.exp(a + (level - r[i - 1]) * (b - a) / (r[i] - r[i - 1]))), bool(r[i] <= level)))
    return out


def study_theory(study: Study, rows: list[dict], fine: int = 40) -> tuple[list[dict], dict[str, dict[str, Any]]]:
    """For a study over the joint stiffness (one value for every joint) and one other axis (the
    control period), per scenario: the K where the loop is predicted unstable for each velocity
    (the lowest and highest such K on a grid from half the smallest to twice the largest), beside
    the points that failed. Returns (the rows of theory.csv, each scenario's overlay)."""
    from mjforce.engine.metrics import failed_or_lost
    from mjforce.scenario.build import build

    Ks = sorted({float(np.atleast_1d(p.values[STIFFNESS_KEY])[0]) for p in study.points})
    grid = np.geomspace(Ks[0] / 2, Ks[-1] * 2, fine)
    others = [a.key for a in study.axes if a.key not in (STIFFNESS_KEY, "scenario") and len(a.values) > 1]
    other = others[0] if len(others) == 1 else None
    table: list[dict] = []
    overlays: dict[str, dict[str, Any]] = {}
    cases = sorted({(p.values.get("scenario"), p.values.get(other)) for p in study.points}, key=str)
    for name, value in cases:
        point = next(p for p in study.points if p.values.get("scenario") == name and p.values.get(other) == value)
        sim = build(point.scenario)
        row: dict[str, Any] = {"case": " ".join(f"{v}" for v in (name, value) if v is not None) or "all points"}
        if name is not None:
            row["scenario"] = name
        if other:
            row[other] = value
        lines = overlays.setdefault(str(name), {"axis": STIFFNESS_KEY, "lines": {}})["lines"]
        for velocity in VELOCITIES:
            if velocity == "gpi" and observer_of(sim) is None:
                continue
            r = np.array([worst_radius(sim, K, velocity) for K in grid])
            cross = boundaries(grid, r)
            unstable = [float(K) for K, ri in zip(grid, r, strict=True) if ri > 1.0 + MARGINAL]
            row[f"predicted_unstable_K_{velocity}"] = (f"{min(unstable):.3g}-{max(unstable):.3g}" if unstable
                                                       else "none")  # fmt: skip
            for k, stable_above in cross:
                edge = "stable" if stable_above else "unstable"
                lines.setdefault(f"predicted, {VELOCITY_LABELS[velocity]}: {edge} above", {})[value] = k
        mine = [r for r in rows if r.get("scenario", name) == name and (other is None or r.get(other) == value)]
        bad = sorted(float(np.atleast_1d(r[STIFFNESS_KEY])[0]) for r in mine if failed_or_lost(r))
        row["simulated_failed_K"] = ", ".join(f"{k:.3g}" for k in bad) or "none"
        table.append(row)
    return table, overlays
