"""Checks and conversions for plugin parameters, shared by every plugin's Config.

Each raises ``ValueError`` with a message that starts with the parameter's name.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np


def build_config(config_cls: type, params: dict[str, Any]) -> Any:
    """Make a Config from a parameter table, with a clear error for unknown names."""
    names = {f.name for f in dataclasses.fields(config_cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"unknown parameter {unknown[0]!r}; known: {', '.join(sorted(names))}")
    return config_cls(**params)


def per_joint(name: str, value: float | list[float] | np.ndarray, n: int) -> np.ndarray:
    """A per-joint parameter given as one number or as n numbers."""
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be one number or {n} numbers (one per joint), got {value!r}") from None
    if a.size == 1:
        return np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ValueError(f"{name} must be one number or {n} numbers (one per joint), got {a.size}")
    return a.copy()


def positive(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless every entry is a finite number > 0."""
    if isinstance(value, bool | str) or (
        isinstance(value, list | tuple) and any(isinstance(v, bool | str) for v in value)
    ):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.size == 0 or not np.all(np.isfinite(a)) or not np.all(a > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")


def positive_number(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless it is one finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be one positive number, got {value!r}")
