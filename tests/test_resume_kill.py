"""A run killed with SIGKILL at any moment and resumed loses no told evaluation and,
with a deterministic objective, ends with the same archive as an uninterrupted run."""

import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from tao_opt import Archive

# each module fixture's tests run on one worker (setup.cfg: --dist loadgroup), so its reference runs are made
# once; the two groups may run side by side
GA_GROUP = pytest.mark.xdist_group("resume-kill-ga")
PIPELINE_GROUP = pytest.mark.xdist_group("resume-kill-pipeline")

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


@GA_GROUP
# first tell, a generation's last and next's first, late, and the GA's last (63: its row is committed, the stage it
# recommends is not started yet: a resume must end the GA phase on the same verdict, not on an analysis made again)
@pytest.mark.parametrize("kill_at", [1, 8, 9, 40, 63])
def test_killed_at_a_tell_count_resumes_to_the_same_archive(reference, tmp_path, kill_at):
    script, expected = reference
    path = tmp_path / "run.sqlite"
    killed = run(script, path, kill_at)
    assert killed.returncode == -signal.SIGKILL
    with Archive(path) as archive:
        assert archive.n_evaluated + archive.n_failed == kill_at  # every told result survived
    finish(script, path)
    assert snapshot(path) == expected


@GA_GROUP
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


# ---------------------------------------------------------------------- every phase of the pipeline

PIPELINE_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    from tao_opt import TAOptimizer
    from tao_opt.stopping import MaxGenerations

    path, kill_at, mode = sys.argv[1], int(sys.argv[2]), sys.argv[3]

    def f(x, cid):
        x = np.asarray(x)
        # noise that differs between repeats, keyed on the record, so that a rerun agrees (a deterministic
        # "noise" of x alone is a rough noise-free objective: it never stops on topology, design record 0027)
        wobble = 0.01 * np.sin(1e4 * (float(np.sum(x * [1.0, 1.618])) + cid))
        if mode == "noisy":  # noise that differs between repeats (keyed on the record, so a rerun agrees)
            return float(np.sum(np.cos(6 * x)) - np.sum(x**2) + 0.3 * np.sin(1e4 * (float(np.sum(x)) + cid)))
        if mode == "exact":  # noise-free: the budget ends the GA and the model steps run
            return float(np.sum(np.cos(6 * x)) - np.sum(x**2))
        if mode == "expand":  # the maximum lies beyond the box's right face
            return float(-np.sum((x - [1.5, 0.2]) ** 2) + wobble)
        return float(1.0 - np.sum((x - 0.3) ** 2) + wobble)

    # noisy: no topology rule, so the budget ends the GA and the final confirmation runs
    rules = {"stop_rules": [MaxGenerations(1000)], "max_evaluations": 150} if mode in ("noisy", "exact") else {}
    opt = TAOptimizer([(-1, 1)] * 2, population_size=12, seed=42, archive=path,
                      **{"max_evaluations": 400, **rules}, expand_bounds=(mode == "expand"))
    told = 0
    while not opt.stop():
        for c in opt.ask():
            value = f(c.x, c.id)
            if c.id % 37 == 5:
                value = float("nan")
            opt.tell(c, value)
            told += 1
            if told == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
    best = opt.best
    print("finished", opt.n_evaluations, told, opt.phase.value, best.x.tolist(), best.value,
          [r.message for r in opt.stop().reasons])
    """
)


def pipeline_snapshot(path):
    rows, history, ga_state = snapshot(path)
    with Archive(path) as archive:
        return rows, history, ga_state, archive.get_meta("pipeline")


@pytest.fixture(scope="module")
def pipeline_reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pipe")
    script = folder / "pipe.py"
    script.write_text(PIPELINE_SCRIPT)
    refs = {}
    for mode in ("plain", "expand", "noisy", "exact"):
        done = subprocess.run([sys.executable, str(script), str(folder / f"{mode}.sqlite"), "-1", mode],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        refs[mode] = (done.stdout, pipeline_snapshot(folder / f"{mode}.sqlite"))
    return script, refs


# told results (the monitor's replicates come between generations): plain: the GA 1..68, the gradient ascent
# 69..98, the confirmation 99..106; expand: the expansion follows the generation completed at 183 (184 is the
# first tell after it; the first point beyond the old face is told at 187), the GA goes on in the wider box to
# 227, the gradient ascent 228..273, the confirmation 274..279.
# (kills in the GA phase are test_killed_at_a_tell_count_resumes_to_the_same_archive's)
# noisy: the GA's share ends at 143 (7 of the budget of 150 kept), the final confirmation 144..150
# exact: noise-free, the GA's share ends at 135 (15 kept, B / 10), the model steps, one at a time, 136..142 (their
# cap, 7 = B / 20), then the quasi-Newton polish with the other 8: its first stencil (2 points) 143..144, a line
# search 145..147, the next stencil 148..149, a line search 150 (0032); a kill mid-batch in the polish replays its
# tells into a rebuilt stage
@PIPELINE_GROUP
@pytest.mark.parametrize("mode,kill_at,phase", [("plain", 70, ("stage", 0)), ("plain", 100, ("confirm", 0)),
                                                ("expand", 184, ("ga", 1)), ("expand", 230, ("stage", 1)),
                                                ("noisy", 146, ("confirm", 0)), ("exact", 139, ("confirm", 0)),
                                                ("exact", 146, ("stage", 0)), ("exact", 149, ("stage", 0))])
def test_killed_in_any_phase_resumes_to_the_same_archive_and_answer(pipeline_reference, tmp_path, mode, kill_at,
                                                                     phase):
    script, refs = pipeline_reference
    expected_out, expected = refs[mode]
    path = tmp_path / "run.sqlite"
    killed = subprocess.run([sys.executable, str(script), str(path), str(kill_at), mode],
                            capture_output=True, text=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    with Archive(path) as archive:  # the kill landed in the phase it is meant to test (phase, expansions so far)
        state = archive.get_meta("pipeline")
        assert (state["phase"], state["expansions"]) == phase
    done = subprocess.run([sys.executable, str(script), str(path), "-1", mode], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert pipeline_snapshot(path) == expected
    # the same final answer and reasons (this process told only what was left)
    words = done.stdout.split()
    assert words[1] == expected_out.split()[1] and int(words[2]) == int(expected_out.split()[1]) - kill_at
    assert done.stdout.split(" ", 3)[3] == expected_out.split(" ", 3)[3]


@PIPELINE_GROUP
def test_a_finished_run_reopened_spends_nothing_and_says_the_same(pipeline_reference, tmp_path):
    script, refs = pipeline_reference
    expected_out, expected = refs["plain"]
    path = tmp_path / "run.sqlite"
    first = subprocess.run([sys.executable, str(script), str(path), "-1", "plain"], capture_output=True, text=True,
                           timeout=300)
    again = subprocess.run([sys.executable, str(script), str(path), "-1", "plain"], capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 0 and again.returncode == 0, again.stderr
    assert again.stdout.split()[2] == "0"  # no evaluation told
    assert again.stdout.split(" ", 3)[3] == first.stdout.split(" ", 3)[3] == expected_out.split(" ", 3)[3]
    assert pipeline_snapshot(path) == expected
