"""Everything a plugin author needs, from one place (the surface a plugin package imports).

An estimator turns a ``Measurement`` (measured joint positions, the last torque, the force
if measured) into an ``Estimate`` (velocity; force and normal if it estimates them); a
controller turns a ``ControlInput`` (estimates, reference, sources) into a torque. Both
take a frozen ``Config`` dataclass of parameters and a context (the Pinocchio model
terms, ``Dynamics``, the control period, the task's dimension), and never see MuJoCo. A compiled
``kernel()`` (a numba function over the step's signal vector, ``signals``) is optional; if
a plugin has one it must give ``update()``'s bits (use ``dot``, ``matvec``, ``solve`` and
``transpose_solve``, which sum in the kernels' order). README, "Writing a plugin", shows one end to end.

Install a plugin package with entry points in ``mjforce.estimators`` or
``mjforce.controllers`` (examples/ has one), or ``register`` a class at run time:

    mjforce.plugins.register("estimator", "my-observer", MyObserver)
"""

from __future__ import annotations

from mjforce.compiled import signals as signals
from mjforce.compiled.kernel import (
    Kernel,
    jit,
    matrix,
    part,
    solve_into,
    transpose_solve_into,
    transpose_solve_work,
)
from mjforce.compiled.linalg import dot, matvec, solve, transpose_solve
from mjforce.plugins import registry
from mjforce.plugins.controller import ControlInput, Controller, ControllerContext, Reference
from mjforce.plugins.estimator import Estimate, Estimator, EstimatorContext, GroundTruth, Measurement
from mjforce.plugins.params import flag, floats, non_negative_number, one_of, per_joint, positive, positive_number
from mjforce.world.dynamics import Dynamics

__all__ = [
    "ControlInput",
    "Controller",
    "ControllerContext",
    "Dynamics",
    "Estimate",
    "Estimator",
    "EstimatorContext",
    "GroundTruth",
    "Kernel",
    "Measurement",
    "Reference",
    "dot",
    "flag",
    "floats",
    "jit",
    "matrix",
    "matvec",
    "non_negative_number",
    "one_of",
    "part",
    "per_joint",
    "positive",
    "positive_number",
    "register",
    "signals",
    "solve",
    "solve_into",
    "transpose_solve",
    "transpose_solve_into",
    "transpose_solve_work",
]

_GROUPS = {"estimator": registry.ESTIMATORS, "controller": registry.CONTROLLERS}


def register(kind: str, name: str, cls: type) -> None:
    """Use ``cls`` as the estimator or controller ``name`` in this process (``kind`` is
    "estimator" or "controller"): scenarios name it as ``estimator.name = "<name>"``."""
    if kind not in _GROUPS:
        raise ValueError(f"kind must be 'estimator' or 'controller', got {kind!r}")
    base = Estimator if kind == "estimator" else Controller
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise TypeError(f"a {kind} plugin must subclass mjforce.plugins.{base.__name__}, got {cls!r}")
    registry.register(_GROUPS[kind], name, cls)
