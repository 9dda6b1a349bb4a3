"""The errors mjforce reports to a user as one line (see mjforce.cli)."""


class InputError(ValueError):
    """Bad input: a model file, scenario file or option. The CLI exits 2."""
