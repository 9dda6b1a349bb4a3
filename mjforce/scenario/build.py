"""From a checked scenario to a ready ``Simulation``: model, surface, task and plugins.

Every problem that can be found before the run starts is found here, as an
``InputError`` naming the scenario file and the key: a model file that is
missing or lacks the tip site or the surface, plugin names that are not
installed, plugin parameters their Config rejects, task points off the
surface or out of reach.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mjforce.engine import force_dynamics, phases
from mjforce.engine.config import SimConfig
from mjforce.engine.simulation import Simulation
from mjforce.errors import InputError
from mjforce.instruments.actuators import Actuators
from mjforce.instruments.sensors import Sensors
from mjforce.instruments.wrist import Wrist
from mjforce.plugins.controller import ControllerContext
from mjforce.plugins.estimator import EstimatorContext
from mjforce.scenario.scenario import FREEFORM_KEYS, Scenario, plugin_config, plugin_error
from mjforce.scenario.schema import SCHEMA
from mjforce.world import contact, freeform, joint_friction, model_error, surface_error
from mjforce.world.contact import ContactModel
from mjforce.world.elastic import ElasticJoints, add_motors, check_layout
from mjforce.world.ik import PathIK
from mjforce.world.model import MODELS_DIR, Robot, load_mjcf, set_joint
from mjforce.world.surface import Arc, Circle, Curve, Cylinder, Plane, Sphere, Surface, Surface3
from mjforce.world.task import ContactTask, ForceProfile, FreeTask, SurfaceTask, Task, TwoLinkIK


def _surface3(sc: Scenario) -> Surface3:
    """The scenario's 3-D surface (surface.kind plane, sphere or cylinder)."""
    kind = sc["surface.kind"]
    need = {"plane": ("surface.position", "surface.normal"), "sphere": ("surface.position", "surface.radius"),
            "cylinder": ("surface.position", "surface.axis", "surface.radius")}[kind]  # fmt: skip
    for key in need:
        if sc[key] is None:
            raise InputError(f"{sc.where(key)}: {key}: a {kind} needs it")
    try:
        if kind == "plane":
            return Plane(sc["surface.position"], sc["surface.normal"])
        if kind == "sphere":
            return Sphere(sc["surface.position"], sc["surface.radius"])
        return Cylinder(sc["surface.position"], sc["surface.axis"], sc["surface.radius"])
    except ValueError as e:
        key = "surface.normal" if "normal" in str(e) else "surface.axis" if "axis" in str(e) else "surface.radius"
        raise InputError(f"{sc.where(key)}: {key}: {e}") from None


def heights_path(sc: Scenario) -> Path:
    """surface.file, a relative path taken beside the scenario file."""
    path = Path(sc["surface.file"])
    return sc.source.parent / path if not path.is_absolute() and sc.source is not None else path


def _heights(sc: Scenario) -> np.ndarray:
    """The height field's grid from surface.file (a .npy array, read with pickling off: a
    scenario never runs code)."""
    name = sc["surface.file"]
    path = heights_path(sc)
    if path.suffix.lower() != ".npy":
        raise InputError(f"{sc.where('surface.file')}: surface.file: {name!r} is not a .npy file")
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputError(f"{sc.where('surface.file')}: surface.file: {str(path)!r} not found") from None
    except (ValueError, OSError) as e:
        raise InputError(f"{sc.where('surface.file')}: surface.file: not a numpy array of heights "
                         f"({str(e).splitlines()[0]})") from None  # fmt: skip


#: keys that mean something only in a whole task (task.approach_m, or a freeform surface)
_WHOLE_TASK_KEYS = ("task.approach_speed_m_s", "task.retract_m", "task.contact_threshold_N", "task.force_ramp_s",
                    "targets.impact_peak_force_N", "targets.settle_time_s", "targets.rms_normal_used_error_deg",
                    "targets.contact_losses")  # fmt: skip


def _check_applicable(sc: Scenario) -> None:
    """A whole task's key set (to other than its default) without a whole task is a mistake, said
    as one (a key for one surface kind or force profile on another: at load, scenario.ONLY_FOR).
    The normal estimators' keys are let be without one: a study sets them for every scheme it
    compares, GPI's normal its own."""

    def set_(key: str) -> bool:  # set to other than its default (`mjforce show` writes the defaults out)
        return key in sc.origins and sc[key] != SCHEMA[key].default

    whole = sc["task.approach_m"] is not None or sc["surface.kind"] in FREEFORM_KEYS
    for key in _WHOLE_TASK_KEYS if not whole else ():
        if set_(key):
            raise InputError(f"{sc.where(key)}: {key}: only for a whole task (task.approach_m, or a freeform surface)")


def force_profile(sc: Scenario) -> ForceProfile:
    """lambda_d(t) from the scenario's force.* keys."""
    return ForceProfile(
        sc["force.profile"], sc["task.tf_s"], sc["force.value_N"], sc["force.table"], sc["force.step_N"],
        sc["force.step_at_s"], sc["force.chirp_amplitude_N"], sc["force.chirp_f0_Hz"], sc["force.chirp_f1_Hz"],
        sc["force.chirp_start_s"], sc["force.chirp_duration_s"],
    )  # fmt: skip


