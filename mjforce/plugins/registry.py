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


#: plugins registered at run time (``register``): this process only, before the entry points
_RUNTIME: dict[str, dict[str, type]] = {ESTIMATORS: {}, CONTROLLERS: {}}


def register(group: str, name: str, cls: type) -> None:
    """Make ``cls`` the plugin ``name`` of the group in this process (a notebook's plugin): a
    scenario names it like an installed one. A study's worker processes do not see it (they
    start afresh): install a package with entry points for those."""
    if group not in _RUNTIME:
        raise ValueError(f"unknown plugin group {group!r}; one of: {', '.join(_RUNTIME)}")
    _RUNTIME[group][name] = cls


def names(group: str) -> list[str]:
    """Every installed or registered plugin name of the group, sorted."""
    return sorted({ep.name for ep in entry_points(group=group)} | set(_RUNTIME.get(group, {})))


def load(group: str, name: str) -> type:
    """The plugin class registered as ``name``; ValueError listing the installed ones if none."""
    if name in _RUNTIME.get(group, {}):
        return _RUNTIME[group][name]
    for ep in entry_points(group=group):
        if ep.name == name:
            return ep.load()
    kind = group.split(".")[-1][:-1]
    installed = names(group)
    raise ValueError(f"unknown {kind} {name!r}{did_you_mean(name, installed)}; installed: {', '.join(installed)}")
