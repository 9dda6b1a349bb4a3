"""One robot file loaded into both MuJoCo (ground truth) and Pinocchio (analytic model).

MJCF files are read by MuJoCo's MjSpec; Pinocchio is then built from the very
MJCF text that MuJoCo compiled (``spec.to_xml()``), so the two can never
drift apart, even when a scenario edits the model. URDF files (the
example-robot-data robots) are loaded by each engine's own URDF parser, with
their meshes dropped: only inertial data matter here.

Pinocchio quirks handled here (docs/design.md, "What our dependencies do that
matters"): it ignores <option gravity>, so the gravity is copied from MuJoCo; it reads only the first top-level body, so
the surface must be a worldbody geom; every body needs an explicit
<inertial> because contype=0/conaffinity=0 geoms count as visual.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from mjforce.errors import InputError
from mjforce.world.dynamics import Dynamics
from mjforce.world.surface import Circle, Surface


def _models_dir() -> Path:
    """models/ beside the package (a checkout, or an editable install), else the package data
    the wheel carries (mjforce.models, found with importlib.resources)."""
    here = Path(__file__).resolve().parents[2] / "models"
    if here.is_dir():
        return here
    from importlib import resources

    return Path(str(resources.files("mjforce"))) / "models"  # mjforce.models: data, not a module


#: where the shipped model files live
MODELS_DIR = _models_dir()
PAPER_MODEL = MODELS_DIR / "two_link_surface.xml"


def example_robot_data_dir() -> Path:
    """The robots folder that the example-robot-data wheel installs (it has no Python module)."""
    import cmeel  # example-robot-data's wheel lays its files under cmeel's prefix

    return Path(cmeel.__path__[0]).parent / "cmeel.prefix" / "share" / "example-robot-data" / "robots"


#: the contact sensor added between the surface and the tip: its name, and what it writes into
#: sensordata (MuJoCo's order): found (contacts), force (3, contact frame, normal first), dist (m),
#: the contact frame's normal (from the surface to the tip) and first tangent (world)
CONTACT_SENSOR = "mjforce_tip_surface"
CONTACT_SENSOR_DATA = (
    "found",
    "force",
    "force_t1",
    "force_t2",
    "dist",
    "normal_x",
    "normal_y",
    "normal_z",
    "tangent_x",
    "tangent_y",
    "tangent_z",
)


def _add_contact_sensor(spec: mujoco.MjSpec, surface_geom: str, tip_geom: str) -> None:
    """MuJoCo's contact sensor on the surface-tip pair: the deepest contact's normal force and
    distance, computed in MuJoCo's own sensor stage, so the loop reads them from a fixed slice of
    sensordata instead of searching the contact list each step (mjforce.engine.readout)."""
    if spec.sensor(CONTACT_SENSOR) is not None or spec.geom(tip_geom) is None:
        return
    spec.add_sensor(
        name=CONTACT_SENSOR,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_GEOM,
        objname=surface_geom,
        reftype=mujoco.mjtObj.mjOBJ_GEOM,
        refname=tip_geom,
        # data = found | force | dist | normal | tangent (MuJoCo's bit flags: the contact frame
        # turns the force into a vector, for a force sensor's normal estimate), reduce = 1
        # (mindist), num = 1
        intprm=[1 | 2 | 8 | 32 | 64, 1, 1],
    )


#: example-robot-data robots mjforce knows by name: (URDF path under robots/, tip link)
EXAMPLE_ROBOTS: dict[str, tuple[str, str]] = {
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", "link2"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "z1": ("z1_description/urdf/z1.urdf", "link06"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8"),  # the flange, before the hand
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link7"),
}
#: joints made fixed in both engines, by URDF file (under robots/): the Panda's gripper fingers
#: (prismatic; a force-control tool is held still, and mjforce models hinge robots)
LOCKED_JOINTS: dict[str, tuple[str, ...]] = {
    "panda_description/urdf/panda.urdf": ("panda_finger_joint1", "panda_finger_joint2"),
}


@dataclass
class Robot:
    """A robot in both engines.

    Attributes:
        mj: the MuJoCo model (ground truth, never handed to plugins).
        dynamics: the Pinocchio model terms (what plugins see).
        tip_site: MuJoCo site id of the tip point.
        source: the file it came from.
        surface: the surface built into the model file, if any.
        surface_geom: MuJoCo geom id of the surface, or -1.
        tip_geom: MuJoCo geom id of the tip sphere, or -1.
        tip_radius: radius of the tip sphere, m (0 without one).
        contact_sensor: where MuJoCo's tip-surface contact sensor starts in ``sensordata``
            (``CONTACT_SENSOR_DATA``), or -1 without one.
        ft_sensor: where a wrist sensor's force (3) and torque (3) start in ``sensordata``, or -1.
        ft_site: the wrist sensor's site id (its frame), or -1.
    """

    mj: mujoco.MjModel
    dynamics: Dynamics
    tip_site: int
    source: Path
    surface: Surface | None = None
    surface_geom: int = -1
    tip_geom: int = -1
    tip_radius: float = 0.0
    contact_sensor: int = -1
    ft_sensor: int = -1
    ft_site: int = -1

    @property
    def n(self) -> int:
        return self.dynamics.n


def set_joint(joint: mujoco.MjsJoint, attr: str, value: float) -> None:
    """Set a joint's damping or frictionloss in an MjSpec. MuJoCo 4's damping is a vector
    (linear, higher-order terms): the value is its linear term, the others are kept."""
    current = getattr(joint, attr)
    setattr(joint, attr, [float(value), *np.asarray(current)[1:]] if np.ndim(current) else float(value))


def _check_hinges(mj: mujoco.MjModel, source: Path) -> None:
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    bad = [mj.joint(i).name for i in range(mj.njnt) if int(mj.jnt_type[i]) != hinge]
    if bad:
        raise InputError(f"{source}: joints {bad} are not hinges; mjforce models hinge robots only")


def _pinocchio_from_mjcf_text(xml: str, directory: Path) -> pin.Model:
    # Pinocchio reads MJCF only from a file; write the compiled text beside the original
    # so that relative asset paths still resolve.
    fd, name = tempfile.mkstemp(suffix=".xml", prefix=".mjforce-", dir=directory)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        return pin.buildModelFromMJCF(name)
    finally:
        os.unlink(name)


def load_mjcf(
    path: str | Path,
    tip_site: str = "tip",
    surface_geom: str | None = "surface",
    tip_geom: str = "tip",
    edit: Callable[[mujoco.MjSpec], None] | None = None,
    surface: Surface | None = None,
    motors: Callable[[mujoco.MjSpec], None] | None = None,
) -> Robot:
    """Load an MJCF robot (and surface) into MuJoCo and Pinocchio.

    Args:
        path: the MJCF file.
        tip_site: name of the site at the tip point.
        surface_geom: name of the surface geom (a capsule or cylinder along z whose radius
            plus the tip sphere's radius is the circle's r); None if the model has none.
        tip_geom: name of the tip's sphere geom.
        edit: called on the MjSpec before it is compiled (scenario overrides).
        surface: the surface, if not the model's circle: a freeform one whose geom ``edit``
            made its proxy (``mjforce.world.freeform``).
        motors: called on the MjSpec after Pinocchio's model was taken from it, before MuJoCo's
            is compiled again: elastic joints in the truth alone (``mjforce.world.elastic``).

    Raises:
        InputError: the file is missing or unreadable, or lacks the tip site or the surface.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: model file not found")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # MuJoCo raises ValueError with its parser's message
        raise InputError(f"{path}: MuJoCo cannot read it: {str(e).splitlines()[0]}") from None
    if spec.site(tip_site) is None:
        raise InputError(f"{path}: no site named {tip_site!r} (the tip point)")
    if surface_geom is not None and spec.geom(surface_geom) is None:
        raise InputError(f"{path}: no geom named {surface_geom!r} (the surface)")
    if edit is not None:
        edit(spec)
    if surface_geom is not None:
        _add_contact_sensor(spec, surface_geom, tip_geom)
    try:
        mj = spec.compile()
    except Exception as e:
        raise InputError(f"{path}: MuJoCo cannot compile it: {str(e).splitlines()[0]}") from None
    _check_hinges(mj, path)
    pm = _pinocchio_from_mjcf_text(spec.to_xml(), path.parent)
    pm.gravity.linear = np.array(mj.opt.gravity)  # Pinocchio ignores <option gravity>
    if motors is not None:
        motors(spec)
        mj = spec.compile()
    robot = Robot(
        mj=mj,
        dynamics=Dynamics(pm, tip_site),
        tip_site=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, tip_site),
        source=path,
    )
    if pm.nv != mj.nu:
        raise InputError(f"{path}: Pinocchio sees {pm.nv} joints, MuJoCo {mj.nu} motors")
    robot.tip_geom = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, tip_geom)
    if robot.tip_geom >= 0:
        robot.tip_radius = float(mj.geom_size[robot.tip_geom, 0])
    if surface_geom is not None:
        g = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, surface_geom)
        if surface is not None:  # a freeform surface's proxy: placed by the loop
            robot.surface_geom, robot.surface = g, surface
        elif int(mj.geom_type[g]) not in (
            int(mujoco.mjtGeom.mjGEOM_CAPSULE),
            int(mujoco.mjtGeom.mjGEOM_CYLINDER),
        ):
            raise InputError(f"{path}: geom {surface_geom!r} must be a capsule or cylinder along z")
        elif mj.geom_bodyid[g] != 0:
            raise InputError(f"{path}: geom {surface_geom!r} must belong to the worldbody")
        else:
            robot.surface_geom = g
            centre = tuple(float(c) for c in mj.geom_pos[g, :2])
            robot.surface = Circle(centre, float(mj.geom_size[g, 0]) + robot.tip_radius)
        sensor = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SENSOR, CONTACT_SENSOR)
        robot.contact_sensor = int(mj.sensor_adr[sensor]) if sensor >= 0 else -1
    return robot


