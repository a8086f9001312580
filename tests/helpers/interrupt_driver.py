"""A run to be interrupted by the Ctrl-C test: python interrupt_driver.py ARCHIVE.sqlite WORKDIR.

The first three evaluations started return at once; later ones block for ten minutes,
so that when the test sends SIGINT some results are told and some evaluations run.
Each told candidate id is written to WORKDIR/told-<id>.
"""

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from tao_opt import TAOptimizer
from tao_opt.adapters.runner import run
from tao_opt.stopping.rules import MaxEvaluations

FAST = 3

# a script started from a terminal gets KeyboardInterrupt on SIGINT; a parent that ignores SIGINT
# (a pytest-xdist worker does) would otherwise pass that on to this process across exec
signal.signal(signal.SIGINT, signal.default_int_handler)


def settings(archive):
    return dict(population_size=6, seed=11, monitor=None, archive=archive, stop_rules=[MaxEvaluations(12)])


def objective(x, workdir):
    for slot in range(1000):  # claim the next start slot atomically
        try:
            fd = os.open(Path(workdir) / f"slot-{slot}", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            continue
        os.close(fd)
        break
    if slot >= FAST:
        time.sleep(600)  # far beyond the test's 120 s guard: a driver that waited for its workers fails it
    return -float(np.sum((np.asarray(x) - 0.4) ** 2))


class Objective:
    def __init__(self, workdir):
        self.workdir = workdir

    def __call__(self, x):
        return objective(x, self.workdir)


def main() -> None:
    archive, workdir = sys.argv[1], sys.argv[2]
    opt = TAOptimizer([(0, 1), (0, 1)], **settings(archive))

    def progress(event):
        (Path(workdir) / f"told-{event.candidate.id}").write_text(repr(event.result.value))

    run(opt, Objective(workdir), progress=progress)  # default: a process pool of this machine


if __name__ == "__main__":
    main()
