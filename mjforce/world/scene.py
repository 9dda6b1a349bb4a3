"""A robot, its tool tip and a 3-D surface, composed into one MuJoCo and one Pinocchio model.

The robot is a URDF file (an example-robot-data robot by name, e.g. ``ur5``),
loaded by each engine's own parser with its meshes dropped (only inertial data
matter; ``mjforce.world.model``), or an MJCF file, which Pinocchio reads as MuJoCo
wrote it back. Onto it this module puts what the paper's MJCF
model carries by hand:

- the tool: a site and a tip sphere on a link, at an offset in the link's frame,
  and the same point as the Pinocchio frame "tip";
- the surface (``mjforce.world.surface``: plane, sphere or cylinder) as a worldbody
  geom one tip radius inside phi = 0, so the tip *point* touches phi = 0;
- one explicit tip-surface contact pair with the paper model's stiff tuning
  (solref 0.2 ms, impedance 0.99; condim 1, or 3 with friction, whose cone and
  friction damping the scenario's contact keys set: ``mjforce.world.contact``), the
  only pair that collides, and MuJoCo's contact sensor on it;
- a motor per joint (torque in N m, unlimited), and the joints' viscous and
  Coulomb friction in both engines (MuJoCo's damping and frictionloss, made
  stiff as in the paper's model; Pinocchio's damping and friction vectors).

``mjforce validate-model`` checks the composed scene: H, C qdot + g, g and the
tip Jacobian of the two engines within 1e-9.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from mjforce.errors import InputError
from mjforce.instruments.wrist import Wrist
from mjforce.plugins.params import per_joint
from mjforce.world.dynamics import Dynamics
from mjforce.world.freeform import HeightSurface, add_proxy
from mjforce.world.model import (
    EXAMPLE_ROBOTS,
    Robot,
    _add_contact_sensor,
    _check_hinges,
    _pinocchio_from_mjcf_text,
    _urdf_without_meshes,
    set_joint,
)
from mjforce.world.model import example_robot_data_dir as _erd
from mjforce.world.surface import Surface

#: the wrist sensor's names in MuJoCo: the tool's body, the sensor's site, its force and torque
TOOL_BODY, FT_SITE, FT_FORCE, FT_TORQUE = "mjforce_tool", "mjforce_ft", "mjforce_ft_force", "mjforce_ft_torque"
_SENSOR = mujoco.mjtObj.mjOBJ_SENSOR
#: the paper model's contact and joint-friction tuning (models/two_link_surface.xml)
SOLREF = (2e-4, 1.0)
SOLIMP = (0.99, 0.99, 0.001, 0.5, 2.0)
SOLREF_FRICTION = (2e-4, 1.0)
SOLIMP_FRICTION = (0.99, 0.99, 0.001, 0.5, 2.0)

_GEOM = {
    "plane": mujoco.mjtGeom.mjGEOM_PLANE,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}


@dataclass(frozen=True)
class Tool:
    """The tool tip: a sphere of radius_m at offset_m (m, in the link's frame) on a link."""

    link: str
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.005


def robot_path(name: str) -> Path:
    """An example-robot-data robot by name, or a URDF (.urdf) or MJCF (.xml) file."""
    if name in EXAMPLE_ROBOTS:
        return _erd() / EXAMPLE_ROBOTS[name][0]
    path = Path(name)
    if path.suffix.lower() not in (".urdf", ".xml") or not path.is_file():
        raise InputError(
            f"{name}: not a URDF or MJCF file nor an example-robot-data robot ({', '.join(sorted(EXAMPLE_ROBOTS))})"
        )
    return path


def _load(path: Path) -> tuple[mujoco.MjSpec, pin.Model]:
    """The robot in MuJoCo's spec (to add to) and in Pinocchio, from the same text: a URDF's
    with its meshes dropped, or an MJCF's as MuJoCo reads it (every body needs an <inertial>:
    Pinocchio counts only those: docs/design.md, "The model")."""
    if path.suffix.lower() == ".urdf":
        text = _urdf_without_meshes(path)
        return mujoco.MjSpec.from_string(text), pin.buildModelFromXML(text)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # MuJoCo raises ValueError with its parser's message
        raise InputError(f"{path}: MuJoCo cannot read it: {str(e).splitlines()[0]}") from None
    return spec, _pinocchio_from_mjcf_text(spec.to_xml(), path.parent)


def _per_joint(key: str, values: Sequence[float] | None, n: int) -> np.ndarray:
    """A scenario key's one number or one per joint (none: zero), as mjforce.plugins.params reads it."""
    try:
        return per_joint(key, 0.0 if values is None else list(values), n)
    except ValueError as e:  # "<key> must be ...": said as "<key>: must be ..."
        raise InputError(f"{key}: {str(e).removeprefix(key).strip()}") from None


def compose(
    robot: str,
    tool: Tool,
    surface: Surface,
    joint_damping: Sequence[float] | None = None,
    joint_coulomb: Sequence[float] | None = None,
    friction: float = 0.0,
    wrist: Wrist | None = None,
    motors: Callable[[mujoco.MjSpec], None] | None = None,
) -> Robot:
    """The robot (``robot_path``) with the tool and the surface, in both engines; with a wrist
    sensor, the tool a body of its own on the tool link, carrying the tip, its mass in both
    engines, and MuJoCo's force and torque sensors at the link's origin
    (``mjforce.instruments.wrist``). ``motors``, if given, edits MuJoCo's spec last (elastic joints
    in the truth alone: ``mjforce.world.elastic``)."""
    path = robot_path(robot)
    spec, pm = _load(path)
    link = spec.body(tool.link)
    if link is None:
        raise InputError(f"robot.tool_link: {path} has no link named {tool.link!r}")
    if not tool.radius_m > 0:
        raise InputError(f"robot.tip_radius: must be > 0 m, got {tool.radius_m}")
    offset = [float(c) for c in tool.offset_m]
    if wrist is not None:  # the tool welded to the link at its origin, the sensor between them
        link = link.add_body(name=TOOL_BODY, pos=[0.0, 0.0, 0.0], mass=wrist.tool_mass_kg, explicitinertial=True,
                             ipos=list(wrist.tool_com_m), inertia=list(wrist.inertia()))  # fmt: skip
        link.add_site(name=FT_SITE, pos=[0.0, 0.0, 0.0], size=[0.004, 0, 0])
        for kind, name in ((mujoco.mjtSensor.mjSENS_FORCE, FT_FORCE), (mujoco.mjtSensor.mjSENS_TORQUE, FT_TORQUE)):
            spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=FT_SITE)
    link.add_site(name="tip", pos=offset, size=[0.004, 0, 0])
    link.add_geom(name="tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[tool.radius_m, 0, 0], pos=offset,
                  contype=0, conaffinity=0, density=0.0, rgba=[0.2, 0.2, 0.2, 1])  # fmt: skip
    if isinstance(surface, HeightSurface):  # a freeform surface: its proxy, placed by the loop
        try:
            surface.check_tip(tool.radius_m)
        except ValueError as e:
            raise InputError(f"surface.kind: {e}") from None
        add_proxy(spec)
    else:
        g = surface.geom(tool.radius_m)
        if g.type != "plane" and g.size[0] <= 0:
            raise InputError(f"surface.radius: must exceed the tip radius {tool.radius_m:g} m")
        spec.worldbody.add_geom(name="surface", type=_GEOM[g.type], size=[*g.size, 0, 0][:3], pos=list(g.pos),
                                quat=list(g.quat), contype=0, conaffinity=0, density=0.0,
                                rgba=[0.8, 0.5, 0.3, 0.6])  # fmt: skip
    spec.add_pair(name="tip_surface", geomname1="surface", geomname2="tip", condim=3 if friction > 0 else 1,
                  friction=[friction, friction, 0.005, 0.0001, 0.0001], solref=list(SOLREF),
                  solimp=list(SOLIMP))  # fmt: skip
    joints = list(spec.joints)
    n = len(joints)
    D = _per_joint("model.joint_damping", joint_damping, n)
    Fc = _per_joint("model.joint_coulomb", joint_coulomb, n)
    for j, d, c in zip(joints, D, Fc, strict=True):
        set_joint(j, "damping", d)
        set_joint(j, "frictionloss", c)
        j.solref_friction, j.solimp_friction = list(SOLREF_FRICTION), list(SOLIMP_FRICTION)
        spec.add_actuator(name=f"tau_{j.name}", target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    spec.worldbody.add_light(pos=[0, 0, 2.5], dir=[0, 0, -1])
    _add_contact_sensor(spec, "surface", "tip")
    if motors is not None:
        motors(spec)
    try:
        mj = spec.compile()
    except Exception as e:
        raise InputError(f"{path}: MuJoCo cannot compile the scene: {str(e).splitlines()[0]}") from None
    _check_hinges(mj, path)
    if pm.nv != n:
        raise InputError(f"{path}: Pinocchio sees {pm.nv} joints, MuJoCo {n}")
    pm.gravity.linear = np.array(mj.opt.gravity)
    if not pm.existFrame(tool.link):
        raise InputError(f"robot.tool_link: Pinocchio's model of {path} has no frame {tool.link!r}")
    parent = pm.getFrameId(tool.link)
    frame = pm.frames[parent]
    if wrist is not None and wrist.tool_mass_kg > 0:  # the tool's inertia on the link's joint
        tool_inertia = pin.Inertia(wrist.tool_mass_kg, np.asarray(wrist.tool_com_m, dtype=float),
                                   np.diag(wrist.inertia()))  # fmt: skip
        pm.appendBodyToJoint(frame.parentJoint, tool_inertia, frame.placement)
    placement = frame.placement * pin.SE3(np.eye(3), np.asarray(offset))
    pm.addFrame(pin.Frame("tip", frame.parentJoint, parent, placement, pin.FrameType.OP_FRAME))
    pm.damping[:] = D
    pm.friction[:] = Fc
    surface_geom = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "surface")
    sensor = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SENSOR, "mjforce_tip_surface")
    return Robot(
        mj=mj,
        dynamics=Dynamics(pm, "tip"),
        tip_site=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "tip"),
        source=path,
        surface=surface,
        surface_geom=surface_geom,
        tip_geom=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "tip"),
        tip_radius=tool.radius_m,
        contact_sensor=int(mj.sensor_adr[sensor]),
        ft_sensor=-1 if wrist is None else int(mj.sensor_adr[mujoco.mj_name2id(mj, _SENSOR, FT_FORCE)]),
        ft_site=-1 if wrist is None else mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, FT_SITE),
    )