def _locked_joints(path: Path) -> tuple[str, ...]:
    """The joints LOCKED_JOINTS makes fixed in this URDF file (none for a user's own file)."""
    try:
        rel = Path(path).resolve().relative_to(example_robot_data_dir().resolve()).as_posix()
    except ValueError:
        return ()
    return LOCKED_JOINTS.get(rel, ())


def _urdf_without_meshes(path: Path) -> str:
    root = ET.parse(path).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    locked = _locked_joints(path)
    for joint in root.findall("joint"):
        if joint.get("name") in locked:  # a fixed joint: its child link rides on its parent
            joint.set("type", "fixed")
            for tag in ("limit", "mimic", "dynamics", "axis", "safety_controller"):
                for e in joint.findall(tag):
                    joint.remove(e)
        limit = joint.find("limit")
        # lower == upper means "no limit" in some URDFs; MuJoCo would warn and ignore it
        if limit is not None and limit.get("lower") is not None and limit.get("lower") == limit.get("upper"):
            for attr in ("lower", "upper"):
                del limit.attrib[attr]
    # keep every link a body, so that the tip link exists in MuJoCo as in Pinocchio
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true")
    return ET.tostring(root, encoding="unicode")


def load_urdf(path: str | Path, tip_link: str) -> Robot:
    """Load a URDF robot into MuJoCo and Pinocchio (fixed base, meshes dropped).

    A site named "tip" is added in MuJoCo at the origin of ``tip_link``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: URDF file not found")
    text = _urdf_without_meshes(path)
    spec = mujoco.MjSpec.from_string(text)
    body = spec.body(tip_link)
    if body is None:
        raise InputError(f"{path}: no link named {tip_link!r} (the tip)")
    body.add_site(name="tip", pos=[0, 0, 0])
    mj = spec.compile()
    _check_hinges(mj, path)
    pm = pin.buildModelFromXML(text)
    pm.gravity.linear = np.array(mj.opt.gravity)
    return Robot(
        mj=mj,
        dynamics=Dynamics(pm, tip_link),
        tip_site=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "tip"),
        source=path,
    )


def load_robot(name: str | Path | None = None) -> Robot:
    """The paper arm (None or "paper"), an example-robot-data robot by name, or a file."""
    if name is None or str(name) == "paper":
        return load_mjcf(PAPER_MODEL)
    if str(name) in EXAMPLE_ROBOTS:
        rel, tip = EXAMPLE_ROBOTS[str(name)]
        return load_urdf(example_robot_data_dir() / rel, tip)
    path = Path(name)
    if path.suffix.lower() == ".urdf":
        raise InputError(f"{path}: give a URDF robot by name, one of {sorted(EXAMPLE_ROBOTS)}")
    return load_mjcf(path, surface_geom=None if not _has_geom(path, "surface") else "surface")


def _has_geom(path: Path, name: str) -> bool:
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception:
        return True  # let load_mjcf report the problem
    return spec.geom(name) is not None
