"""Micro-benchmark: time per told result (``Archive.set_value``), in memory and in SQLite.

Run: ``python benchmarks/bench_archive.py [--tells 2000] [--repeats 5] [--dim 10]``

Each repeat creates a fresh archive with ``tells`` pending candidates, then
times ``set_value`` on each (one commit per tell for SQLite, as the optimizer
does outside a transaction). Printed: median over repeats of the mean time per
tell, and of the time of one ``points()`` call on the full archive.
The project target is <= 1 ms per told result with SQLite (WAL, NORMAL).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from tao_opt.archive import Archive
from tao_opt.space import SearchSpace


def time_tells(path: Path | None, tells: int, dim: int, rng: np.random.Generator, durable: bool) -> tuple[float, float]:
    """Seconds per set_value and seconds for one points() call on a fresh archive."""
    space = SearchSpace.from_bounds([(0.0, 1.0)] * dim)
    with Archive(path, space=space, durable=durable) as archive:
        ids = archive.add_candidates(rng.random((tells, dim)), generation=0)
        values = rng.standard_normal(tells)
        start = time.perf_counter()
        for rid, value in zip(ids, values):
            archive.set_value(rid, float(value))
        per_tell = (time.perf_counter() - start) / tells
        start = time.perf_counter()
        archive.points()
        cleaning = time.perf_counter() - start
    return per_tell, cleaning


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tells", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dim", type=int, default=10)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for label, durable in (("memory", False), ("sqlite NORMAL", False), ("sqlite FULL", True)):
            results = []
            for repeat in range(args.repeats):
                path = None if label == "memory" else Path(folder) / f"{label.replace(' ', '_')}_{repeat}.sqlite"
                results.append(time_tells(path, args.tells, args.dim, rng, durable))
            rows.append((label, statistics.median(r[0] for r in results), statistics.median(r[1] for r in results)))
    print(f"{args.tells} tells x {args.repeats} repeats, dim {args.dim}")
    print(f"{'backend':<15} {'set_value (ms)':>15} {'points() (ms)':>15}")
    for label, per_tell, cleaning in rows:
        print(f"{label:<15} {per_tell * 1e3:>15.4f} {cleaning * 1e3:>15.2f}")


if __name__ == "__main__":
    main()
