"""The errors mjforce reports to a user as one line (see mjforce.cli)."""


class InputError(ValueError):
    """Bad input: a model file, scenario file or option. The CLI exits 2."""


class OutputError(OSError):
    """An output that could not be written (a full disk, a permission), naming the file. The CLI
    exits 1; what was written before it stays, and no temporary or truncated file is left."""


def did_you_mean(name: str, options: list[str] | tuple[str, ...] | set[str]) -> str:
    """' (did you mean 'x'?)' for the option closest to name (case aside), or ''."""
    import difflib

    lower = {o.lower(): o for o in options}
    close = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.6)
    return f" (did you mean {lower[close[0]]!r}?)" if close else ""