def freeform_of(sc: Scenario, dim: int) -> freeform.HeightSurface:
    """The scenario's freeform surface (surface.kind wave or heightfield), checked, for a task
    space of dim coordinates."""
    kind = sc["surface.kind"]
    for key in FREEFORM_KEYS[kind]:
        if sc[key] is None:
            raise InputError(f"{sc.where(key)}: {key}: a {kind} needs it")
    try:
        if kind == "wave":
            return freeform.Wave(sc["surface.level_m"], sc["surface.amplitude_m"], sc["surface.wavelength_m"],
                                 sc["surface.phase_rad"], dim)  # fmt: skip
        if dim != 3:
            raise InputError(f"{sc.where('surface.kind')}: surface.kind: a heightfield is 3-D (a URDF robot); "
                             "the planar arm takes a wave")  # fmt: skip
        return freeform.HeightField(_heights(sc), tuple(sc["surface.extent_m"]), sc["surface.base_m"])
    except InputError:  # already names its file and key
        raise
    except ValueError as e:
        key = "surface." + str(e).split(":", 1)[0]
        raise InputError(f"{sc.where(key)}: {key}: {str(e).split(':', 1)[1].strip()}") from None


def _urdf_scene(sc: Scenario) -> Robot:
    """A URDF robot (robot.name) with its tool and the 3-D surface (mjforce.world.scene)."""
    from mjforce.world.scene import Tool, compose

    if sc["surface.kind"] == "circle":
        raise InputError(f"{sc.where('surface.kind')}: surface.kind: a URDF robot needs a plane, sphere or cylinder")
    _check_applicable(sc)
    if sc["robot.tool_link"] is None:
        raise InputError(f"{sc.where('robot.tool_link')}: robot.tool_link: missing (the link that carries the tip)")
    tool = Tool(sc["robot.tool_link"], sc["robot.tool_offset"], sc["robot.tip_radius"])
    surface = freeform_of(sc, 3) if sc["surface.kind"] in FREEFORM_KEYS else _surface3(sc)
    name = sc["robot.name"]
    beside = sc.source.parent / name if sc.source is not None else None
    if beside is not None and not Path(name).is_absolute() and beside.is_file():
        name = str(beside)  # a robot file beside the scenario
    wrist = wrist_of(sc)
    try:
        return compose(name, tool, surface, sc["model.joint_damping"], sc["model.joint_coulomb"],
                       sc["surface.friction"], wrist, _motors(sc))  # fmt: skip
    except _Said:
        raise
    except InputError as e:  # "<key>: <problem>" for the scenario's keys, else the robot file's problem
        msg = str(e)
        keys = (
            "model.joint_damping",
            "model.joint_coulomb",
            "surface.radius",
            "robot.tool_link",
            "robot.tip_radius",
            "surface.kind",
        )
        key = next((k for k in keys if msg.startswith(k)), None)
        said = msg if key is not None else f"robot.name: {msg}"
        raise InputError(f"{sc.where(key or 'robot.name')}: {said}") from None


class _Said(InputError):
    """A problem that already names its file and key (not to be put under model.file)."""


#: keys that belong to one kind of robot: a URDF robot's scene, or the MJCF planar arm
_URDF_ONLY = ("robot.tool_link", "robot.tool_offset", "robot.tip_radius", "surface.position", "surface.normal",
              "surface.axis", "task.orientation", "task.q_guess")  # fmt: skip
_MJCF_ONLY = ("model.file", "surface.centre", "task.elbow")


