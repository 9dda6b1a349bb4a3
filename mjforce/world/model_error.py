"""Model error: the model that model-based plugins get, made to differ from the truth.

The scenario keys ``model_error.*`` make the model the plugins see (``Robot.dynamics``, the
loop's model terms H, C qdot + g, g) differ from MuJoCo's:

- ``payload_kg`` at ``payload_offset_m`` from the tip point (tip frame axes): a payload the
  truth carries and the model does not know. It is the one key that changes MuJoCo (a point
  mass added to the tip's body, ``add_payload``): the other way round, a model lighter than
  the truth by the payload, is not an arm (for the paper's 0.62 kg forearm, 0.2 kg taken off at
  the tip leaves it 0.0011 kg m^2 about its joint, and the observer diverges at once);
- ``mass_scale`` and ``inertia_scale``: each link's mass and rotational inertia about its centre
  of mass times a factor (one for every link, or one per link);
- ``com_offset_m``: each link's centre of mass moved by this vector in the link's own frame;
- ``joint_damping`` and ``joint_coulomb``: the viscous and Coulomb joint friction the model
  assumes (N m s/rad, N m per joint), in place of the truth's.

The kinematics (joint placements, the tip) are the truth's: the plan, the IK and the tip
Jacobian stay exact. ``mjforce validate-model`` checks the exact model, not this one.

What a payload error does to the GPI force estimate (eq. 19), statically: the observer's z_1
takes up what the model lacks, H_m z_1 = J^T F - Delta g with Delta g = g_truth - g_model, so
J^-T H_m z_1 = F - J^-T Delta g: the force estimate is off by -n . J^-T Delta g along the normal
n (``force_bias_N``), and the force loop, which drives the estimate to the desired force,
leaves the true force off by the opposite.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import mujoco
import numpy as np
import pinocchio as pin

from mjforce.world.dynamics import Dynamics


@dataclass(frozen=True)
class ModelError:
    """How the model-based plugins' model differs from the truth (module docstring).

    Attributes:
        payload_kg: a payload the truth carries at the tool and the model does not know, kg (>= 0).
        payload_offset_m: the payload's position from the tip point, m, in the tip frame's axes.
        mass_scale: each link's mass factor (one, or one per link).
        inertia_scale: each link's rotational-inertia factor about its centre of mass (one, or one per link).
        com_offset_m: each link's centre-of-mass shift, m, in the link's frame.
        joint_damping: the viscous joint friction the model assumes, N m s/rad per joint; None: the truth's.
        joint_coulomb: the Coulomb joint friction the model assumes, N m per joint; None: the truth's.
    """

    payload_kg: float = 0.0
    payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_scale: float | tuple[float, ...] = 1.0
    inertia_scale: float | tuple[float, ...] = 1.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint_damping: tuple[float, ...] | None = None
    joint_coulomb: tuple[float, ...] | None = None

    @property
    def exact(self) -> bool:
        """True if the model equals the truth (every key at its default) and MuJoCo is as it is."""
        return not describe(self)


def _per_link(name: str, v: float | tuple[float, ...], n: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float))
    if a.size == 1:
        return np.full(n, float(a[0]))
    if a.size != n:
        raise ValueError(f"{name}: one number or one per link ({n}), got {a.size}")
    return a


def _per_joint(name: str, v: tuple[float, ...], n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name}: one value per joint ({n}), got {a.size}")
    return a


def check(err: ModelError, n: int) -> None:
    """ValueError naming the key if a per-link or per-joint value does not fit n joints."""
    for name in ("mass_scale", "inertia_scale"):
        _per_link(name, getattr(err, name), n)
    for name in ("joint_damping", "joint_coulomb"):
        if getattr(err, name) is not None:
            _per_joint(name, getattr(err, name), n)


def perturbed(dyn: Dynamics, err: ModelError) -> Dynamics:
    """A new Dynamics whose inertias and joint friction carry ``err`` (all but the payload, which
    is the truth's: ``add_payload``); ``dyn`` is unchanged. ValueError (naming the key) on a
    bad length or factor."""
    model = pin.Model(dyn.model)  # a copy: the truth's model stays as it is
    n = dyn.n
    ms = _per_link("mass_scale", err.mass_scale, n)
    js = _per_link("inertia_scale", err.inertia_scale, n)
    if np.any(ms <= 0) or np.any(js < 0):
        raise ValueError("mass_scale: must be > 0" if np.any(ms <= 0) else "inertia_scale: must be >= 0")
    shift = np.asarray(err.com_offset_m, dtype=float)
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(inertia.mass * ms[j - 1], inertia.lever + shift, inertia.inertia * js[j - 1])
    if err.joint_damping is not None:
        model.damping[:] = _per_joint("joint_damping", err.joint_damping, n)
    if err.joint_coulomb is not None:
        model.friction[:] = _per_joint("joint_coulomb", err.joint_coulomb, n)
    return Dynamics(model, dyn.tip_frame)


def with_payload(dyn: Dynamics, kg: float, offset_m: tuple[float, float, float]) -> Dynamics:
    """The analytic model of the truth with a payload: a point mass of ``kg`` at ``offset_m`` from
    the tip point (tip frame axes), on the tip's link (to check ``add_payload`` and for theory)."""
    model = pin.Model(dyn.model)
    frame = model.frames[model.getFrameId(dyn.tip_frame)]
    at = frame.placement.act(np.asarray(offset_m, dtype=float))  # in the parent joint's frame
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(kg, at, np.zeros((3, 3)))
    return Dynamics(model, dyn.tip_frame)


def add_payload(mj: mujoco.MjModel, site: int, kg: float, offset_m: tuple[float, float, float]) -> None:
    """Add a point mass of ``kg`` at ``offset_m`` from ``site`` (in the site's axes) to the site's
    body in a compiled MuJoCo model: its mass, centre of mass and principal inertia, then the
    constants that depend on them (mj_setConst)."""
    body = int(mj.site_bodyid[site])
    R_site = np.zeros(9)
    mujoco.mju_quat2Mat(R_site, mj.site_quat[site])
    p = mj.site_pos[site] + R_site.reshape(3, 3) @ np.asarray(offset_m, dtype=float)  # body frame
    m, c = float(mj.body_mass[body]), mj.body_ipos[body].copy()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, mj.body_iquat[body])
    R = R.reshape(3, 3)
    total = m + kg
    c_new = (m * c + kg * p) / total

    def shifted(mass: float, r: np.ndarray) -> np.ndarray:  # a point mass's inertia about c_new
        return mass * (float(r @ r) * np.eye(3) - np.outer(r, r))

    inertia = R @ np.diag(mj.body_inertia[body]) @ R.T + shifted(m, c - c_new) + shifted(kg, p - c_new)
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]  # a rotation, not a reflection
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.ravel())
    mj.body_mass[body], mj.body_ipos[body], mj.body_inertia[body], mj.body_iquat[body] = total, c_new, moments, quat
    mujoco.mj_setConst(mj, mujoco.MjData(mj))


