"""What every plugin (estimator or controller) has: a Config, a context, and reset().

Each plugin kind keeps its own inputs and outputs explicit (``mjforce.plugins.estimator``,
``mjforce.plugins.controller``); this module holds only the part they share.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

from mjforce.compiled.kernel import Kernel
from mjforce.world.dynamics import Dynamics


@dataclass(frozen=True)
class PluginContext:
    """What a plugin may know at construction (it never sees MuJoCo).

    Attributes:
        dynamics: the analytic model (Pinocchio).
        dt: control period, s.
        task_dim: dimension of task space (2 for the planar arm).
        position_std_rad: the standard deviation of each joint's measured position, rad, as
            the scenario's sensor models make it (quantisation and noise; 0: exact), or empty
            where not known; what an encoder's data sheet tells a real robot's designer.
        motor_stiffness_Nm_per_rad: with elastic joints and motor-side encoders
            (``mjforce.world.elastic``), each joint's spring stiffness K, for a plugin that asks for
            the elastic model (the dynamics stay the rigid arm's); empty otherwise.
    """

    dynamics: Dynamics
    dt: float
    task_dim: int = 2
    position_std_rad: tuple[float, ...] = ()
    motor_stiffness_Nm_per_rad: tuple[float, ...] = ()

    @property
    def n(self) -> int:
        return self.dynamics.n


class Plugin(ABC):
    """A per-step callback with a frozen ``Config`` dataclass of parameters."""

    #: the frozen dataclass of this plugin's parameters (its fields are the scenario's params)
    Config: ClassVar[type]

    def __init__(self, config: Any, context: PluginContext) -> None:
        if not isinstance(config, self.Config):
            raise TypeError(f"{type(self).__name__} needs a {self.Config.__name__}")
        if not context.dt > 0:
            raise ValueError(f"dt must be positive, got {context.dt}")
        self.config = config
        self.context = context

    @abstractmethod
    def reset(self) -> None:
        """Forget all state; the next update is treated as the first."""

    def kernel(self) -> Kernel | None:
        """The compiled form of ``update()`` for the loop's fast path (``mjforce.compiled.kernel``), with a
        fresh state, or None (the default: the loop calls ``update()``)."""
        return None

    def compiled(self) -> Kernel | None:
        """``kernel()``, unless ``update`` was replaced after the kernel was written: by a subclass
        that overrides update() but not kernel(), or on the instance. Then None, so the loop runs
        the update() that was meant."""
        cls = type(self)
        if "update" in vars(self):
            return None
        owner = {name: next(c for c in cls.__mro__ if name in vars(c)) for name in ("update", "kernel")}
        if owner["update"] is not owner["kernel"]:
            return None
        return self.kernel()
