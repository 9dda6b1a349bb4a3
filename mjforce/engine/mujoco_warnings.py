"""MuJoCo's warnings as Python warnings, never a MUJOCO_LOG.TXT in the working directory.

Left alone, MuJoCo appends every warning (a model-compiler remark, an unstable
state) to ``MUJOCO_LOG.TXT`` in the current directory and prints it to stdout.
mjforce installs its own warning handler when it is imported, so a warning
becomes a ``MuJoCoWarning`` instead: the command line prints it as
``mjforce: warning: MuJoCo: ...`` on stderr, a run lists it in its
metrics.json, and pytest shows it in its summary.
"""

from __future__ import annotations

import warnings

import mujoco


class MuJoCoWarning(UserWarning):
    """A warning MuJoCo raised (its text follows 'MuJoCo: ')."""


def _forward(message: str) -> None:
    # called from inside MuJoCo's C code, so it must not raise: under a warnings filter set
    # to "error" the warning is dropped rather than unwound through MuJoCo
    try:
        warnings.warn(f"MuJoCo: {message.strip()}", MuJoCoWarning, stacklevel=2)
    except Exception:
        pass


def install() -> None:
    """Route MuJoCo's warnings to ``MuJoCoWarning`` (idempotent)."""
    mujoco.set_mju_user_warning(_forward)
