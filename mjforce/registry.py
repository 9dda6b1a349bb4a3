"""Plugins by name, through entry points: ``mjforce.estimators`` and ``mjforce.controllers``.

A package adds a plugin by declaring, in its pyproject.toml,

    [project.entry-points."mjforce.estimators"]
    my-observer = "my_package.module:MyObserver"

Scenario files name plugins only by these names: they never import code.
"""

from __future__ import annotations

from importlib.metadata import entry_points

from mjforce.errors import did_you_mean

ESTIMATORS = "mjforce.estimators"
CONTROLLERS = "mjforce.controllers"


def names(group: str) -> list[str]:
    """Every installed plugin name of the group, sorted."""
    return sorted({ep.name for ep in entry_points(group=group)})


def load(group: str, name: str) -> type:
    """The plugin class registered as ``name``; ValueError listing the installed ones if none."""
    for ep in entry_points(group=group):
        if ep.name == name:
            return ep.load()
    kind = group.split(".")[-1][:-1]
    installed = names(group)
    raise ValueError(f"unknown {kind} {name!r}{did_you_mean(name, installed)}; installed: {', '.join(installed)}")
