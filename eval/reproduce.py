"""Reproduce the paper's simulation tables: run the experiment behind each table (or read existing results)
and write our table beside the paper's numbers.

Examples:
  python eval/reproduce.py --table 3 --episodes 200 --out runs/reproduce          # canonical cost comparison
  python eval/reproduce.py --table 1,2 --episodes 100 --out runs/reproduce        # packing ablation + costs
  python eval/reproduce.py --table all --from-results runs/reproduce/results --out runs/tables  # no running

Tables: 1 = packing perception ablation (Test-1, Test-2), 2 = packing cost comparison, 3 = canonical cost
comparison, bottles, blocks (supplement), all, or a table id such as canonical_costs_test1.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro

import gpp  # noqa: F401  (process flags before jax)
from gpp.errors import GppError
from gpp.evaluation.paper_tables import resolve_tables
from gpp.evaluation.report import reproduce


@dataclasses.dataclass(frozen=True)
class Args:
    table: str = "3"  # 1, 2, 3, bottles, blocks, all, a table id, or a comma-separated list
    out: Path = Path("runs/reproduce")  # reports <table id>.md/.csv/.png/.json; results under OUT/results
    episodes: int = 200  # episodes per column (the paper: 2,000 canonical, 200-230 packing)
    seed: int = 0  # episode seeds start here
    from_results: Path | None = None
    """Build the tables from these JSONL results (a file or a folder of *.jsonl); run nothing."""


def _runner():
    """The episode runner, or None when gpp.evaluation.episodes is not installed."""
    try:
        from gpp.evaluation.episodes import run_episodes
    except ModuleNotFoundError as error:
        if error.name in ("gpp.evaluation.episodes",):
            return None
        raise
    return run_episodes


def main(args: Args) -> int:
    try:
        table_ids = resolve_tables(args.table)
        runner = None
        if args.from_results is None:
            runner = _runner()
            if runner is None:
                print(
                    "reproduce: the episode runner is not installed (gpp.evaluation.episodes.run_episodes); "
                    "use --from-results DIR to build the tables from existing results",
                    file=sys.stderr,
                )
                return 2
            if args.episodes <= 0:
                raise GppError(f"--episodes must be positive, got {args.episodes}")
        paths = reproduce(
            table_ids,
            args.out,
            runner=runner,
            episodes=args.episodes,
            seed=args.seed,
            results=args.from_results,
        )
    except GppError as error:
        print(f"reproduce: error: {error}", file=sys.stderr)
        return 1
    for table_id, files in paths.items():
        print(files["markdown"].read_text(encoding="utf-8"))
        print(f"[{table_id}] wrote " + ", ".join(str(p) for p in files.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main(tyro.cli(Args, description=__doc__)))