def force_bias_N(truth: Dynamics, model: Dynamics, q: np.ndarray, normal: np.ndarray) -> float:
    """The GPI force estimate's static bias, N, at posture q: -n . J^-T (g_truth - g_model)
    (least squares for a redundant arm), n the surface's outward unit normal (module docstring)."""
    d = len(normal)
    J = truth.tip_jacobian(q)[:d]
    dg = truth.gravity(q) - model.gravity(q)
    w = np.linalg.lstsq(J.T, dg, rcond=None)[0]
    return float(-np.asarray(normal) @ w)


def mean_force_bias_N(truth: Dynamics, model: Dynamics, postures: np.ndarray, normals: np.ndarray) -> float:
    """``force_bias_N`` averaged over a run's postures and its surface normals (rows)."""
    return float(np.mean([force_bias_N(truth, model, q, n) for q, n in zip(postures, normals, strict=True)]))


def describe(err: ModelError) -> dict[str, object]:
    """The keys that make the model differ from the truth, with their values (empty: the exact
    model), for metrics.json and the summary line. The payload's offset counts only with a payload."""
    out: dict[str, object] = {}
    for f in fields(err):
        value, default = getattr(err, f.name), f.default
        if f.name == "payload_offset_m" and not err.payload_kg:
            continue
        same = value is None if default is None else value is not None and bool(np.all(np.asarray(value) == default))
        if not same:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out