def load_model(sc: Scenario) -> Robot:
    """The scenario's robot and surface: the composed scene of a URDF robot (robot.name), or
    the MJCF model file with the scenario's surface and friction written into it."""
    urdf = sc["robot.name"] is not None
    for key in _MJCF_ONLY if urdf else _URDF_ONLY:
        if key in sc.origins:
            what = "the MJCF planar arm (no robot.name)" if urdf else "a URDF robot (robot.name)"
            raise InputError(f"{sc.where(key)}: {key}: only for {what}")
    if urdf:
        return _urdf_scene(sc)
    if sc["sensors.force_kind"] == "wrist":
        k = "sensors.force_kind"
        raise InputError(f"{sc.where(k)}: {k}: a wrist sensor needs a URDF robot's scene (robot.name); the "
                         "planar arm's force is its contact's")  # fmt: skip
    wave = freeform_of(sc, 2) if sc["surface.kind"] == "wave" else None
    if sc["surface.kind"] not in ("circle", "wave"):
        raise InputError(
            f"{sc.where('surface.kind')}: surface.kind: the MJCF model carries its circle, or a wave in its "
            "plane; 3-D surfaces go with a URDF robot (robot.name)"
        )
    _check_applicable(sc)
    path = sc.model_path()
    if not path.is_file():
        beside = f"beside {sc.source.parent} nor " if sc.source is not None else ""
        raise InputError(
            f"{sc.where('model.file')}: model.file: {sc['model.file']!r} not found {beside}in {MODELS_DIR}"
        )

    def edit(spec: mujoco.MjSpec) -> None:
        joints = [j for j in spec.joints]
        for key, attr in (
            ("model.joint_damping", "damping"),
            ("model.joint_coulomb", "frictionloss"),
        ):
            vals = sc[key]
            if vals is None:
                continue
            if len(vals) != len(joints):
                raise _Said(f"{sc.where(key)}: {key}: {len(vals)} values for {len(joints)} joints")
            for j, val in zip(joints, vals, strict=True):
                set_joint(j, attr, val)
        geom = spec.geom("surface")
        tip = spec.geom("tip")
        tip_r = float(tip.size[0]) if tip is not None else 0.0
        if wave is not None and geom is not None:  # the circle makes way for the wave's proxy
            try:
                wave.check_tip(tip_r)
            except ValueError as e:
                raise _Said(f"{sc.where('surface.amplitude_m')}: surface.amplitude_m: {e}") from None
            spec.delete(geom)
            freeform.add_proxy(spec)
            geom = None
        if geom is not None:
            if sc["surface.centre"] is not None:
                geom.pos = [*sc["surface.centre"], geom.pos[2]]
            if sc["surface.radius"] is not None:
                if sc["surface.radius"] <= tip_r:
                    raise _Said(f"{sc.where('surface.radius')}: surface.radius: must exceed the tip radius {tip_r:g} m")
                geom.size = [sc["surface.radius"] - tip_r, *geom.size[1:]]
        mu = sc["surface.friction"]
        for pair in spec.pairs:
            pair.friction = [mu, mu, *pair.friction[2:]]
            pair.condim = 3 if mu > 0 else 1

    try:
        return load_mjcf(path, edit=edit, surface=wave, motors=_motors(sc))
    except _Said:
        raise
    except InputError as e:
        raise InputError(f"{sc.where('model.file')}: model.file: {e}") from None


def build_task(
    sc: Scenario,
    robot: Robot,
    surface: Surface,
    start: np.ndarray | None = None,
    end: np.ndarray | None = None,
    phased: bool = False,
) -> Task:
    """The task on ``surface`` from task.start to task.end, or between the points given (a
    surface error's plan): the path on the surface (``Surface.path``), the force profile, and
    the joints by inverse kinematics, in closed form for the planar arm (which may also move
    freely, task.kind = "free"), or computed ahead along the path for a URDF robot. ``phased``:
    the whole task, approach to retract (``ContactTask``)."""
    planar = not isinstance(surface, Surface3)
    if not planar:
        if sc["task.kind"] != "surface":
            raise InputError(f"{sc.where('task.kind')}: task.kind: a URDF robot's task is on the surface")
        for key in ("task.start", "task.end"):
            if len(sc[key]) != 3:
                raise InputError(f"{sc.where(key)}: {key}: a 3-D surface needs [x, y, z], got {len(sc[key])} numbers")
    start = np.asarray(sc["task.start"] if start is None else start, dtype=float)
    end = np.asarray(sc["task.end"] if end is None else end, dtype=float)
    if planar:
        try:
            ik = TwoLinkIK(robot.dynamics, sc["task.elbow"])
        except ValueError as e:
            raise InputError(f"{sc.where('model.file')}: model.file: {e}") from None
        for key, p in (("task.start", start), ("task.end", end)):
            if not ik.reachable(p):
                point = ", ".join(f"{float(c):g}" for c in p)
                raise InputError(f"{sc.where(key)}: {key}: ({point}) m is out of the arm's reach")
        if sc["task.kind"] == "free":
            return FreeTask(start, end, sc["task.tf_s"], ik)
    try:
        path = surface.path(start, end)
    except ValueError as e:
        key = "task.start" if "start" in str(e) else "task.end"
        on = " (the plan's: a freeform surface's nominal)" if "from the surface" in str(e) and phased else ""
        raise InputError(f"{sc.where(key)}: {key}: {e}{on}") from None
    force = force_profile(sc)
    if not planar:
        guess = sc["task.q_guess"]
        if guess is None or len(guess) != robot.n:
            got = "missing" if guess is None else f"{len(guess)} values"
            raise InputError(f"{sc.where('task.q_guess')}: task.q_guess: {got}; give {robot.n} joint positions, rad")

        def path_ik(curve: Curve, q: np.ndarray | None, heading: np.ndarray | None = None) -> PathIK:
            first = np.asarray(guess) if q is None else q
            return PathIK(robot.dynamics, surface, curve, first, sc["task.orientation"], heading=heading,
                          posture=np.asarray(guess, dtype=float))  # fmt: skip

        try:
            if phased:  # the three parts' inverse kinematics, each made by the task
                return _contact_task(sc, path, surface, force, path_ik)
            ik = path_ik(path, None)
        except ValueError as e:
            raise InputError(f"{sc.where('task.start')}: task.start/task.end: {e} (see also task.q_guess)") from None
    if phased:
        return _contact_task(sc, path, surface, force, ik)
    return SurfaceTask(path, sc["task.tf_s"], force, ik)


