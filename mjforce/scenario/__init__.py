"""Scenario files: ``schema`` (every key, its kind, default and check), ``scenario`` (a file
checked against it: ``load``), ``build`` (a checked
scenario into a runnable ``Simulation``), ``budget`` (the memory, disk and time a run will
need), ``show`` (a scenario back as a complete file) and ``built_in/`` (the built-in files)."""
