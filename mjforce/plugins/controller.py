"""The controller plugin interface: measured positions, estimates and references in, torque out.

A controller is called once per control step, after the estimators. It sees
the measured joint positions, the velocity estimate, the contact force and
the surface normal (each from the source the scenario names: a sensor, the
known surface, or an estimator), and the task's references. It never sees
MuJoCo or the ground truth.

Controllers are found by name in the entry-point group ``mjforce.controllers``.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from mjforce.plugins.plugin import Plugin, PluginContext
from mjforce.world.task import Reference


@dataclass(frozen=True)
class ControlInput:
    """The inputs of one controller update.

    Attributes:
        t: time, s.
        q: measured joint positions, rad.
        qdot: joint velocity estimate, rad/s.
        force_N: contact force, N, from the sensor or an estimator (None if neither).
        normal: unit outward surface normal J_phix in task space, from the known surface or
            an estimator (None in free motion).
        ref: the references.
    """

    t: float
    q: np.ndarray
    qdot: np.ndarray
    force_N: float | None
    normal: np.ndarray | None
    ref: Reference


#: what a controller may know at construction
ControllerContext = PluginContext


class Controller(Plugin):
    """Base class of every controller plugin."""

    #: True if the controller needs a contact force / a surface normal
    needs_force: ClassVar[bool] = False
    needs_normal: ClassVar[bool] = False
    #: True if it follows a whole task's phases (task.approach_m): the approach on the plan's joint
    #: reference, which the phases move along the normal once in contact (mjforce.engine.phases)
    whole_tasks: ClassVar[bool] = True

    @abstractmethod
    def update(self, u: ControlInput) -> np.ndarray:
        """The joint torque to hold over the next control period, N m."""