def _contact_task(sc: Scenario, path: Curve | Arc, surface: Surface, force: ForceProfile, ik: Any) -> ContactTask:
    """The whole task: approach, contact, slide, retract (``ContactTask``), from the task.* keys."""
    a = sc["task.approach_m"] or 0.0
    retract = sc["task.retract_m"] if sc["task.retract_m"] is not None else a
    return ContactTask(path, surface, sc["task.tf_s"], force, ik, a, sc["task.approach_speed_m_s"], retract)


def _plugin(sc: Scenario, kind: str, context: Any) -> Any:
    """The scenario's plugin of this kind, made with its context: its Config checked at load
    (``scenario.plugin_config``), what only the context can check (a length per joint) here."""
    cls, config = plugin_config(sc, kind)
    try:
        return cls(config, context)
    except (ValueError, TypeError) as e:
        raise plugin_error(sc, kind, cls, e) from None


def _per_joint(sc: Scenario, key: str, n: int, default: float) -> tuple[float, ...]:
    v = sc[key]
    if v is None:
        return (default,) * n
    if len(v) not in (1, n):
        raise InputError(f"{sc.where(key)}: {key}: {len(v)} values for {n} joints (give one, or one per joint)")
    return tuple(v) * (n if len(v) == 1 else 1)


#: the elastic joints' keys other than the stiffness, which they need
ELASTIC_KEYS = ("actuators.joint_damping_Nms_per_rad", "actuators.rotor_inertia_kg_m2", "actuators.encoder_side",
                "actuators.joint_damping_ratio")  # fmt: skip


def elastic_of(sc: Scenario, n: int) -> ElasticJoints | None:
    """The scenario's flexible joints (mjforce.world.elastic), checked; None for rigid ones."""
    stiff = "actuators.joint_stiffness_Nm_per_rad"
    if sc[stiff] is None:
        for key in ELASTIC_KEYS:
            if sc[key] != SCHEMA[key].default:
                raise _Said(f"{sc.where(key)}: {key}: only for elastic joints ({stiff})")
        return None
    inertia = "actuators.rotor_inertia_kg_m2"
    if sc[inertia] is None:
        raise _Said(f"{sc.where(stiff)}: {inertia}: elastic joints need their motors' rotor inertia (link side, "
                    "kg m^2; one, or one per joint)")  # fmt: skip
    damping, ratio = "actuators.joint_damping_Nms_per_rad", "actuators.joint_damping_ratio"
    if sc[damping] is not None and sc[ratio] is not None:
        raise _Said(f"{sc.where(ratio)}: {ratio}: give the spring's damping once ({damping} or this)")
    try:
        K, J = _per_joint(sc, stiff, n, 0.0), _per_joint(sc, inertia, n, 0.0)
        side = sc["actuators.encoder_side"]
        if sc[ratio] is not None:  # zeta of the motor's own mode on its spring
            ej = ElasticJoints.from_ratio(K, _per_joint(sc, ratio, n, 0.0), J, side)
        else:
            ej = ElasticJoints(K, _per_joint(sc, damping, n, 0.0), J, side)
    except InputError as e:
        raise _Said(str(e)) from None
    wrong = ej.check()
    if wrong:
        key = "actuators." + wrong.split(":", 1)[0]
        raise _Said(f"{sc.where(key)}: actuators.{wrong}")
    return ej


def _elastic_checked(sc: Scenario, robot: Robot, q0: np.ndarray) -> ElasticJoints | None:
    """The flexible joints, their springs checked against MuJoCo's step at the start posture q0
    (each spring's mode with its motor and link alone: mjforce.world.elastic)."""
    ej = elastic_of(sc, robot.n)
    if ej is None:
        return None
    wrong = check_layout(robot.mj, robot.n)  # the loop reads the links at 0..n-1, the motors after
    if wrong:
        raise InputError(f"{sc.where('robot.name')}: {wrong}")
    h = sc["simulation.physics_dt_s"]
    limit = ej.stiffness_limit_Nm_per_rad(joint_friction.effective_inv_inertia(robot.mj, q0), h)
    over = [j for j in range(robot.n) if ej.stiffness_Nm_per_rad[j] > limit[j]]
    if over:
        key, j = "actuators.joint_stiffness_Nm_per_rad", over[0]
        raise InputError(f"{sc.where(key)}: {key}: joint {j + 1}'s {ej.stiffness_Nm_per_rad[j]:g} N m/rad is too "
                         f"stiff to integrate faithfully at simulation.physics_dt_s = {h:g} s (at most "
                         f"{limit[j]:.3g} N m/rad with its rotor inertia: mjforce.world.elastic); a smaller "
                         "physics step, or leave it unset for a rigid joint")  # fmt: skip
    return ej


def _motors(sc: Scenario) -> Callable[[mujoco.MjSpec], None] | None:
    """The truth's edit that makes the joints elastic (mjforce.world.elastic), or None."""
    if sc["actuators.joint_stiffness_Nm_per_rad"] is None:
        elastic_of(sc, 0)  # its other keys without it: said as a mistake
        return None

    def motors(spec: mujoco.MjSpec) -> None:
        ej = elastic_of(sc, len(spec.joints))
        assert ej is not None
        add_motors(spec, ej)

    return motors


