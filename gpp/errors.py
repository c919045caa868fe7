"""Errors caused by user input (bad names, files, clouds); the CLI prints them without a traceback."""


class GppError(ValueError):
    """A problem with the user's input, with a message that names it and the valid choices."""


def unknown_name(kind: str, name: str, valid: list[str] | tuple[str, ...]) -> GppError:
    """The standard error for a name looked up in a registry: `unknown task 'x'; valid: a, b`."""
    return GppError(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(sorted(valid))}")
