"""mjforce: hybrid position/force control of robots in contact, on MuJoCo ground truth.

The Python API (``mjforce.api``): ``load``, ``run``, ``compare``, ``sweep``, ``check``, ``build``,
``Run``, ``InputError``; for plugin authors, ``mjforce.plugins``.
"""

from mjforce.engine.mujoco_warnings import install as _install_mujoco_warnings

__version__ = "0.1.0"
__all__ = ["InputError", "Run", "__version__", "build", "check", "compare", "load", "read_series", "run", "sweep",
           "tune"]  # fmt: skip
_API = {"InputError", "Run", "build", "check", "compare", "load", "read_series", "run", "sweep", "tune"}


def __getattr__(name: str) -> object:
    """The API, imported when first used: ``import mjforce`` alone stays light (the CLI's start)."""
    if name in _API:
        from mjforce import api

        return getattr(api, name)
    if name in ("api", "plugins"):
        import importlib

        return importlib.import_module(f"mjforce.{name}")
    raise AttributeError(f"module 'mjforce' has no attribute {name!r}")


def __dir__() -> list[str]:
    """What ``dir(mjforce)`` and a notebook's completion show: the API, not the import machinery."""
    return sorted([*__all__, "api", "plugins"])


_install_mujoco_warnings()  # before any model is compiled: no MUJOCO_LOG.TXT in the working directory
del _install_mujoco_warnings
