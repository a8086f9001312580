"""Benchmark: one rotor evaluation of the BEMT example (target: at most 5 ms, median).

Times ``rotor_model.RotorProblem(noise=0.01)(x)`` (the objective the example optimises:
cubic twist, 30 blade elements, two blended polar tables, bracketed inflow root finding,
FM), the noise-free solver on the DA4002 propeller (40 elements), and the DA4002 sweep.
Reports medians over repeats; exits with status 1 when the rotor median exceeds the target.

Usage::

    python benchmarks/bench_bemt.py [--repeats 15] [--number 50]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples"))

import numpy as np  # noqa: E402

import bemt  # noqa: E402
import rotor_model  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402

TARGET_MS = 5.0


def median_ms(func, repeats: int, number: int) -> float:
    """Median over ``repeats`` of the mean time of ``number`` calls, milliseconds."""
    func()  # warm-up (table construction, caches)
    times = timeit.repeat(func, repeat=repeats, number=number)
    return 1e3 * statistics.median(times) / number


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print one line per case."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--number", type=int, default=50)
    parser.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = parser.parse_args(argv)
    with markdown_report(args.markdown, 'Cost of one rotor (BEMT) evaluation', sys.argv):

        problem = rotor_model.RotorProblem(noise=0.01, seed=0)
        rng = np.random.default_rng(0)
        lo, hi = problem.bounds.T
        points = rng.uniform(lo, hi, size=(64, 4))
        counter = iter(range(10**9))

        def rotor() -> float:
            return problem(points[next(counter) % len(points)])

        blade = bemt.da4002_blade()
        omega = bemt.rpm_to_omega(5000.0)
        cases = {
            "rotor evaluation (RotorProblem.__call__, 30 elements)": rotor,
            "DA4002 solve_hover (40 elements)": lambda: bemt.solve_hover(blade, omega, nu=bemt.DA4002_NU),
        }
        results = {name: median_ms(f, args.repeats, args.number) for name, f in cases.items()}
        results["DA4002 19-speed validation sweep (incl. reading polars)"] = median_ms(
            bemt.da4002_validation, max(3, args.repeats // 3), 1)
        for name, ms in results.items():
            print(f"{name:60s} median {ms:8.3f} ms")
        rotor_ms = next(iter(results.values()))
        verdict = "OK" if rotor_ms <= TARGET_MS else "TOO SLOW"
        print(f"target: rotor evaluation <= {TARGET_MS} ms -> {verdict}")
        return 0 if rotor_ms <= TARGET_MS else 1


if __name__ == "__main__":
    raise SystemExit(main())
