"""The `gpp` command: one entry point whose subcommands live in `gpp/commands/<name>.py`.

Each command module defines a frozen dataclass `Args` (parsed by tyro) and `run(args) -> int`.
Modules are imported only when their command is called, so `gpp --help` stays fast.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import gpp.commands
from gpp.errors import GppError


def available_commands() -> list[str]:
    """Names of the subcommands shipped in `gpp.commands`, sorted."""
    return sorted(m.name for m in pkgutil.iter_modules(gpp.commands.__path__) if not m.name.startswith("_"))


def _usage(commands: list[str]) -> str:
    lines = ["usage: gpp COMMAND [options]   (gpp COMMAND --help for its options)", "", "commands:"]
    for name in commands:
        doc = (importlib.import_module(f"gpp.commands.{name}").__doc__ or "").strip().splitlines()
        lines.append(f"  {name:<10} {doc[0] if doc else ''}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch to a subcommand; unknown commands list the valid ones."""
    import tyro

    argv = list(sys.argv[1:] if argv is None else argv)
    commands = available_commands()
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(commands))
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in commands:
        print(f"gpp: unknown command {name!r}; valid commands: {', '.join(commands)}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"gpp.commands.{name}")
    args = tyro.cli(module.Args, args=rest, prog=f"gpp {name}", description=module.__doc__)
    try:
        seed = getattr(args, "seed", None)
        if isinstance(seed, int) and seed < 0:  # numpy's generators take non-negative seeds only
            raise GppError(f"--seed must be >= 0, got {seed}")
        return int(module.run(args) or 0)
    except GppError as error:
        print(f"gpp {name}: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
