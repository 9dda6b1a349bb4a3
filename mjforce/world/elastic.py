"""Flexible joints in the truth: each joint a motor and a link coupled by a spring (Spong 1987).

The rigid joint's equation H(q) q'' + C q' + g = tau becomes two, for motor angles theta
(link-side units: the rotor's angle over the gear ratio) and link angles q:

    H(q) q'' + C(q, q') q' + g(q) = K (theta - q) + D (theta' - q')        (links)
    J theta'' + K (theta - q) + D (theta' - q') = tau                       (motors)

K the joint stiffness (N m/rad), D the spring's damping (N m s/rad), J the rotor's inertia
reflected through its gear (kg m^2, link side). This is Spong's reduced model: the rotor's
kinetic energy is its own spin alone (the gyroscopic coupling with the links dropped) and
its mass is part of the link's. In MuJoCo each motor is a hinge of its own on a weightless
body at the world's origin, its inertia the joint's armature (the rotor's, on its own diagonal
of the mass matrix, as the reduced model has it), coupled to its link by a fixed tendon
theta - q of stiffness K and damping D at rest length 0; the motor torque acts on theta. The
link joints keep their friction (the scenario's ``model.joint_*``: the plugins' model has it
there) and stay the model's first n coordinates; the motors are the next n.

The encoders sit on the link side (``encoder_side = "link"``: the link angle q, as a rigid
robot's) or on the motor side (``"motor"``: theta, as many arms have them); the plugins' model
stays rigid (the elasticity is a model error to them). The truth's metrics are the link's.

The arm starts at rest: each spring already holds its link's gravity torque, theta(0) =
q(0) + K^-1 g(q(0)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

#: the motors' names in MuJoCo: body, joint and spring (tendon), by link joint name
ROTOR_BODY, MOTOR_JOINT, SPRING = "mjforce_rotor_{}", "mjforce_motor_{}", "mjforce_spring_{}"
ENCODER_SIDES = ("link", "motor")
#: the weightless body's mass and moments (MuJoCo wants a moving body to have some)
_TINY_MASS_KG, _TINY_INERTIA = 1e-9, 1e-12
#: omega h at most for a spring's mode at MuJoCo's step h. Its semi-implicit Euler step keeps
#: an undamped spring stable to omega h = 2 and its frequency within (omega h)^2 / 24, but from a
#: torque to the position it leads the exact hold's response by a phase of omega h / 2, which a
#: sampled control loop takes for less delay than it has (tests/test_elastic.py: a motor-side
#: loop that the linear model finds unstable decays at h = 0.1 ms, omega h = 0.25, and grows at
#: 20 us). At 0.2 the lead is at most 0.1 rad; that bounds the phase, not how far a loop's margin
#: moves with h (an independent linearisation of MuJoCo's step put that loop's largest |z| at
#: 0.97, 1.05 and 1.02-1.03 for h = 100, 50 and 10-20 us, the model's 1.02). The bound is checked
#: at the start posture with (H^-1)_jj; the contact's own mode is the contact model's matter.
STEP_MARGIN = 0.2


@dataclass(frozen=True)
class ElasticJoints:
    """Per joint (SI): stiffness_Nm_per_rad K, damping_Nms_per_rad D (of the spring, between
    motor and link), rotor_inertia_kg_m2 J (link side), and the encoders' side; damping_ratio,
    if the damping was given as one (D = 2 zeta sqrt(K J), ``with_stiffness`` keeps zeta)."""

    stiffness_Nm_per_rad: tuple[float, ...]
    damping_Nms_per_rad: tuple[float, ...]
    rotor_inertia_kg_m2: tuple[float, ...]
    encoder_side: str = "motor"
    damping_ratio: tuple[float, ...] | None = None

    @classmethod
    def from_ratio(cls, K: tuple[float, ...], zeta: tuple[float, ...], J: tuple[float, ...],
                   encoder_side: str = "motor") -> ElasticJoints:  # fmt: skip
        """The spring damped at zeta of the motor's own mode on it: D = 2 zeta sqrt(K J)."""
        D = tuple(2.0 * z * math.sqrt(k * j) for z, k, j in zip(zeta, K, J, strict=True))
        return cls(K, D, J, encoder_side, zeta)

    def with_stiffness(self, K: tuple[float, ...]) -> ElasticJoints:
        """Other springs: the same damping, or the same damping ratio if it was given as one."""
        if self.damping_ratio is not None:
            return ElasticJoints.from_ratio(K, self.damping_ratio, self.rotor_inertia_kg_m2, self.encoder_side)
        return replace(self, stiffness_Nm_per_rad=K)

    @property
    def motor_encoders(self) -> bool:
        return self.encoder_side == "motor"

    def check(self) -> str:
        """What is wrong, as "<key>: ..." (the scenario's actuators.* key), or ""."""
        for key, values, ok, what in (
            ("joint_stiffness_Nm_per_rad", self.stiffness_Nm_per_rad, lambda v: v > 0, "> 0 N m/rad"),
            ("joint_damping_Nms_per_rad", self.damping_Nms_per_rad, lambda v: v >= 0, ">= 0 N m s/rad"),
            ("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2, lambda v: v > 0, "> 0 kg m^2"),
        ):
            bad = [v for v in values if not (math.isfinite(v) and ok(v))]
            if bad:
                return f"{key}: each must be {what}, got {bad[0]:g}"
        if self.encoder_side not in ENCODER_SIDES:
            return f"encoder_side: {self.encoder_side!r} is not one of {', '.join(ENCODER_SIDES)}"
        return ""

    def stiffness_limit_Nm_per_rad(self, inv_link_inertia: np.ndarray, physics_dt_s: float) -> np.ndarray:
        """The stiffest springs MuJoCo's step integrates faithfully, N m/rad: omega h <= STEP_MARGIN
        for each spring's mode with its motor and link alone, omega^2 = K (1/J + (H^-1)_jj)."""
        J = np.asarray(self.rotor_inertia_kg_m2)
        return (STEP_MARGIN / physics_dt_s) ** 2 / (1.0 / J + np.asarray(inv_link_inertia))


def add_motors(spec: mujoco.MjSpec, elastic: ElasticJoints) -> None:
    """The spec's hinge joints made elastic (the module's docstring): a motor, its spring, and
    the joint's actuator moved onto the motor. Call it on a spec whose joints are the robot's
    (n of them), after the plugins' model was taken from it."""
    links = [j.name for j in spec.joints]
    for i, name in enumerate(links):
        body = spec.worldbody.add_body(name=ROTOR_BODY.format(name), mass=_TINY_MASS_KG, explicitinertial=True,
                                       inertia=[_TINY_INERTIA] * 3)  # fmt: skip
        body.add_joint(name=MOTOR_JOINT.format(name), type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       armature=elastic.rotor_inertia_kg_m2[i])  # fmt: skip
        spring = spec.add_tendon(name=SPRING.format(name), stiffness=[elastic.stiffness_Nm_per_rad[i], 0, 0],
                                 damping=[elastic.damping_Nms_per_rad[i], 0, 0], springlength=[0.0, 0.0])  # fmt: skip
        spring.wrap_joint(MOTOR_JOINT.format(name), 1.0)
        spring.wrap_joint(name, -1.0)
    for a in spec.actuators:
        if a.target in links:
            a.target = MOTOR_JOINT.format(a.target)


def check_layout(mj: mujoco.MjModel, n: int) -> str:
    """The compiled model keeps the links as its first n coordinates and the motors as the next
    n (what the loop reads): "" or what is not so."""
    for i in range(n):
        link, motor = mj.joint(i), mj.joint(n + i)
        if (
            motor.name != MOTOR_JOINT.format(link.name)
            or int(mj.jnt_qposadr[i]) != i
            or int(mj.jnt_dofadr[n + i]) != n + i
        ):
            return f"joint {link.name}: its motor is not the model's coordinate {n + i}"
    return ""


def set_rest(mj: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray) -> None:
    """The arm at rest at link angles q: on an elastic model, each motor where its spring holds
    its link's gravity torque (theta = q + K^-1 g(q), contacts aside); on a rigid one, q alone."""
    n = len(q)
    d.qpos[:n] = q
    if mj.nq == n:
        return
    d.qpos[n:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(mj, d)
    springs = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_TENDON, SPRING.format(mj.joint(i).name)) for i in range(n)]
    K = np.atleast_2d(mj.tendon_stiffness.T).T[springs, 0]
    d.qpos[n:] = q + d.qfrc_bias[:n] / K
