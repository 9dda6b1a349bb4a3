"""Checks and conversions for plugin parameters, shared by every plugin's Config.

Each raises ``ValueError`` with a message that starts with the parameter's name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mjforce.errors import did_you_mean


def build_config(config_cls: type, params: dict[str, Any], plugin: str = "this plugin") -> Any:
    """Make a Config from a parameter table, with a clear error for unknown names."""
    names = {f.name for f in dataclasses.fields(config_cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        known = f"known: {', '.join(sorted(names))}" if names else f"{plugin} takes no parameters"
        raise ValueError(f"unknown parameter {unknown[0]!r}{did_you_mean(unknown[0], names)}; {known}")
    return config_cls(**params)


def per_joint(name: str, value: float | list[float] | np.ndarray, n: int) -> np.ndarray:
    """A per-joint parameter given as one number or as a list of exactly n numbers (a list of
    one for several joints is taken for a mistake, not broadcast)."""
    try:
        a = np.atleast_1d(floats(name, value))
    except ValueError:
        raise ValueError(f"{name} must be one number or {n} numbers (one per joint), got {value!r}") from None
    if np.ndim(value) == 0:
        return np.full(n, float(a[0]))
    if a.shape != (n,):
        raise ValueError(f"{name} must be one number or {n} numbers (one per joint), got {a.size}")
    return a.copy()


def floats(name: str, value: Any) -> np.ndarray:
    """value as a float array; ValueError naming the parameter if it is not numbers."""
    if isinstance(value, bool | str | dict) or (
        isinstance(value, list | tuple) and any(isinstance(v, bool | str | dict) for v in value)
    ):
        raise ValueError(f"{name} must be a number or a list of numbers, got {value!r}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or a list of numbers, got {value!r}") from None


def one_of(name: str, value: Any, options: Sequence[str]) -> None:
    """Raise ValueError naming the parameter unless it is one of ``options``."""
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")


def flag(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless it is true or false."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")


def positive(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless every entry is a finite number > 0."""
    if isinstance(value, bool | str) or (
        isinstance(value, list | tuple) and any(isinstance(v, bool | str) for v in value)
    ):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    a = np.atleast_1d(floats(name, value))
    if a.size == 0 or not np.all(np.isfinite(a)) or not np.all(a > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")


def positive_number(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless it is one finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be one positive number, got {value!r}")


def non_negative_number(name: str, value: Any) -> None:
    """Raise ValueError naming the parameter unless it is one finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be one number >= 0, got {value!r}")
