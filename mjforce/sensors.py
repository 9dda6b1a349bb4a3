"""What is read from MuJoCo each control step: the measurements and the ground truth.

This is the only module besides the simulation loop that touches ``MjData``.
The measurement is what a real robot would have (joint positions, optionally
a contact-force sensor); the ground truth is what only a simulator knows
(joint velocity, the true contact force, point, normal and penetration) and
is recorded beside every estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np


@dataclass
class Contact:
    """The tip-surface contact as MuJoCo sees it.

    Attributes:
        active: True if MuJoCo has a tip-surface contact this step.
        normal_force_N: magnitude of the normal contact force, N (0 without contact).
        point_m: contact point, world frame, m (NaN without contact).
        normal: unit contact normal from the surface towards the tip (NaN without contact).
        penetration_m: how deep the tip sphere is inside the surface, m (>= 0 when
            penetrating; MuJoCo's contact distance, sign flipped; 0 without contact).
    """

    active: bool = False
    normal_force_N: float = 0.0
    point_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    normal: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    penetration_m: float = 0.0


_FORCE = np.zeros(6)


def read_contact(m: mujoco.MjModel, d: mujoco.MjData, geom_a: int, geom_b: int) -> Contact:
    """The contact between two geoms (summed over contact points), from the last mj_forward/step.

    The normal force comes from mj_contactForce, as MuJoCo's touch sensor does (NOTES.md).
    """
    out = Contact()
    if d.ncon == 0 or geom_a < 0 or geom_b < 0:
        return out
    pairs = d.contact.geom[: d.ncon]
    hits = np.nonzero(
        ((pairs[:, 0] == geom_a) & (pairs[:, 1] == geom_b)) | ((pairs[:, 0] == geom_b) & (pairs[:, 1] == geom_a))
    )[0]
    if hits.size == 0:
        return out
    force, deepest = 0.0, hits[0]
    for i in hits:
        mujoco.mj_contactForce(m, d, int(i), _FORCE)
        force += _FORCE[0]
        if d.contact.dist[i] < d.contact.dist[deepest]:
            deepest = i
    c = d.contact[int(deepest)]
    # MuJoCo's frame normal points from geom1 to geom2; make it point surface -> tip
    sign = 1.0 if c.geom1 == geom_a else -1.0
    out.active = True
    out.normal_force_N = float(force)
    out.point_m = c.pos.copy()
    out.normal = sign * c.frame[:3].copy()
    out.penetration_m = float(-c.dist)
    return out


def contact_force(m: mujoco.MjModel, d: mujoco.MjData, geom_a: int, geom_b: int) -> tuple[bool, float, float]:
    """(in contact, normal force N, penetration m) of the two geoms: the per-step fast path
    of ``read_contact`` (the same numbers, without the point and the frame)."""
    ncon = d.ncon
    if ncon == 0 or geom_a < 0 or geom_b < 0:
        return False, 0.0, 0.0
    con = d.contact
    force, depth, found = 0.0, -np.inf, False
    for i, (a, b) in enumerate(con.geom[:ncon].tolist()):
        if (a == geom_a and b == geom_b) or (a == geom_b and b == geom_a):
            mujoco.mj_contactForce(m, d, i, _FORCE)
            force += _FORCE[0]
            depth = max(depth, -con.dist[i])
            found = True
    return (True, float(force), float(depth)) if found else (False, 0.0, 0.0)