def wrist_of(sc: Scenario) -> Wrist | None:
    """The wrist sensor and its tool (``sensors.force_kind = "wrist"``), its parameters not yet
    identified; None for the contact reading."""
    if sc["sensors.force_kind"] != "wrist":
        return None
    if not sc["sensors.force_sensor"]:
        k = "sensors.force_kind"
        raise InputError(f"{sc.where(k)}: {k}: 'wrist' is a force sensor, but sensors.force_sensor is false")
    if sc["sensors.tool_mass_kg"] + sc["sensors.tool_mass_error_kg"] < 0:
        k = "sensors.tool_mass_error_kg"
        raise InputError(f"{sc.where(k)}: {k}: the given mass would be below 0 kg")
    inertia = sc["sensors.tool_inertia_kg_m2"]
    wrist = Wrist(
        tool_mass_kg=sc["sensors.tool_mass_kg"],
        tool_com_m=tuple(sc["sensors.tool_com_m"]),
        tool_inertia_kg_m2=None if inertia is None else tuple(inertia),
        bias_N=sc["sensors.force_bias_N"],
        bias_drift_N_per_sqrt_s=sc["sensors.force_bias_drift_N_per_sqrt_s"],
        thermal_drift_N=sc["sensors.force_thermal_drift_N"],
        thermal_time_s=sc["sensors.force_thermal_time_s"],
        sample_rate_hz=sc["sensors.force_sample_rate_hz"],
        compensation=sc["sensors.tool_compensation"],
        mass_error_kg=sc["sensors.tool_mass_error_kg"],
        noise_N=sc["sensors.force_noise_N"],
        gaussian=sc["sensors.noise"] == "gaussian",
    )
    try:
        wrist.hold_steps(sc["simulation.control_dt_s"])
    except ValueError as e:
        k = "sensors.force_sample_rate_hz"
        raise InputError(f"{sc.where(k)}: {k}: {e}") from None
    return wrist


def _instruments(sc: Scenario, n: int) -> tuple[Sensors, Actuators]:
    """The sensor and actuator models of the scenario (mjforce.instruments); with a wrist sensor
    the force's bias and noise are on its axes (mjforce.instruments.wrist), not in the scalar chain."""
    wrist = sc["sensors.force_kind"] == "wrist"
    sensors = Sensors(
        force_sensor=sc["sensors.force_sensor"],
        encoder_counts_per_rev=_per_joint(sc, "sensors.encoder_counts_per_rev", n, 0.0),
        noise=sc["sensors.noise"],
        position_noise_rad=sc["sensors.position_noise_rad"],
        force_noise_N=0.0 if wrist else sc["sensors.force_noise_N"],
        force_bias_N=0.0 if wrist else sc["sensors.force_bias_N"],
        force_bandwidth_hz=sc["sensors.force_bandwidth_hz"],
        force_range_N=math.inf if sc["sensors.force_range_N"] is None else sc["sensors.force_range_N"],
        force_resolution_N=sc["sensors.force_resolution_N"],
        position_delay_steps=sc["sensors.position_delay_steps"],
        force_delay_steps=sc["sensors.force_delay_steps"],
    )
    actuators = Actuators(
        torque_limit_Nm=_per_joint(sc, "actuators.torque_limit_Nm", n, math.inf),
        torque_resolution_Nm=sc["actuators.torque_resolution_Nm"],
        bandwidth_hz=sc["actuators.bandwidth_hz"],
        delay_steps=sc["actuators.delay_steps"],
        known_delay_steps=sc["actuators.known_delay_steps"],
    )
    return sensors, actuators


def _keyed(sc: Scenario, section: str, e: ValueError) -> InputError:
    """A ValueError that starts with a key of ``section`` ("radius_scale: ...") as the one-line
    error naming where that key was set."""
    key = f"{section}.{str(e).split(':', 1)[0]}"
    return InputError(f"{sc.where(key)}: {section}.{e}")


def surface_error_of(sc: Scenario) -> surface_error.SurfaceError:
    """The scenario's surface error (mjforce.world.surface_error)."""
    return surface_error.SurfaceError(
        offset_m=sc["surface_error.offset_m"],
        radius_scale=sc["surface_error.radius_scale"],
        tilt_deg=sc["surface_error.tilt_deg"],
    )


