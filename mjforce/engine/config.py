"""The settings of one run of the loop: rates, sources, instruments and safety limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mjforce.instruments.actuators import Actuators
from mjforce.instruments.sensors import Sensors
from mjforce.instruments.wrist import Wrist
from mjforce.world.elastic import ElasticJoints
from mjforce.world.joint_friction import JointFriction

#: how the estimator and controller run: "auto" (the fast path when both have a kernel), or one
LOOPS = ("auto", "fast", "python")
#: where the controller's force comes from (the observer: the scenario's second estimator)
FORCE_SOURCES = ("sensor", "estimator", "none", "observer")
#: where its surface normal comes from: the (assumed) surface, the estimator, none, the observer;
#: or a normal estimator of the sources stage: from the measured force with the friction taken
#: out, from the tip's motion, both (``mjforce.engine.normals``)
NORMAL_SOURCES = ("surface", "estimator", "none", "observer", "force", "motion", "fused")
#: what an estimated force is to the controller: its norm (eq. 19), or its part along the normal used
FORCE_PROJECTIONS = ("norm", "normal")


@dataclass(frozen=True)
class SimConfig:
    """Rates, sources and safety limits of one run (SI).

    Attributes:
        physics_dt_s: MuJoCo's time step.
        control_dt_s: control period; a whole multiple of physics_dt_s.
        duration_s: simulated time.
        force_source: where the controller's force comes from: "sensor", "estimator", "observer",
            "none".
        normal_source: where its surface normal comes from: "surface" (known), "estimator",
            "observer", "none".
        force_projection: an estimated force as the controller gets it: "norm" (eq. 19: with
            surface friction it holds the friction force too) or "normal" (the estimate's force
            vector along the normal of normal_source).
        sensors, actuators: the measurement and motor models (``mjforce.instruments``).
        seed: seed of the noise generators (one stream per signal).
        max_joint_velocity_rad_s: a faster joint means the run diverged.
        record_every: record one control step in this many (long runs); 1 records all.
        contact_loss_limit_s: in a contact task, this much time out of contact in all (after the
            first 0.1 s) is reported: a warning, or the end of the run if contact_loss_fails.
        contact_loss_fails: losing contact that long ends the run with status "contact_lost".
        t_eval_s: the metrics' window starts here, s.
        loop: "auto" (the fast path when both plugins have a kernel), "fast" or "python".
        joint_friction: the truth's joint friction law (``mjforce.world.joint_friction``).
        t_end_s: the metrics' window ends here, s (a whole task: its slide's end).
        proxy: a freeform surface's proxy in MuJoCo (``mjforce.world.freeform.proxy_params``;
            empty: none).
        phases: a whole task's phase parameters (``mjforce.engine.phases.params``; empty: none).
        normal_bandwidth_hz, normal_speed_m_s: the normal estimators' low-pass and the speed
            above which they trust the tip's direction of motion (``mjforce.engine.normals``).
        normal_start: the normal estimators' start, the plan's normal at its start (task space).
        force_dynamics: a step or chirp force profile's measurement (``mjforce.engine.force_dynamics.params``;
            empty: none).
        wrist: the wrist force/torque sensor, its tool's parameters identified (None: the
            contact reading; ``mjforce.instruments.wrist``).
        elastic: the truth's flexible joints (None: rigid; ``mjforce.world.elastic``).
    """

    physics_dt_s: float = 1e-4
    control_dt_s: float = 1e-3
    duration_s: float = 10.0
    force_source: str = "sensor"
    normal_source: str = "surface"
    force_projection: str = "norm"
    sensors: Sensors = field(default_factory=Sensors)
    actuators: Actuators = field(default_factory=Actuators)
    seed: int = 0
    max_joint_velocity_rad_s: float = 50.0
    record_every: int = 1
    contact_loss_limit_s: float = 0.2
    contact_loss_fails: bool = False
    t_eval_s: float = 1.0
    loop: str = "auto"
    joint_friction: JointFriction = field(default_factory=JointFriction)
    t_end_s: float = math.inf
    proxy: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()
    normal_bandwidth_hz: float = 10.0
    normal_speed_m_s: float = 2e-3
    normal_start: tuple[float, ...] = ()
    force_dynamics: tuple[float, ...] = ()
    wrist: Wrist | None = None
    elastic: ElasticJoints | None = None

    @property
    def substeps(self) -> int:
        return round(self.control_dt_s / self.physics_dt_s)

    @property
    def steps(self) -> int:
        """Number of control periods; the run records steps + 1 samples (t = 0 included)."""
        return round(self.duration_s / self.control_dt_s)

    @property
    def record_rows(self) -> int:
        """Rows the run records: one every ``record_every`` control steps, plus the last step."""
        return self.steps // self.record_every + 2
