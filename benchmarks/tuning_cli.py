"""The command line shared by the what-if scripts that run on tuning seeds (``bench_elite_flat.py``,
``bench_final_pick.py``, ``bench_one_sided_starts.py``): families, dimensions, seeds, workers, report."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from suite_families import KNOWN_FAMILIES

TUNING_SEED0 = 100  # tuning seeds are 100, 101, ...; reporting seeds start at 1000


@dataclass(frozen=True)
class TuningArgs:
    """The parsed options: ``families`` and ``dims`` as lists, ``seeds`` the tuning seeds themselves."""

    families: list[str]
    dims: list[int]
    seeds: list[int]
    workers: int
    markdown: str | None


def parse_tuning_args(doc: str, families: str, dims: str, argv: list[str] | None = None) -> TuningArgs:
    """Parse ``--families`` (default ``families``), ``--dims`` (default ``dims``), ``--seeds S`` (tuning seeds
    100 to 100 + S - 1, default 12), ``--workers`` and ``--markdown``; an unknown family exits with an error
    naming it. ``doc``: the script's docstring (its first line describes the script)."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--families", default=families, help=f"comma-separated families (default {families})")
    ap.add_argument("--dims", default=dims, help=f"comma-separated N (default {dims})")
    ap.add_argument("--seeds", type=int, default=12, help="tuning seeds 100..100+S-1 (default 12)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    names = [f for f in args.families.split(",") if f]
    unknown = [f for f in names if f not in KNOWN_FAMILIES]
    if unknown:
        ap.error(f"--families: unknown {unknown}")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    seeds = list(range(TUNING_SEED0, TUNING_SEED0 + args.seeds))
    return TuningArgs(names, [int(v) for v in args.dims.split(",")], seeds, max(1, args.workers), args.markdown)