def _planned(sc: Scenario, robot: Robot, surface: Surface) -> tuple[Surface, Task, np.ndarray | None]:
    """The surface the plan assumes, the task on it, and the start posture (None: the plan's).
    With a surface error the plan runs on the assumed surface between the points nearest the
    task's ends, and the tip starts on the true surface (mjforce.world.surface_error)."""
    err = surface_error_of(sc)
    if isinstance(surface, freeform.HeightSurface):  # the plan runs on the nominal; the tip starts off it
        if sc["task.kind"] != "surface":
            raise InputError(f"{sc.where('task.kind')}: task.kind: a freeform surface's task is on it")
        if not err.exact:
            key = next(k for k in ("surface_error.offset_m", "surface_error.radius_scale", "surface_error.tilt_deg")
                       if k in sc.origins)  # fmt: skip
            raise InputError(f"{sc.where(key)}: {key}: a freeform surface is unknown to the plan already")
        nominal = surface.nominal()
        task = build_task(sc, robot, nominal, phased=True)
        if sc["task.approach_m"] is not None:
            return nominal, task, None
        start = np.asarray(sc["task.start"], dtype=float)  # no approach: the tip starts on the true surface
        return nominal, task, surface_error.start_posture(robot.dynamics, task.reference(0.0).qd,
                                                          surface.closest_point(start))  # fmt: skip
    phased = sc["task.approach_m"] is not None
    if phased and sc["task.kind"] != "surface":
        raise InputError(f"{sc.where('task.approach_m')}: task.approach_m: only for a task on the surface")
    if err.exact or sc["task.kind"] != "surface":
        return surface, build_task(sc, robot, surface, phased=phased), None
    start, end = np.asarray(sc["task.start"], dtype=float), np.asarray(sc["task.end"], dtype=float)
    try:
        plan_surface = surface_error.assumed(surface, start, end, err)
    except ValueError as e:
        raise _keyed(sc, "surface_error", e) from None
    task = build_task(sc, robot, plan_surface, plan_surface.closest_point(start), plan_surface.closest_point(end),
                      phased)  # fmt: skip
    if phased:
        return plan_surface, task, None
    q0 = surface_error.start_posture(robot.dynamics, task.reference(0.0).qd, surface.closest_point(start))
    return plan_surface, task, q0


def model_error_of(sc: Scenario) -> model_error.ModelError:
    """The scenario's model error (mjforce.world.model_error)."""
    damping, coulomb = sc["model_error.joint_damping"], sc["model_error.joint_coulomb"]
    return model_error.ModelError(
        payload_kg=sc["model_error.payload_kg"],
        payload_offset_m=tuple(sc["model_error.payload_offset_m"]),
        mass_scale=tuple(sc["model_error.mass_scale"]),
        inertia_scale=tuple(sc["model_error.inertia_scale"]),
        com_offset_m=tuple(sc["model_error.com_offset_m"]),
        joint_damping=None if damping is None else tuple(damping),
        joint_coulomb=None if coulomb is None else tuple(coulomb),
    )


def _model_error(sc: Scenario, robot: Robot) -> Robot:
    """The robot with the model its plugins see made to differ from the truth, if the scenario says so."""
    err = model_error_of(sc)
    try:
        model_error.check(err, robot.n)
        if err.exact:
            return robot
        if err.payload_kg:  # the truth carries it (mjforce.world.model_error)
            model_error.add_payload(robot.mj, robot.tip_site, err.payload_kg, err.payload_offset_m)
        return dataclasses.replace(robot, dynamics=model_error.perturbed(robot.dynamics, err))
    except ValueError as e:
        raise _keyed(sc, "model_error", e) from None


def contact_model(sc: Scenario) -> ContactModel:
    """The scenario's tip-surface contact (mjforce.world.contact)."""
    return ContactModel(
        friction=sc["surface.friction"],
        cone=sc["contact.cone"],
        impratio=sc["contact.impratio"],
        noslip_iterations=sc["contact.noslip_iterations"],
        friction_damping_per_s=sc["contact.friction_damping_per_s"],
        impedance=sc["contact.impedance"],
        stiffness_N_per_m=sc["surface.stiffness_N_per_m"],
        damping_ratio=sc["surface.damping_ratio"],
    )


#: each friction law's own keys (model.joint_*), and the law's field they fill
_LAW_KEYS = {
    "model.joint_static_friction": (("stribeck", "lugre"), "static_Nm"),
    "model.joint_stribeck_velocity_rad_s": (("stribeck", "lugre"), "stribeck_velocity_rad_s"),
    "model.joint_bristle_stiffness": (("lugre",), "bristle_stiffness_Nm_per_rad"),
    "model.joint_bristle_damping": (("lugre",), "bristle_damping_Nms_per_rad"),
    "model.joint_presliding_elastic_ratio": (("lugre",), "elastic_ratio"),
    "model.joint_sigmoid_amplitude": (("sigmoid",), "sigmoid_amplitude_Nm"),
    "model.joint_sigmoid_steepness_s_per_rad": (("sigmoid",), "sigmoid_steepness_s_per_rad"),
    "model.joint_sigmoid_offset_rad_s": (("sigmoid",), "sigmoid_offset_rad_s"),
}


