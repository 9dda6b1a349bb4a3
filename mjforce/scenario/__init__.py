"""Scenario files: ``scenario`` (the keys, their checks and ``load``), ``build`` (a checked
scenario into a runnable ``Simulation``), ``budget`` (the memory, disk and time a run will
need), ``show`` (a scenario back as a complete file) and ``built_in/`` (the built-in files)."""
