"""Errors caused by user input (bad names, files, clouds); the CLI prints them without a traceback."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class GppError(ValueError):
    """A problem with the user's input, with a message that names it and the valid choices."""


def unknown_name(kind: str, name: str, valid: list[str] | tuple[str, ...]) -> GppError:
    """The standard error for a name looked up in a registry: `unknown task 'x'; valid: a, b`."""
    return GppError(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(sorted(valid))}")


def run_script(main: Callable[[Any], int | None], args_type: type, description: str | None = None) -> int:
    """The `__main__` of the train/ and eval/ scripts: parse `args_type` with tyro, run `main`, and print a
    GppError as one line `<script>: error: ...` (exit status 1) instead of a traceback."""
    import sys
    from pathlib import Path

    import tyro

    args = tyro.cli(args_type, description=description)
    try:
        return int(main(args) or 0)
    except GppError as error:
        print(f"{Path(sys.argv[0]).stem}: error: {error}", file=sys.stderr)
        return 1
