"""The built-in plugins' kernels by number, so that one compiled call runs a whole control step.

numba can hand one compiled function to another, but a function that takes
another as an argument is neither cached on disk nor cheap to call (it is
compiled again in every process, and costs about 9 us a call). So the loop's
fused step (``mjforce.stages``) calls the built-in kernels through the two
switch below, on a number found from the kernel's step function. A kernel
that is not listed here, a third party's, still runs on the fast path, as its
own call between the compiled stages. A new built-in kernel is added to the
tuple and to the switch, with the same number.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjforce.controllers.hybrid import _hybrid_step
from mjforce.controllers.pd import _pd_step
from mjforce.estimators.baselines import _dirty_derivative_step, _finite_difference_step, _truth_step
from mjforce.estimators.gpi import _gpi_step
from mjforce.estimators.levant import _levant_step
from mjforce.kernel import jit

#: every built-in kernel, estimators then controllers; ``call`` switches on the same numbers
KERNELS = (
    _gpi_step,
    _levant_step,
    _finite_difference_step,
    _dirty_derivative_step,
    _truth_step,
    _hybrid_step,
    _pd_step,
)
NOT_LISTED = -1


def number(step: Callable[..., None]) -> int:
    """The kernel's number in KERNELS, or NOT_LISTED."""
    return next((i for i, s in enumerate(KERNELS) if s is step), NOT_LISTED)


@jit
def call(kind: int, bus: np.ndarray, L: np.ndarray, params: np.ndarray, state: np.ndarray) -> None:
    """The kernel KERNELS[kind] (the order of the tuple above)."""
    if kind == 0:
        _gpi_step(bus, L, params, state)
    elif kind == 1:
        _levant_step(bus, L, params, state)
    elif kind == 2:
        _finite_difference_step(bus, L, params, state)
    elif kind == 3:
        _dirty_derivative_step(bus, L, params, state)
    elif kind == 4:
        _truth_step(bus, L, params, state)
    elif kind == 5:
        _hybrid_step(bus, L, params, state)
    elif kind == 6:
        _pd_step(bus, L, params, state)
