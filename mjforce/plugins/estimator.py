"""The estimator plugin interface: joint positions (and torque, force) in, estimates out.

An estimator is called once per control step, after the sensors are read and
before the controller runs. It sees only the measurement and the analytic
model (``Dynamics``), never MuJoCo. Each has a frozen ``Config`` dataclass
whose ``__post_init__`` rejects bad parameters with a ``ValueError`` naming
the parameter, a ``reset()``, and an ``update()``.

A scenario may add a second estimator, its observer ([observer]), run after the first in
the same step and given the first's velocity; the controller takes its force and normal from
it where ``controller.force_source`` / ``normal_source`` say "observer".

Estimators are found by name in the entry-point group ``mjforce.estimators``
(see ``mjforce.plugins.registry``), so another installed package can add one.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from mjforce.plugins.plugin import Plugin, PluginContext


@dataclass(frozen=True)
class GroundTruth:
    """What only the simulator knows, at the same instant as a measurement (SI)."""

    qdot: np.ndarray  #: joint velocity, rad/s
    force_N: float  #: true normal contact force, N
    normal: np.ndarray  #: true unit outward surface normal at the tip (task space)
    in_contact: bool


@dataclass(frozen=True)
class Measurement:
    """The inputs of one estimator update.

    Attributes:
        t: time, s.
        q: measured joint positions, rad.
        tau: the torque applied over the last control period, N m (zeros at t = 0).
        force_N: measured normal contact force, N, or None without a force sensor.
        truth: ground truth, given only to estimators whose ``uses_truth`` is True.
        qdot_estimate: the velocity the scenario's estimator gave this step, rad/s: given to
            the observer (the scenario's [observer]) only, None for the estimator.
    """

    t: float
    q: np.ndarray
    tau: np.ndarray
    force_N: float | None = None
    truth: GroundTruth | None = None
    qdot_estimate: np.ndarray | None = None


@dataclass
class Estimate:
    """What an estimator returns. Only ``qdot`` is required.

    Attributes:
        qdot: joint velocity estimate, rad/s.
        force_N: contact force estimate, N (None if not estimated): the norm of ``force_vector``
            where there is one (eq. 19), so it holds a friction force too.
        normal: unit surface-normal estimate J_phix in task space (None if not estimated).
        force_vector: the estimated force of the surface on the tip, task space, N (None if not
            estimated): what a controller with a known normal projects
            (``controller.force_projection = "normal"``).
        derivatives: (order + 1) x n array z_0 .. z_k of position derivatives (Levant).
        disturbance: p x n array of the extended states z_1 .. z_p (GPI), 1/s^2 ...
    """

    qdot: np.ndarray
    force_N: float | None = None
    normal: np.ndarray | None = None
    force_vector: np.ndarray | None = None
    derivatives: np.ndarray | None = None
    disturbance: np.ndarray | None = None


#: what an estimator may know at construction
EstimatorContext = PluginContext


class Estimator(Plugin):
    """Base class of every estimator plugin."""

    #: True if the estimator reads ``Measurement.truth`` (reference runs only)
    uses_truth: ClassVar[bool] = False
    #: True if it estimates the contact force / the surface normal
    estimates_force: ClassVar[bool] = False
    estimates_normal: ClassVar[bool] = False
    #: True if it needs another estimator's velocity (``Measurement.qdot_estimate``): it can
    #: only be a scenario's [observer]
    needs_velocity: ClassVar[bool] = False

    @property
    def sample(self) -> str:
        """Which sample the estimate at t_j is made with: "current" (the positions measured at
        t_j, as a Kalman filter's update, the GPI observer and finite differences), or "previous"
        (only the samples before t_j, as Levant's explicit differentiators by default). An
        estimator whose parameters choose it returns its own (metrics.json's
        ``estimator_sample``; the leaderboard states it)."""
        return "current"

    @abstractmethod
    def update(self, m: Measurement) -> Estimate:
        """Take one sample and return the estimate at time m.t."""