def joint_friction_of(sc: Scenario, robot: Robot, q0: np.ndarray) -> joint_friction.JointFriction:
    """The scenario's joint friction law in the truth, its defaults filled in at the start posture
    ``q0`` and checked (mjforce.world.joint_friction); the Coulomb level is the model's frictionloss."""
    law, n = sc["model.joint_friction_law"], robot.n
    fields: dict[str, tuple[float, ...]] = {}
    for key, (laws, name) in _LAW_KEYS.items():
        if sc[key] is None:
            continue
        if law not in laws:
            raise InputError(f"{sc.where(key)}: {key}: only for model.joint_friction_law "
                             f"{' or '.join(map(repr, laws))}, not {law!r}")  # fmt: skip
        fields[name] = _per_joint(sc, key, n, 0.0)
    if law == "sigmoid" and n not in joint_friction.PANDA_JOINTS:
        for key, (_, name) in _LAW_KEYS.items():
            if "sigmoid" in key and name not in fields:
                raise InputError(f"{sc.where(key)}: {key}: the sigmoid law needs it for a robot of {n} joints "
                                 "(one value, or one per joint; the Panda's: docs/friction-and-errors.md)")  # fmt: skip
    coulomb = tuple(float(c) for c in robot.mj.dof_frictionloss[:n])
    jf = joint_friction.JointFriction(law, coulomb, **fields)
    if not jf.applied:  # Coulomb's law: MuJoCo's own frictionloss, nothing to fill in or check
        return jf
    inv_inertia = joint_friction.effective_inv_inertia(robot.mj, q0)
    jf = joint_friction.with_defaults(jf, inv_inertia)
    wrong = joint_friction.check(jf, inv_inertia, sc["simulation.physics_dt_s"])
    if wrong:
        key = wrong.split(":", 1)[0]
        raise InputError(f"{sc.where(key)}: {wrong}")
    return jf


def plan_inv_masses(robot: Robot, surface: Surface, task: Task, samples: int = 101) -> tuple[float, float]:
    """The tip's inverse effective normal mass A_nn (1/kg) at the plan's start posture, and its
    largest value along the plan (``samples`` postures): what a set stiffness is tuned on and
    what bounds it (mjforce.world.contact)."""
    qs = task.table(np.linspace(0.0, task.tf, samples)).qd
    masses, d = [], mujoco.MjData(robot.mj)
    for q in qs:
        x = robot.dynamics.tip_position(q)[: surface.dim]
        masses.append(contact.normal_inv_mass(robot.mj, q, robot.tip_site, surface.normal(x), d))
    return masses[0], max(masses)


def _contact(sc: Scenario, robot: Robot, surface: Surface, task: Task) -> None:
    """Write the scenario's contact model into the robot's MuJoCo model (a set stiffness needs the
    tip's effective mass along the plan, so this comes after the task)."""
    pair = contact.pair_of(robot.mj, robot.surface_geom, robot.tip_geom)
    if pair < 0:
        return  # a model without the tip-surface pair: nothing to tune
    cm = contact_model(sc)
    inv_mass = None
    if cm.stiffness_N_per_m is not None:
        inv_mass, lightest = plan_inv_masses(robot, surface, task)
        limit = contact.stiffness_limit_N_per_m(inv_mass, sc["simulation.physics_dt_s"], lightest, cm.damping_ratio)
        if cm.stiffness_N_per_m > limit:
            key = "surface.stiffness_N_per_m"
            raise InputError(
                f"{sc.where(key)}: {key}: {cm.stiffness_N_per_m:g} N/m is too stiff to integrate at "
                f"simulation.physics_dt_s = {sc['simulation.physics_dt_s']:g} s (at most {limit:.3g} N/m); "
                "leave it unset for the rigid contact"
            )
    contact.apply(robot.mj, pair, cm, inv_mass)


