"""mjforce: hybrid position/force control of robots in contact, on MuJoCo ground truth."""

__version__ = "0.1.0"
