"""mjforce: hybrid position/force control of robots in contact, on MuJoCo ground truth."""

__version__ = "0.1.0"

from mjforce.mujoco_warnings import install as _install_mujoco_warnings

_install_mujoco_warnings()  # before any model is compiled: no MUJOCO_LOG.TXT in the working directory
