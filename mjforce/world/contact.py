"""The tip-surface contact in MuJoCo: friction cone, friction damping, stiffness (scenario keys).

Why sliding with friction chattered (docs/friction-and-errors.md, "Sliding with friction")
--------------------------------------------------------------------
MuJoCo solves contacts as a convex, regularised problem: each constraint row
asks for a reference acceleration aref = -b v - k d r and is met to the
fraction set by its impedance d (its regulariser R = (1 - d) / d * A^, A^ =
MuJoCo's diagonal estimate of the contact-space inverse inertia). A friction
row's reference is a damper, aref_t = -b_f v_t. While the tip slides, the
friction rows cannot meet it (the force is on the cone), and the convex
problem sends the part of the cone's residual it cannot meet into the normal
row: the tip is pushed away from the surface with an acceleration of about
mu b_f |v_t| (the acceleration-level form of the separating velocity
mu |v_t| of Anitescu's convex relaxation of Coulomb friction). The normal row
absorbs what its regulariser allows, R_n f_n = (1 - d) / d A^ f_n; beyond
that the tip lifts off, falls back under the pressing force, hits, and lifts
off again (every 0.2-0.5 ms, the chatter). The ratio

    rho = mu b_f |v_t| / ((1 - d) / d A^ f_n)                 (lift_ratio)

predicts it: the contact holds for rho below about 1 and chatters above
(tests/test_contact_model.py holds MuJoCo to rho <= 0.5 kept, rho >= 4 lost).
With MuJoCo's defaults b_f is the normal row's b = 2 / (d t_c), 1e4 1/s at
the stiffness floor t_c = 2 dt: mu = 0.02 at 2 cm/s and 20 N gives rho ~ 50,
which is why friction as small as 0.02 chattered, and why neither the cone,
impratio nor noslip moved it (none changes b_f with the pyramidal cone, whose
edges mix the normal row's b into friction).

Coulomb's law at the surface (docs/friction-and-errors.md, "The friction law")
--------------------------------------------------------------------
Inside the cone a friction row's force is f_t = -(b_f v_t + a_t) / R_t: a
damper of b_f / R_t N s/m, not a stop. A tangential load F_t below mu f_n is
held only once the tip creeps at

    v_creep = R_t F_t / b_f                                   (creep_speed)

(R_t the friction rows' regulariser), and friction reaches mu f_n only above
that speed. With MuJoCo's impratio = 1 (R_t = R_n) that is 9.6 mm/s at
0.9 mu f_n under 20 N on the paper's arm: most of the paper's path (0-3.5
cm/s) was in the viscous range. MuJoCo's elliptic cone divides the friction
rows' R by ``impratio`` and scales its cone by 1 / sqrt(impratio), so that
the sliding (middle-zone) solution, and with it the lift below, changes only
by 1 + mu^2 / impratio (9 % at mu = 0.3 from impratio 1 to 1000; measured
alike at impratio 1, 100 and 1000): impratio cuts the creep. mjforce's default, 1000, holds 0.9 mu f_n at
0.01 mm/s (0.003 mm/s on the UR5), and a tip pushed past the cone slides
with friction at mu f_n (tests/test_friction_law.py, ``mjforce sweep
friction-law``). A set stiffness (below) makes the normal row's R_n far
larger; MuJoCo's impratio grows by the same factor so that the friction rows
keep the rigid contact's R_t, and the friction law is the same.

The lift of a sliding tip (MuJoCo's elliptic cone, middle zone)
--------------------------------------------------------------------
While the tip slides, the contact is in the cone's middle zone, whose cost
1/2 D_m (N - mu_c T)^2 (N = mu_c jar_n, T = mu |jar_t|, mu_c = mu /
sqrt(impratio), D_m = D_n / (mu_c^2 (1 + mu_c^2)), jar = J a - aref) gives a
normal force f_n = D_n (mu |jar_t| - jar_n) / (1 + mu_c^2). With the tip on
the surface (a_n = 0, a_t = 0, jar_t = b_f v_t) the normal row's reference
must then be aref_n = (1 + mu_c^2) R_n f_n - mu b_f |v_t|: the sliding
friction pushes the tip off with mu b_f |v_t| (the acceleration-level form
of the separating velocity mu |v_t| of Anitescu's convex relaxation of
Coulomb friction), and the penetration shrinks by mu b_f |v_t| / (k d) (k
the normal row's stiffness; measured 0.86 nm per mm/s against 0.84
predicted). It vanishes, and the tip lifts off, at

    rho = mu b_f |v_t| / ((1 + mu_c^2) R_n f_n) = 1,   R_n = (1 - d) / d A^   (lift_ratio)

A^ being MuJoCo's diagonal estimate of the tip's inverse mass, taken at
qpos0 (``body_invweight0``) wherever the contact is. On the paper's arm at 20
N and mjforce's contact that is 0.12 m/s (measured: held at 0.10 m/s, lost at
0.20 m/s; tests/test_contact_model.py). With MuJoCo's defaults b_f is the
normal row's b = 2 / (d t_c), 1e4 1/s at the stiffness floor t_c = 2 dt: mu
= 0.02 at 2 cm/s and 20 N gives rho ~ 50, which is why friction as small as
0.02 chattered, and why neither the cone, impratio nor noslip moved it (none
changes b_f with the pyramidal cone, whose edges mix the normal row's b into
friction).

What mjforce does with friction, by default: an elliptic cone, whose
friction rows take their own reference (``solreffriction``), with b_f = 100
1/s (``contact.friction_damping_per_s``), the contact's impedance d = 0.7
(``contact.impedance``) and impratio 1000 (``contact.impratio``). b_f is how
fast friction stops a coasting tip: inside the cone a friction row drives
the tangential velocity to zero as exp(-b_f t) (b_f = 1 1/s keeps a 5 cm/s
tip coasting at 3.7 cm/s after 0.3 s under a 20 N press). The smaller d
gives the normal row the room to absorb the lift of a stiff friction: (1 -
d) / d is 43 times 0.99's, and rho = 0.17 at mu = 0.3, 2 cm/s and 20 N. The
contact stays rigid: the normal row still meets a d share of its reference
(penetration 1.0e-7 m at 20 N, measured; tests/test_docs.py). A frictionless
contact has no friction rows and keeps the model's impedance (0.99): a
frictionless run is bit-identical to one before these keys existed.

Surface stiffness (``surface.stiffness_N_per_m``): unset, the contact is the
model's rigid one (MuJoCo's stiffness floor, impedance 0.99: 3.3e-9 m of
penetration at 20 N, 1.0e-8 m at 60 N, measured; tests/test_docs.py). Set, it
is a spring-damper of K N/m with damping ratio zeta on the tip's effective normal mass m = 1 / A_nn at the task's start
posture (A_nn = J_n H^-1 J_n^T, exact; it varies along the path, and with it
the dynamic, not the static, behaviour): MuJoCo's blend
a = a0 + beta (aref - a0) is made small (beta = 0.01) so that the constraint
acts as a penalty force, K_mj and B_mj in MuJoCo's direct solref form chosen
so that the static penetration is f / K and the damping is 2 zeta sqrt(K m).
MuJoCo's semi-implicit Euler step of that spring-damper is stable while
2 c A dt + K A dt^2 < 4 at every posture (c = 2 zeta sqrt(K m) the damping, A
the tip's inverse normal mass there): the lightest posture along the plan
(the largest A_nn, 4.8 1/kg on the paper's path against 0.66 at its start,
where the damping was tuned) sets the bound, and stiffer values are refused
with it (``stiffness_limit_N_per_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

CONES = ("elliptic", "pyramidal")
#: MuJoCo's blend of the reference into the acceleration for a set stiffness: small, a penalty force
PENALTY_BLEND = 0.01
#: a set stiffness's margin: MuJoCo's semi-implicit Euler step of the spring-damper is stable
#: while 2 c A dt + K A dt^2 < 4 (c its damping, A the tip's inverse normal mass); mjforce
#: accepts up to STIFFNESS_MARGIN of the 4 (at the start posture, zeta = 1: omega dt = 0.7)
STIFFNESS_MARGIN = 3.29 / 4.0
#: the pair's impedance d when the surface has friction: room in the normal row for the lift
#: mu b_f |v_t| (measured: d = 0.5 breaks down, 0.6-0.8 hold with b_f = 100 1/s)
FRICTION_IMPEDANCE = 0.7
#: the friction rows' regulariser is the rigid normal row's over this: the creep below the cone
#: falls by as much, the lift of a sliding tip moves by 1 + mu^2 / impratio alone (the module's docstring)
DEFAULT_IMPRATIO = 1000.0
#: the largest Coulomb coefficient accepted: dry pairs of real materials stay below about 1.5
#: (rubber on dry glass or concrete ~1-1.5, clean metals in vacuum aside)
MAX_FRICTION = 2.0


@dataclass(frozen=True)
class ContactModel:
    """The tip-surface contact's parameters (scenario keys ``surface.*`` and ``contact.*``).

    Attributes:
        friction: Coulomb coefficient mu (dimensionless); 0 = frictionless (condim 1).
        cone: "elliptic" (friction rows with their own damping) or "pyramidal" (MuJoCo's default).
        impratio: the rigid normal row's regulariser over the friction rows' (elliptic cones), >= 1:
            it divides the creep below the cone (``creep_speed``; the module's docstring).
        noslip_iterations: MuJoCo's no-slip post-solver iterations, 0 = off.
        friction_damping_per_s: b_f, the friction rows' reference damping, 1/s (elliptic cones):
            how fast friction stops the tip (exp(-b_f t)).
        impedance: d of the pair's normal and friction rows (0 < d < 1, dimensionless); None = the
            model's without friction (0.99), FRICTION_IMPEDANCE with friction.
        stiffness_N_per_m: the surface's stiffness K, N/m; None = the model's rigid contact.
        damping_ratio: zeta of the spring-damper when a stiffness is set (dimensionless).
    """

    friction: float = 0.0
    cone: str = "elliptic"
    impratio: float = DEFAULT_IMPRATIO
    noslip_iterations: int = 0
    friction_damping_per_s: float = 100.0
    impedance: float | None = None
    stiffness_N_per_m: float | None = None
    damping_ratio: float = 1.0


def lift_ratio(mu: float, friction_damping_per_s: float, speed_m_s: float, impedance: float,
               inv_mass: float, force_N: float, impratio: float = DEFAULT_IMPRATIO) -> float:  # fmt: skip
    """rho = mu b_f |v_t| / ((1 + mu_c^2) (1 - d) / d A^ f_n), mu_c = mu / sqrt(impratio): the
    friction's push off the surface over what the normal row absorbs (the module's docstring).
    ``inv_mass`` is A^, 1/kg; the contact lifts off at rho = 1."""
    budget = (1.0 + mu * mu / impratio) * (1.0 - impedance) / impedance * inv_mass * force_N
    return mu * friction_damping_per_s * abs(speed_m_s) / budget if budget > 0 else math.inf


def friction_damping(mj: mujoco.MjModel, pair: int) -> float:
    """b_f the pair's friction rows have, 1/s: 2 / (dmax t_c) from its solreffriction and solimp as
    MuJoCo reads them (t_c at least 2 dt, MuJoCo's refsafe)."""
    timeconst = max(float(mj.pair_solreffriction[pair, 0]), 2.0 * mj.opt.timestep)
    return 2.0 / (float(mj.pair_solimp[pair, 1]) * timeconst)


def lift_speed(mj: mujoco.MjModel, pair: int, force_N: float) -> float:
    """The sliding speed at which the pair's elliptic-cone contact lifts off under a press of
    force_N (rho = 1), m/s, from the pair as written (``apply``): its mu, b_f, impedance, A^ and
    MuJoCo's impratio."""
    mu = float(mj.pair_friction[pair, 0])
    d = float(mj.pair_solimp[pair, 1])
    per_speed = lift_ratio(mu, friction_damping(mj, pair), 1.0, d, tip_inv_weight(mj, pair), force_N,
                           float(mj.opt.impratio))  # fmt: skip
    return 1.0 / per_speed if per_speed > 0 else math.inf


def creep_speed(force_N: float, friction_damping_per_s: float, regulariser: float, impratio: float) -> float:
    """v_creep = R_t F_t / b_f, m/s: the speed at which a tangential load F_t inside the cone is
    held, R_t = R_n / impratio (R_n the rigid normal row's, ``rigid_regulariser``)."""
    return regulariser / impratio * abs(force_N) / friction_damping_per_s


def normal_inv_mass(
    mj: mujoco.MjModel, q: np.ndarray, site: int, normal: np.ndarray, d: mujoco.MjData | None = None
) -> float:
    """A_nn = J_n H^-1 J_n^T at posture q, 1/kg: the tip's inverse effective mass along ``normal``
    (``d``: MuJoCo data to compute in, made if not given: making it is most of the cost)."""
    d = mujoco.MjData(mj) if d is None else d
    d.qpos[: len(q)] = q  # the links (an elastic joint's motor, after them, is apart: mjforce.world.elastic)
    mujoco.mj_forward(mj, d)
    H = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, H)  # MuJoCo 4's signature, as mjforce.world.validate uses it
    jac = np.zeros((3, mj.nv))
    mujoco.mj_jacSite(mj, d, jac, None, site)
    n3 = np.zeros(3)
    n3[: len(normal)] = normal
    Jn = n3 @ jac
    return float(Jn @ np.linalg.solve(H, Jn))


def pair_of(mj: mujoco.MjModel, geom_a: int, geom_b: int) -> int:
    """The index of the explicit contact pair between two geoms, or -1."""
    for i in range(mj.npair):
        if {int(mj.pair_geom1[i]), int(mj.pair_geom2[i])} == {geom_a, geom_b}:
            return i
    return -1


def stiffness_limit_N_per_m(
    inv_mass: float, physics_dt_s: float, max_inv_mass: float | None = None, damping_ratio: float = 1.0
) -> float:
    """The stiffest surface a set stiffness may be at this physics step: the largest K with
    2 c A dt + K A dt^2 <= 4 STIFFNESS_MARGIN at A = max_inv_mass (the plan's largest A_nn;
    inv_mass, the start posture's, if None), with c = 2 zeta sqrt(K / inv_mass) (``apply``)."""
    A, dt = inv_mass if max_inv_mass is None else max_inv_mass, physics_dt_s
    # a quadratic in s = sqrt(K): A dt^2 s^2 + 4 zeta A dt / sqrt(inv_mass) s - 4 margin = 0
    a, b, c = A * dt * dt, 4.0 * damping_ratio * A * dt / math.sqrt(inv_mass), -4.0 * STIFFNESS_MARGIN
    s = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return s * s


def tip_inv_weight(mj: mujoco.MjModel, pair: int) -> float:
    """A^, 1/kg: MuJoCo's diagonal estimate of the tip's inverse mass, from which it makes the pair's
    regulariser (``body_invweight0`` of the tip's body, taken at qpos0 whatever the posture). The
    tip's is the pair's moving geom: MuJoCo may order a pair's geoms either way (the other is the
    world's, or a freeform surface's proxy on a mocap body: no inverse weight)."""
    bodies = (int(mj.geom_bodyid[mj.pair_geom1[pair]]), int(mj.geom_bodyid[mj.pair_geom2[pair]]))
    return float(max(mj.body_invweight0[b, 0] for b in bodies))


def rigid_regulariser(mj: mujoco.MjModel, pair: int, impedance: float) -> float:
    """R_n = (1 - d) / d A^ of the rigid contact's normal row, m/s^2 per N (``tip_inv_weight``)."""
    return (1.0 - impedance) / impedance * tip_inv_weight(mj, pair)


def apply(mj: mujoco.MjModel, pair: int, cm: ContactModel, inv_mass: float | None = None) -> None:
    """Write the contact model into a compiled model: options, the pair's normal row (its impedance,
    and for a set stiffness its spring; ``inv_mass`` = A_nn at the start posture, then needed), then
    its friction rows from the normal row as written (their damping from its solimp, MuJoCo's
    impratio so that their regulariser is the rigid contact's R_n / ``cm.impratio`` either way).
    The pair's condim (1 frictionless, 3 with friction) is the model's (set before compiling)."""
    mj.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cm.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    mj.opt.impratio = cm.impratio
    mj.opt.noslip_iterations = cm.noslip_iterations
    impedance = cm.impedance if cm.impedance is not None else FRICTION_IMPEDANCE if cm.friction > 0 else None
    if impedance is not None:
        mj.pair_solimp[pair, :2] = [impedance, impedance]
    if cm.stiffness_N_per_m is not None:
        if inv_mass is None:
            raise ValueError("a set stiffness needs the tip's inverse effective mass")
        rigid = rigid_regulariser(mj, pair, float(mj.pair_solimp[pair, 1]))
        _spring(mj, pair, cm, inv_mass)
        # the friction rows' R is MuJoCo's R_n / impratio: the spring's R_n is far larger than the
        # rigid row's, so impratio grows by their ratio and friction keeps the rigid contact's law
        mj.opt.impratio = cm.impratio * rigid_regulariser(mj, pair, float(mj.pair_solimp[pair, 1])) / rigid
    dmax = float(mj.pair_solimp[pair, 1])
    # time-constant form, damping ratio 1: b = 2 / (dmax t_c) = b_f (the stiffness is unused in friction rows);
    # from the normal row's solimp as written (a set stiffness rewrites it)
    mj.pair_solreffriction[pair] = [2.0 / (dmax * cm.friction_damping_per_s), 1.0]


def _spring(mj: mujoco.MjModel, pair: int, cm: ContactModel, inv_mass: float) -> None:
    """The normal row as a spring-damper of ``cm.stiffness_N_per_m`` (the module's docstring)."""
    K, A = cm.stiffness_N_per_m, inv_mass
    A_hat = tip_inv_weight(mj, pair)  # MuJoCo's diagonal estimate for the row's R
    beta = PENALTY_BLEND
    R = A * (1.0 - beta) / beta  # so that A / (A + R) = beta
    d = A_hat / (A_hat + R)  # (1 - d) / d * A_hat = R
    K_mj = (1.0 - beta) * A * K / (beta * d)  # static: beta d K_mj r = (1 - beta) A f, so r = f / K
    B_mj = A * 2.0 * cm.damping_ratio * math.sqrt(K / A) / beta
    mj.pair_solimp[pair, :2] = [d, d]
    mj.pair_solref[pair] = [-K_mj * d * d, -B_mj * d]  # MuJoCo: K = -solref[0] / d^2, B = -solref[1] / d
