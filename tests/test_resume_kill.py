"""A run killed with SIGKILL at any moment and resumed loses no told evaluation and,
with a deterministic objective, ends with the same archive as an uninterrupted run."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from tao_opt import Archive

SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, time
    import numpy as np
    from tao_opt import TAOptimizer
    from tao_opt.stopping import MaxEvaluations

    path, kill_at, slow = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    opt = TAOptimizer([(-1, 1)] * 3, population_size=8, seed=42, archive=path,
                      stop_rules=[MaxEvaluations(56)])
    told = 0
    while not opt.stop():
        for c in opt.ask():
            value = float(np.cos(3 * c.x).sum() - np.sum(c.x ** 2))
            if c.id % 11 == 5:
                value = float("nan")  # a deterministic failure, replaced by a fresh candidate
            time.sleep(slow)
            opt.tell(c, value)
            told += 1
            if told == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
    print("finished", opt.n_evaluations)
    """
)


def run(script, path, kill_at=-1, slow=0.0):
    return subprocess.run([sys.executable, str(script), str(path), str(kill_at), str(slow)],
                          capture_output=True, text=True, timeout=120)


def snapshot(path):
    with Archive(path) as archive:
        rows = [(r.id, tuple(r.x), r.generation, r.status, r.value, r.reason, r.source) for r in archive.records()]
        history = [{k: v for k, v in row.items() if not k.endswith("_seconds")} for row in archive.history()]
        return rows, history, archive.get_meta("ga_state")  # wall-clock timings aside, everything must match


def finish(script, path):
    for _ in range(5):
        done = run(script, path)
        if done.returncode == 0:
            return done
    raise AssertionError(done.stderr)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ref")
    script = folder / "run.py"
    script.write_text(SCRIPT)
    done = run(script, folder / "ref.sqlite")
    assert done.returncode == 0, done.stderr
    return script, snapshot(folder / "ref.sqlite")


@pytest.mark.parametrize("kill_at", [1, 8, 9, 23, 40])
def test_killed_at_a_tell_count_resumes_to_the_same_archive(reference, tmp_path, kill_at):
    script, expected = reference
    path = tmp_path / "run.sqlite"
    killed = run(script, path, kill_at)
    assert killed.returncode == -signal.SIGKILL
    with Archive(path) as archive:
        assert archive.n_evaluated + archive.n_failed == kill_at  # every told result survived
    finish(script, path)
    assert snapshot(path) == expected


def test_killed_from_outside_at_random_moments_resumes_to_the_same_archive(reference, tmp_path):
    script, expected = reference
    path = tmp_path / "run.sqlite"
    rng = np.random.default_rng(0)
    kills = 0
    for _ in range(8):
        proc = subprocess.Popen([sys.executable, str(script), str(path), "-1", "0.004"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(rng.uniform(0.4, 1.0))  # start-up takes part of it: kills land at varied points
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.communicate(timeout=60)
        if proc.returncode == 0:
            break
    assert kills >= 1
    finish(script, path)
    assert snapshot(path) == expected
