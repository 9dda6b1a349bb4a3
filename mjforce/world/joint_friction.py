"""The truth's joint friction laws: what MuJoCo's joints do, beyond the plugins' Coulomb + viscous model.

The plugins' model (Pinocchio's ``damping`` and ``friction``, eq. 1 of the paper) is always
Coulomb + viscous, tau_F = Fc sign(qdot) + c qdot; the truth's law is the scenario's
``model.joint_friction_law``, so any other law is a model error. Per joint, with the
Coulomb level Fc (``model.joint_coulomb``, the model's frictionloss) and the viscous c
(``model.joint_damping``, the model's damping, MuJoCo's implicit joint damping in every law):

- ``coulomb`` (the default, the paper's eq. 1): MuJoCo's frictionloss Fc, a constraint that
  sticks below Fc (5e-7 rad/s at 0.5 Fc), and its damping c. Nothing is applied.
- ``stribeck``: a static level Fs (``model.joint_static_friction``) that falls to Fc with the
  speed, g(v) = Fc + (Fs - Fc) exp(-(v / v_s)^2) (v_s ``model.joint_stribeck_velocity_rad_s``),
  friction g(v) sign(v) + c v. MuJoCo's frictionloss becomes Fs (the joint sticks below it,
  so the breakaway torque is Fs) and (Fs - g(v)) sign(v) is applied along the motion, which
  vanishes as the joint stops.
- ``lugre`` (Canudas de Wit, Olsson, Astrom, Lischinsky, IEEE TAC 1995): a bristle deflection
  z with dz/dt = v - sigma0 |v| z / g(v), friction sigma0 z + sigma1 dz/dt + c v
  (sigma0 ``model.joint_bristle_stiffness``, sigma1 ``model.joint_bristle_damping``), whose
  steady state is the Stribeck curve; below breakaway the joint deflects elastically by about
  tau / sigma0 (presliding) and comes to rest. No frictionloss: the bristles hold the joint.
- ``sigmoid`` (Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, IEEE RA-L 2019, identified on
  the Franka Panda): tau_F = phi1 / (1 + exp(-phi2 (v + phi3))) - phi1 / (1 + exp(-phi2 phi3))
  (phi1 ``model.joint_sigmoid_amplitude`` N m, phi2 ``model.joint_sigmoid_steepness_s_per_rad``,
  phi3 ``model.joint_sigmoid_offset_rad_s``), plus c v. Smooth, so it does not stick, and
  offset, so it is not odd in v: phi1 is its whole swing, the friction levels off near
  +-phi1 / 2, unevenly (the Panda's joint 2: +0.385 and -0.487 N m). The Panda's published
  values are ``PANDA_SIGMOID``.

Integration (our choice). The applied part is a generalised force in MuJoCo's
``qfrc_applied`` (the motors use ``ctrl``), computed from the joint velocity at the start of
each physics step on both loop paths (``step``, compiled, also called from Python). LuGre's z
is first integrated over the step exactly for the velocity (and alpha) held: z <- z_ss +
(z - z_ss) exp(-a h), a = alpha sigma0 |v| / g(v), z_ss = v / a, stable at any speed (explicit
Euler is not once a h > 2, which sigma0 = 3000 N m/rad, g = 0.2 N m and h = 0.1 ms reach above
1.3 rad/s), and clamped at g / sigma0, which alpha frozen over a step could pass. The force is
then sigma0 z + sigma1 dz/dt from z as the step leaves it, dz/dt the step's mean: with MuJoCo's
semi-implicit Euler the bristle spring is stable for omega h = sqrt(sigma0 / I) h < 2 at any
sigma1 (I the joint's effective inertia 1 / (H^-1)_jj). ``check`` keeps omega h, sigma1 h / I
and the slopes of the Stribeck and sigmoid terms times h / I (applied explicitly too) below
``EXPLICIT_LIMIT``.

Defaults where a law's parameters are not given (our choice, stated in docs/friction-and-errors.md):
Fs = 1.5 Fc (Canudas de Wit et al.'s example), v_s = 0.02 rad/s, sigma0 = Fs / 1e-4 rad (a
presliding range of 0.1 mrad at breakaway, the order of a harmonic drive's), sigma1 =
sqrt(sigma0 I) at the start posture (the bristles' own damping ratio 0.5, as in the 1995
example; the viscous c adds (c / 2) / sqrt(sigma0 I) to it).
The sigmoid law's default is the Panda's identification mapped onto the robot's joints by their
role (``PANDA_JOINTS``: the planar arm's shoulder and elbow are the Panda's joints 2 and 4, the
UR5's six the Panda's 1, 2, 4, 5, 6, 7, leaving out its upper-arm roll 3): another robot's law,
not the robot's own, which is what a model error is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from mjforce.compiled.kernel import jit

LAWS = ("coulomb", "stribeck", "lugre", "sigmoid")
COULOMB, STRIBECK, LUGRE, SIGMOID = range(4)
#: Fs / Fc, v_s (rad/s) and the presliding range at breakaway (rad) where the scenario gives none
DEFAULT_STATIC_RATIO = 1.5
DEFAULT_STRIBECK_VELOCITY_RAD_S = 0.02
DEFAULT_PRESLIDING_RAD = 1e-4
#: the explicit forces' bound: omega h, sigma1 h / I and a slope's h / I each at most this
EXPLICIT_LIMIT = 0.5
#: the Stribeck term's steepest slope, in units of (Fs - Fc) / v_s: max of 2 x exp(-x^2), sqrt(2 / e)
STRIBECK_SLOPE = math.sqrt(2.0 / math.e)
#: the Franka Panda's identified sigmoid law, joints 1-7 (Gaz et al. 2019): phi1 N m, phi2 s/rad, phi3 rad/s
PANDA_SIGMOID = {
    "amplitude": (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489),
    "steepness": (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336),
    "offset": (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526),
}
#: LuGre's elastic presliding up to this share of the steady deflection g / sigma0 (Dupont et al. 2002)
DEFAULT_ELASTIC_RATIO = 0.7
#: the Panda joints (1-based) whose sigmoid law a robot with this many joints takes by default
PANDA_JOINTS = {2: (2, 4), 6: (1, 2, 4, 5, 6, 7), 7: (1, 2, 3, 4, 5, 6, 7)}
#: the per-joint values in ``params``, after [law, n, h]
PER_JOINT = 9  # Fc, Fs, v_s, sigma0, sigma1, phi1, phi2, phi3, r


@dataclass(frozen=True)
class JointFriction:
    """A robot's joint friction law in the truth (the module's docstring), per joint, SI.

    Attributes:
        law: one of ``LAWS``.
        coulomb_Nm: Fc, the Coulomb level (the model's frictionloss).
        static_Nm: Fs, the static level (stribeck, lugre).
        stribeck_velocity_rad_s: v_s (stribeck, lugre).
        bristle_stiffness_Nm_per_rad: sigma0 (lugre).
        bristle_damping_Nms_per_rad: sigma1 (lugre).
        elastic_ratio: r, the elastic share of the bristles' deflection (lugre; 0: the 1995 model).
        sigmoid_amplitude_Nm, sigmoid_steepness_s_per_rad, sigmoid_offset_rad_s: phi1, phi2, phi3 (sigmoid).
    """

    law: str = "coulomb"
    coulomb_Nm: tuple[float, ...] = ()
    static_Nm: tuple[float, ...] = ()
    stribeck_velocity_rad_s: tuple[float, ...] = ()
    bristle_stiffness_Nm_per_rad: tuple[float, ...] = ()
    bristle_damping_Nms_per_rad: tuple[float, ...] = ()
    sigmoid_amplitude_Nm: tuple[float, ...] = ()
    sigmoid_steepness_s_per_rad: tuple[float, ...] = ()
    sigmoid_offset_rad_s: tuple[float, ...] = ()
    elastic_ratio: tuple[float, ...] = ()

    @property
    def applied(self) -> bool:
        """Whether the law applies a force each physics step (all but Coulomb's)."""
        return self.law != "coulomb"

    def frictionloss(self) -> tuple[float, ...]:
        """MuJoCo's frictionloss per joint under this law: Fc, Fs (Stribeck: the breakaway), or 0."""
        if self.law == "coulomb":
            return self.coulomb_Nm
        if self.law == "stribeck":
            return self.static_Nm
        return (0.0,) * len(self.coulomb_Nm)

    def params(self, physics_dt_s: float) -> np.ndarray:
        """[law, n, h, then per joint Fc, Fs, v_s, sigma0, sigma1, phi1, phi2, phi3, r] (0 where unused)."""
        n = len(self.coulomb_Nm)

        def col(v: tuple[float, ...]) -> np.ndarray:
            return np.asarray(v, dtype=float) if len(v) == n else np.zeros(n)

        per = np.stack([col(v) for v in (self.coulomb_Nm, self.static_Nm, self.stribeck_velocity_rad_s,
                                         self.bristle_stiffness_Nm_per_rad, self.bristle_damping_Nms_per_rad,
                                         self.sigmoid_amplitude_Nm, self.sigmoid_steepness_s_per_rad,
                                         self.sigmoid_offset_rad_s, self.elastic_ratio)], axis=1)  # fmt: skip
        return np.concatenate([[float(LAWS.index(self.law)), float(n), physics_dt_s], per.ravel()])

    def describe(self) -> dict[str, object]:
        """The law as simulated, every parameter per joint with its defaults filled in (metrics.json's
        ``joint_friction``): its name and the fields it uses."""
        stribeck = ("coulomb_Nm", "static_Nm", "stribeck_velocity_rad_s")
        lugre = (*stribeck, "bristle_stiffness_Nm_per_rad", "bristle_damping_Nms_per_rad", "elastic_ratio")
        sigmoid = ("sigmoid_amplitude_Nm", "sigmoid_steepness_s_per_rad", "sigmoid_offset_rad_s")
        used = {"coulomb": ("coulomb_Nm",), "stribeck": stribeck, "lugre": lugre, "sigmoid": sigmoid}[self.law]
        return {"law": self.law, **{name: list(getattr(self, name)) for name in used}}

    def state(self) -> np.ndarray:
        """[z per joint (LuGre's bristles, rad)]."""
        return np.zeros(len(self.coulomb_Nm))


def effective_inv_inertia(mj: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """(H^-1)_jj at posture q, 1/(kg m^2): each joint's inverse inertia with the others free."""
    d = mujoco.MjData(mj)
    n = len(q)
    d.qpos[:n] = q  # the links (an elastic joint's motor, after them, is apart: mjforce.world.elastic)
    mujoco.mj_forward(mj, d)
    H = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, H)
    return np.diag(np.linalg.inv(H))[:n].copy()


def with_defaults(jf: JointFriction, inv_inertia: np.ndarray) -> JointFriction:
    """The law with the module's defaults where its parameters are not given (``inv_inertia``:
    (H^-1)_jj at the start posture, for sigma1)."""
    n = len(jf.coulomb_Nm)
    static = jf.static_Nm or tuple(DEFAULT_STATIC_RATIO * c for c in jf.coulomb_Nm)
    vs = jf.stribeck_velocity_rad_s or (DEFAULT_STRIBECK_VELOCITY_RAD_S,) * n
    s0 = jf.bristle_stiffness_Nm_per_rad or tuple(max(s, 1e-12) / DEFAULT_PRESLIDING_RAD for s in static)
    s1 = jf.bristle_damping_Nms_per_rad or tuple(math.sqrt(k / a) for k, a in zip(s0, inv_inertia, strict=True))
    ratio = jf.elastic_ratio or (DEFAULT_ELASTIC_RATIO,) * n
    if jf.law == "sigmoid" and n in PANDA_JOINTS:
        picked = {k: tuple(v[i - 1] for i in PANDA_JOINTS[n]) for k, v in PANDA_SIGMOID.items()}
        return replace(jf, sigmoid_amplitude_Nm=jf.sigmoid_amplitude_Nm or picked["amplitude"],
                       sigmoid_steepness_s_per_rad=jf.sigmoid_steepness_s_per_rad or picked["steepness"],
                       sigmoid_offset_rad_s=jf.sigmoid_offset_rad_s or picked["offset"])  # fmt: skip
    if jf.law == "stribeck":
        return replace(jf, static_Nm=static, stribeck_velocity_rad_s=vs)
    if jf.law == "lugre":
        return replace(jf, static_Nm=static, stribeck_velocity_rad_s=vs, bristle_stiffness_Nm_per_rad=s0,
                       bristle_damping_Nms_per_rad=s1, elastic_ratio=ratio)  # fmt: skip
    return jf


def check(jf: JointFriction, inv_inertia: np.ndarray, physics_dt_s: float) -> str:
    """What is wrong with the law's values, starting with the key ("" if nothing)."""
    if jf.law in ("stribeck", "lugre"):
        for j, (fs, fc) in enumerate(zip(jf.static_Nm, jf.coulomb_Nm, strict=True)):
            if fs < fc:
                return (f"model.joint_static_friction: joint {j + 1}'s static level {fs:g} N m is below its "
                        f"Coulomb level {fc:g} N m (model.joint_coulomb)")  # fmt: skip
    h = physics_dt_s
    if jf.law == "lugre":
        if any(not 0.0 <= r < 1.0 for r in jf.elastic_ratio):
            return "model.joint_presliding_elastic_ratio: every entry must be >= 0 and < 1"
        for j, (s0, s1, a) in enumerate(zip(jf.bristle_stiffness_Nm_per_rad, jf.bristle_damping_Nms_per_rad,
                                            inv_inertia, strict=True)):  # fmt: skip
            if math.sqrt(s0 * a) * h > EXPLICIT_LIMIT:
                top = (EXPLICIT_LIMIT / h) ** 2 / a
                return (f"model.joint_bristle_stiffness: joint {j + 1}'s {s0:g} N m/rad is too stiff to integrate "
                        f"at simulation.physics_dt_s = {h:g} s (at most {top:.3g} N m/rad)")  # fmt: skip
            if s1 * a * h > EXPLICIT_LIMIT:
                top = EXPLICIT_LIMIT / (a * h)
                return (f"model.joint_bristle_damping: joint {j + 1}'s {s1:g} N m s/rad is too large to integrate "
                        f"at simulation.physics_dt_s = {h:g} s (at most {top:.3g} N m s/rad)")  # fmt: skip
    if jf.law == "stribeck":  # (Fs - g(v)) sign(v) is applied explicitly: its steepest slope
        for j, (fs, fc, vs, a) in enumerate(zip(jf.static_Nm, jf.coulomb_Nm, jf.stribeck_velocity_rad_s, inv_inertia,
                                                strict=True)):  # fmt: skip
            if STRIBECK_SLOPE * (fs - fc) / vs * a * h > EXPLICIT_LIMIT:
                return (f"model.joint_stribeck_velocity_rad_s: joint {j + 1}'s {vs:g} rad/s makes the Stribeck "
                        f"curve too steep to integrate at simulation.physics_dt_s = {h:g} s")  # fmt: skip
    if jf.law == "sigmoid":  # applied explicitly: its slope at its centre, phi1 phi2 / 4
        for j, (p1, p2, a) in enumerate(zip(jf.sigmoid_amplitude_Nm, jf.sigmoid_steepness_s_per_rad, inv_inertia,
                                            strict=True)):  # fmt: skip
            if p1 * p2 / 4.0 * a * h > EXPLICIT_LIMIT:
                return (f"model.joint_sigmoid_steepness_s_per_rad: joint {j + 1}'s {p2:g} s/rad makes the sigmoid "
                        f"too steep to integrate at simulation.physics_dt_s = {h:g} s")  # fmt: skip
    return ""


def apply(mj: mujoco.MjModel, jf: JointFriction) -> None:
    """MuJoCo's frictionloss for the law (the plugins' Pinocchio model keeps Coulomb + viscous)."""
    mj.dof_frictionloss[: len(jf.coulomb_Nm)] = jf.frictionloss()  # the links'; an elastic joint's motor has none


@jit
def stribeck_level(fc: float, fs: float, vs: float, v: float) -> float:
    """g(v) = Fc + (Fs - Fc) exp(-(v / v_s)^2), N m."""
    r = v / vs
    return fc + (fs - fc) * math.exp(-r * r)


@jit
def presliding(z: float, v: float, z_ss: float, ratio: float) -> float:
    """alpha(z, v) of the elasto-plastic model (the module's docstring): 0 in the elastic range
    |z| < ratio z_ss or while z unloads, a half sine to 1 at z_ss, 1 beyond; 1 if ratio = 0 (LuGre 1995)."""
    if ratio == 0.0:
        return 1.0
    if z * v <= 0.0:
        return 0.0
    z_ba, a = ratio * z_ss, abs(z)
    if a <= z_ba:
        return 0.0
    if a >= z_ss:
        return 1.0
    return 0.5 * math.sin(math.pi * (a - 0.5 * (z_ss + z_ba)) / (z_ss - z_ba)) + 0.5


@jit
def step(params: np.ndarray, state: np.ndarray, qvel: np.ndarray, qfrc: np.ndarray) -> None:
    """The law's applied generalised force for the next physics step into ``qfrc`` (MuJoCo's
    qfrc_applied), from the joint velocities ``qvel`` at its start; LuGre's bristles one step
    on (the module's docstring). Nothing for Coulomb's law."""
    law = int(params[0])
    if law == COULOMB:
        return
    n, h = int(params[1]), params[2]
    for j in range(n):
        fc, fs, vs, s0, s1, p1, p2, p3, ratio = params[3 + PER_JOINT * j : 3 + PER_JOINT * (j + 1)]
        v = qvel[j]
        if law == STRIBECK:  # MuJoCo's frictionloss is Fs: give back Fs - g(v) along the motion
            sign = 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0
            qfrc[j] = (fs - stribeck_level(fc, fs, vs, v)) * sign
        elif law == LUGRE:
            if fs <= 0.0:  # no friction at this joint: no bristles
                qfrc[j] = 0.0
                continue
            z = state[j]
            g = stribeck_level(fc, fs, vs, v)
            a = presliding(z, v, g / s0, ratio) * s0 * abs(v) / g
            if a > 0.0:  # exact for the velocity (and alpha) held over the step
                z_ss = v / a
                z_new = z_ss + (z - z_ss) * math.exp(-a * h)
            else:
                z_new = z + v * h
            if z_new * v > 0.0 and abs(z_new) > g / s0:  # alpha frozen may overshoot the steady deflection
                z_new = g / s0 if v > 0.0 else -g / s0
            state[j] = z_new
            # the force from the bristles as the step leaves them (semi-implicit: stable for omega h < 2
            # at any sigma1), their rate the step's mean
            qfrc[j] = -(s0 * z_new + s1 * (z_new - z) / h)
        else:  # SIGMOID: tau_F is the torque friction takes; the joint feels -tau_F
            qfrc[j] = -(p1 / (1.0 + math.exp(-p2 * (v + p3))) - p1 / (1.0 + math.exp(-p2 * p3)))