def build(sc: Scenario) -> Simulation:
    """Everything a run needs, checked."""
    robot = load_model(sc)
    if robot.surface is None:
        raise InputError(f"{sc.where('model.file')}: model.file: the model has no surface")
    if isinstance(robot.surface, Circle) and (len(sc["task.start"]) != 2 or len(sc["task.end"]) != 2):
        key = "task.start" if len(sc["task.start"]) != 2 else "task.end"
        raise InputError(f"{sc.where(key)}: {key}: the planar arm's points are [x, y]")
    surface = robot.surface
    plan_surface, task, q0 = _planned(sc, robot, surface)
    robot = _model_error(sc, robot)  # after the plan: the kinematics are the truth's either way
    dt = sc["simulation.control_dt_s"]
    sensors, actuators = _instruments(sc, robot.n)  # the estimator is told the encoders' precision
    context = EstimatorContext(robot.dynamics, dt, surface.dim, sensors.position_std_rad(robot.n))
    estimator = _plugin(sc, "estimator", context)
    if type(estimator).needs_velocity:
        raise InputError(
            f"{sc.where('estimator.name')}: estimator.name: {sc['estimator.name']!r} needs a velocity from another "
            "estimator: make it the [observer] and name a velocity estimator here"
        )
    observer = _plugin(sc, "observer", context) if sc["observer.name"] is not None else None
    # the truth's springs, checked; a plugin that asks for the elastic model is told them
    elastic = _elastic_checked(sc, robot, task.reference(0.0).qd if q0 is None else q0)
    stiffness = elastic.stiffness_Nm_per_rad if elastic is not None and elastic.motor_encoders else ()
    controller = _plugin(sc, "controller", ControllerContext(robot.dynamics, dt, surface.dim, (), stiffness))
    _check_sources(sc, estimator, observer)
    if observer is not None:
        _check_terms(sc, estimator, observer)
    if type(controller).needs_force and sc["controller.force_source"] == "none":
        where = sc.where("controller.force_source")
        raise InputError(f"{where}: controller.force_source: {sc['controller.name']!r} needs a force")
    if type(controller).needs_normal and sc["controller.normal_source"] == "none":
        where = sc.where("controller.normal_source")
        raise InputError(f"{where}: controller.normal_source: {sc['controller.name']!r} needs a normal")
    if sc["task.approach_m"] is not None and not type(controller).whole_tasks:
        raise InputError(
            f"{sc.where('controller.name')}: controller.name: {sc['controller.name']!r} does not run a "
            "whole task (task.approach_m: the approach and the contact switch) yet; the hybrid law does"
        )
    _contact(sc, robot, surface, task)
    whole = isinstance(task, ContactTask)
    freeform_truth = isinstance(surface, freeform.HeightSurface)
    friction = joint_friction_of(sc, robot, task.reference(0.0).qd if q0 is None else q0)
    joint_friction.apply(robot.mj, friction)
    phase_params: tuple[float, ...] = ()
    if whole:  # the plan's joints and tip where the slide begins, held from contact until then
        at_slide = task.reference(task.t_slide)
        phase_params = tuple(phases.params(sc["task.contact_threshold_N"], sc["task.force_ramp_s"], task.t_slide,
                                           task.t_retract, at_slide.qd, at_slide.xd))  # fmt: skip
    cfg = SimConfig(
        physics_dt_s=sc["simulation.physics_dt_s"],
        control_dt_s=dt,
        duration_s=sc["simulation.duration_s"],
        force_source=sc["controller.force_source"],
        normal_source=sc["controller.normal_source"],
        force_projection=sc["controller.force_projection"],
        sensors=sensors,
        actuators=actuators,
        seed=sc["seed"],
        max_joint_velocity_rad_s=sc["simulation.max_joint_velocity_rad_s"],
        record_every=sc["simulation.record_every"],
        contact_loss_limit_s=sc["simulation.contact_loss_limit_s"],
        contact_loss_fails=sc["simulation.contact_loss_fails"],
        t_eval_s=task.t_slide if whole else sc["simulation.t_eval_s"],
        loop=sc["simulation.loop"],
        joint_friction=friction,
        t_end_s=task.t_retract if whole else math.inf,
        proxy=tuple(freeform.proxy_params(robot.mj, robot.tip_radius)) if freeform_truth else (),
        phases=phase_params,
        normal_bandwidth_hz=sc["controller.normal_bandwidth_hz"],
        normal_speed_m_s=sc["controller.normal_speed_m_s"],
        normal_start=tuple(plan_surface.normal(task.reference(0.0).xd if not whole else task.arc.point(0.0))),
        force_dynamics=tuple(force_dynamics.params(getattr(task, "force", None), task.t_slide if whole else 0.0)),
        elastic=elastic,
    )
    if robot.ft_sensor >= 0:  # the tool identified at rest where the run starts (or given and tared)
        start = task.reference(0.0).qd if q0 is None else q0
        try:
            wrist = wrist_of(sc).identify(robot.mj, robot.ft_sensor, robot.ft_site, start, sc["seed"])
        except ValueError as e:
            k = "sensors.tool_compensation"
            raise InputError(f"{sc.where(k)}: {k}: {e}") from None
        cfg = dataclasses.replace(cfg, wrist=wrist)
    return Simulation(robot, surface, task, estimator, controller, cfg, q0, plan_surface, observer)


def _check_terms(sc: Scenario, estimator: Any, observer: Any) -> None:
    """The loop computes one C(q, v) v + g(q) a step, at the point one plugin asks: the
    estimator and its observer cannot both ask for it."""
    kernels = [p.kernel() for p in (estimator, observer)]
    if all(k is not None and "bias" in k.terms for k in kernels):
        raise InputError(
            f"{sc.where('observer.name')}: observer.name: {sc['observer.name']!r} and the estimator "
            f"{sc['estimator.name']!r} both need the model term C(q, v) v + g(q) at their own point; "
            "give one of them a model-free estimator"
        )


def _check_sources(sc: Scenario, estimator: Any, observer: Any) -> None:
    """The controller's force and normal come from a plugin that estimates them."""
    plugins = {"estimator": estimator, "observer": observer}
    for key, what, attr in (("controller.force_source", "force", "estimates_force"),
                            ("controller.normal_source", "normal", "estimates_normal")):  # fmt: skip
        source = sc[key]
        if source not in plugins:
            continue
        plugin = plugins[source]
        if plugin is None:
            raise InputError(f'{sc.where(key)}: {key}: "observer" needs an [observer] (observer.name)')
        if not getattr(type(plugin), attr):
            raise InputError(
                f"{sc.where(key)}: {key}: the {source} {sc[source + '.name']!r} does not estimate the {what}"
            )
    if sc["controller.force_projection"] == "normal":  # an estimate's vector along a normal: both needed
        key = "controller.force_projection"
        if sc["controller.force_source"] not in plugins:
            raise InputError(f"{sc.where(key)}: {key}: 'normal' projects an estimated force vector; "
                             f"controller.force_source is {sc['controller.force_source']!r}, not 'estimator' or "
                             "'observer'")  # fmt: skip
        if sc["controller.normal_source"] == "none":
            raise InputError(f"{sc.where(key)}: {key}: 'normal' needs a normal (controller.normal_source is 'none')")
