"""Per-robot default gains of the built-in controllers, kept as data (gains.toml beside this file).

A scenario's ``[controller.params]`` win key by key; a robot or controller not in the file runs
with the Config's own defaults (the planar arm's).
"""

from __future__ import annotations

import tomllib
from functools import cache
from importlib.resources import files
from typing import Any

#: the planar arm's name in the table (a scenario without robot.name)
PLANAR_ARM = "paper"


@cache
def _table() -> dict[str, dict[str, dict[str, Any]]]:
    return tomllib.loads(files("mjforce.controllers").joinpath("gains.toml").read_text())


def defaults(robot: str | None, controller: str) -> dict[str, Any]:
    """The default parameters of ``controller`` on ``robot`` (robot.name; None: the planar arm)."""
    entry = _table().get(PLANAR_ARM if robot is None else str(robot), {}).get(controller, {})
    return {k: tuple(v) if isinstance(v, list) else v for k, v in entry.items()}
