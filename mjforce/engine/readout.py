"""What is read from MuJoCo each control step: the measurements and the ground truth.

This is the only module besides the simulation loop that touches ``MjData``.
The measurement is what a real robot would have (joint positions, optionally
a contact-force sensor); the ground truth is what only a simulator knows
(joint velocity, the true contact force, point, normal and penetration) and
is recorded beside every estimate.
"""

from __future__ import annotations

import math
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


def _pair_contacts(d: mujoco.MjData, geom_a: int, geom_b: int) -> list[int]:
    """Indices of the active contacts between the two geoms (in either order)."""
    if d.ncon == 0 or geom_a < 0 or geom_b < 0:
        return []
    pairs = d.contact.geom[: d.ncon].tolist()
    return [i for i, (a, b) in enumerate(pairs) if (a == geom_a and b == geom_b) or (a == geom_b and b == geom_a)]


def only_pair_collides(m: mujoco.MjModel, geom_a: int, geom_b: int) -> bool:
    """True if the model's only possible contacts are between the two geoms: one explicit
    <pair> of them, and no geom that collides by contype/conaffinity."""
    if m.npair != 1 or ((m.geom_contype != 0).any() and (m.geom_conaffinity != 0).any()):
        return False
    return {int(m.pair_geom1[0]), int(m.pair_geom2[0])} == {geom_a, geom_b}


_ONE_CONTACT = {int(g) for g in (
    mujoco.mjtGeom.mjGEOM_PLANE,
    mujoco.mjtGeom.mjGEOM_SPHERE,
    mujoco.mjtGeom.mjGEOM_CAPSULE,
    mujoco.mjtGeom.mjGEOM_CYLINDER,
    mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    mujoco.mjtGeom.mjGEOM_BOX,
)}  # fmt: skip


def sensor_reads_pair(m: mujoco.MjModel, sensor: int, geom_a: int, geom_b: int) -> bool:
    """True if the contact sensor at sensordata[sensor:] reads what ``contact_force`` does: the
    pair is the model's only one (``only_pair_collides``) and one of them a sphere against a
    primitive, which MuJoCo always touches in one point, so the sensor's one deepest contact is
    every contact there is."""
    if sensor < 0 or not only_pair_collides(m, geom_a, geom_b):
        return False
    types = {int(m.geom_type[geom_a]), int(m.geom_type[geom_b])}
    return int(mujoco.mjtGeom.mjGEOM_SPHERE) in types and types <= _ONE_CONTACT


def contact_force(
    m: mujoco.MjModel, d: mujoco.MjData, geom_a: int, geom_b: int, only_pair: bool = False
) -> tuple[bool, float, float]:
    """(in contact, normal force N, penetration m) of the two geoms, summed over their contact
    points, from the last mj_forward/step. The normal force comes from mj_contactForce, as
    MuJoCo's touch sensor's does. The per-step fast path of ``read_contact``: the
    contact list is read once (each access to ``d.contact`` builds a new view), and not
    searched at all when ``only_pair`` (``only_pair_collides``: every contact is theirs)."""
    ncon = d.ncon
    if ncon == 0 or geom_a < 0 or geom_b < 0:
        return False, 0.0, 0.0
    c = d.contact
    if only_pair:
        force = 0.0
        for i in range(ncon):
            mujoco.mj_contactForce(m, d, i, _FORCE)
            force += float(_FORCE[0])
        return True, force, -min(c.dist.tolist())
    force, depth, dist = 0.0, -math.inf, None
    for i, (a, b) in enumerate(c.geom.tolist()):  # Python ints: cheaper than numpy scalars
        if (a == geom_a and b == geom_b) or (a == geom_b and b == geom_a):
            mujoco.mj_contactForce(m, d, i, _FORCE)
            force += float(_FORCE[0])
            dist = c.dist if dist is None else dist
            depth = max(depth, -float(dist[i]))
    return (False, 0.0, 0.0) if dist is None else (True, force, depth)


def read_contact(m: mujoco.MjModel, d: mujoco.MjData, geom_a: int, geom_b: int) -> Contact:
    """The contact between two geoms with its point and normal (the deepest contact point's)."""
    active, force, penetration = contact_force(m, d, geom_a, geom_b)
    if not active:
        return Contact()
    hits = _pair_contacts(d, geom_a, geom_b)
    c = d.contact[min(hits, key=lambda i: d.contact.dist[i])]
    # MuJoCo's frame normal points from geom1 to geom2; make it point surface -> tip
    sign = 1.0 if c.geom1 == geom_a else -1.0
    return Contact(True, force, c.pos.copy(), sign * c.frame[:3].copy(), penetration)
