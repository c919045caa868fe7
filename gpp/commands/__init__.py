"""Subcommands of `gpp`: one module each, with `Args` (a tyro dataclass) and `run(args) -> int`."""
