"""Run the large fuzzing profile of ``tests/test_fuzz.py`` for a time budget and report what held.

Run: ``python benchmarks/fuzz.py [--minutes 10] [--examples 150] [--out fuzz-report.md] [--shrink]``

The suite runs in rounds (one pytest process each, one worker, a fresh
hypothesis seed per round) until the budget is spent; the properties count
their cases and outcomes (accepted, refused by exception type, hang) into a
JSON file per round. Written: per property the number of cases and outcomes,
and for each failing test the falsifying example pytest printed. A round that
is cut by the budget is stopped and its counts and printed failures are still
taken. Without ``--shrink`` failing examples are reported as found (a hang
found while shrinking costs the whole guard at every shrink step, and a few
of them would spend the budget).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import random
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_round(seed: int, examples: int, limit: float, shrink: bool) -> tuple[dict, str, int | None]:
    with tempfile.TemporaryDirectory(prefix="tao-fuzz-report-") as tmp:
        report = Path(tmp) / "outcomes.json"
        env = {**os.environ, "TAO_FUZZ_PROFILE": "large", "TAO_FUZZ_EXAMPLES": str(examples),
               "TAO_FUZZ_REPORT": str(report)}
        env.pop("TAO_FUZZ_NOSHRINK", None)
        if not shrink:
            env["TAO_FUZZ_NOSHRINK"] = "1"
        # one process (-n 0 overrides setup.cfg's two xdist workers, which would overwrite each other's
        # counts in the one report file)
        cmd = [sys.executable, "-m", "pytest", "tests/test_fuzz.py", "-q", "-n", "0", "-p", "no:cacheprovider",
               f"--hypothesis-seed={seed}", "-rxX"]
        try:
            proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=limit)
            output, code = proc.stdout + proc.stderr, proc.returncode
        except subprocess.TimeoutExpired as exc:
            output = (exc.stdout or b"").decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
            output, code = output + "\n[round stopped by the time budget]", None
        try:
            counts = json.loads(report.read_text()) if report.exists() else {}
        except ValueError:  # a file from before the atomic writes, cut mid-write: the round's counts are lost
            counts = {}
            output += "\n[the round's counts file was unreadable]"
    return counts, output, code


def failures(output: str) -> list[str]:
    """The falsifying examples and error lines pytest printed for failed (not xfailed) tests."""
    found = []
    for block in re.split(r"\n_{5,} (test_\w+).*? _{5,}\n", output)[1:]:
        found.append(block[:3000])
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--examples", type=int, default=150, help="examples per property and round")
    parser.add_argument("--out", type=Path, default=Path("fuzz-report.md"))
    parser.add_argument("--shrink", action="store_true", help="let hypothesis shrink failing examples")
    args = parser.parse_args()
    start = time.monotonic()
    budget = 60 * args.minutes
    totals: dict[str, Counter] = defaultdict(Counter)
    rounds, failed, xfails = [], [], Counter()
    while time.monotonic() - start < budget:
        seed = random.SystemRandom().randrange(2**32)
        limit = max(30.0, budget - (time.monotonic() - start))
        counts, output, code = run_round(seed, args.examples, limit, args.shrink)
        for prop, outcome in counts.items():
            totals[prop].update(outcome)
        # pytest's result line ("8 passed in 29.7s"), not a plugin's warning printed after it
        lines = [ln.strip("= ").strip() for ln in output.strip().splitlines()]
        results = [ln for ln in lines if re.search(r"\b\d+ (passed|failed|error)", ln)]
        summary = results[-1] if results else (lines[-1] if lines else "")
        rounds.append((seed, code, summary))
        xfails.update(re.findall(r"XFAIL \S+::(\w+)", output))
        found = failures(output)
        if code not in (0, None) or found:  # a round cut by the budget keeps the failures it printed
            failed.append((seed, found or [output[-3000:]]))
        print(f"round seed={seed} exit={code}: {summary}", flush=True)
    elapsed = time.monotonic() - start
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout
    lines = [
        "# Fuzzing report (large profile)", "",
        f"- command: `python benchmarks/fuzz.py --minutes {args.minutes:g} --examples {args.examples}"
        f"{' --shrink' if args.shrink else ''}`",
        f"- commit {commit.strip()}, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"{platform.machine()} {platform.system()}, Python {platform.python_version()}, {os.cpu_count()} CPUs",
        f"- {len(rounds)} rounds in {elapsed / 60:.1f} min, one worker", "",
        "| property | cases | outcomes |", "|---|---:|---|",
    ]
    for prop in sorted(totals):
        outcome = totals[prop]
        detail = ", ".join(f"{k}: {v}" for k, v in sorted(outcome.items()))
        lines.append(f"| {prop} | {sum(outcome.values())} | {detail} |")
    lines += ["", "Rounds:", ""] + [f"- seed {s}: exit {c}, {summ}" for s, c, summ in rounds]
    if xfails:
        lines += ["", "Expected failures (items fixed on other branches): "
                  + ", ".join(f"{k} ({v} rounds)" for k, v in sorted(xfails.items()))]
    if failed:
        lines += ["", "## Failures", ""]
        for seed, blocks in failed:
            for block in blocks:
                lines += [f"Seed {seed}:", "", "```", block.strip(), "```", ""]
    else:
        lines += ["", "No property failed (apart from the expected failures listed)."]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
