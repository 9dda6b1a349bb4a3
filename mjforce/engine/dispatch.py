"""The built-in plugins' kernels by number, so that one compiled call runs a whole control step.

numba can hand one compiled function to another, but a function that takes
another as an argument is neither cached on disk nor cheap to call (it is
compiled again in every process, and costs about 9 us a call). So the loop's
fused step (``mjforce.engine.compiled_stages.fused``) names its kernels (estimator,
controller, observer) by their numbers in KERNELS, as compile-time constants (numba
"literals"): each combination of built-in plugins gets its own compiled step holding just those kernels,
cached on disk like any other, and a run compiles only the kernels it uses.
A kernel that is not listed here, a third party's, still runs on the fast
path, as its own call between the compiled stages. A new built-in kernel is
added to the tuple.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from mjforce.controllers.admittance import _admittance_step
from mjforce.controllers.explicit_force import _explicit_force_step
from mjforce.controllers.hybrid import _hybrid_step
from mjforce.controllers.impedance import _impedance_step
from mjforce.controllers.osc_hybrid import _osc_step
from mjforce.controllers.parallel import _parallel_step
from mjforce.controllers.pd import _pd_step
from mjforce.estimators.baselines import _dirty_derivative_step, _finite_difference_step, _truth_step
from mjforce.estimators.gpi import _gpi_step
from mjforce.estimators.kalman import _kalman_step
from mjforce.estimators.levant import _levant_step
from mjforce.estimators.levant_filtering import _filtering_step
from mjforce.estimators.levant_implicit import _implicit_step
from mjforce.estimators.momentum import _momentum_step

#: every built-in kernel, estimators then controllers
KERNELS = (
    _gpi_step,
    _levant_step,
    _finite_difference_step,
    _dirty_derivative_step,
    _truth_step,
    _kalman_step,
    _filtering_step,
    _implicit_step,
    _momentum_step,
    _hybrid_step,
    _pd_step,
    _impedance_step,
    _admittance_step,
    _parallel_step,
    _osc_step,
    _explicit_force_step,
)
NOT_LISTED = -1


def number(step: Callable[..., None]) -> int:
    """The kernel's number in KERNELS, or NOT_LISTED."""
    return next((i for i, s in enumerate(KERNELS) if s is step), NOT_LISTED)


def run(kind: int, bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """The kernel KERNELS[kind] (nothing for NOT_LISTED); in compiled code, kind must be a
    compile-time constant."""
    if kind != NOT_LISTED:
        KERNELS[kind](bus, L, params, state)


@overload(run)
def _run(kind, bus, L, params, state):  # no annotations: numba holds this signature to impl's
    """``run`` in compiled code: the kernel chosen when the caller is compiled, by kind's value."""
    if not isinstance(kind, types.IntegerLiteral):
        raise TypingError("dispatch.run needs the kernel's number as a compile-time constant")
    if kind.literal_value == NOT_LISTED:  # no plugin there (a run without an observer): nothing to run

        def nothing(kind, bus, L, params, state):
            pass

        return nothing
    step = KERNELS[kind.literal_value]

    def impl(kind, bus, L, params, state):
        step(bus, L, params, state)

    return impl
