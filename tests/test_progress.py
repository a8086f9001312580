"""The optional progress bar (tqdm): on for a terminal, off otherwise, forced on or off; logging under tao_opt."""

import concurrent.futures as cf
import fcntl
import io
import logging
import os
import pty
import struct
import subprocess
import sys
import termios

import numpy as np
import pytest

from tao_opt import TAOptimizer
from tao_opt.adapters import run
from tao_opt.cli import main
from tao_opt.progress import progress_bar
from tao_opt.stopping.rules import MaxEvaluations

pytest.importorskip("tqdm", reason="the progress extra is not installed")


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def peak(x):
    return -float(np.sum((np.asarray(x) - 0.3) ** 2))


def small_optimizer(n=24):
    return TAOptimizer([(0, 1), (0, 1)], population_size=6, seed=2, monitor=None, stop_rules=[MaxEvaluations(n)])


@pytest.fixture
def doe_csv(tmp_path):
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, size=(20, 2))
    path = tmp_path / "doe.csv"
    path.write_text("a,b,f\n" + "".join(f"{a!r},{b!r},{peak([a, b])!r}\n" for a, b in X.tolist()))
    return path


def test_auto_mode_follows_the_terminal():
    pipe, tty = io.StringIO(), Terminal()
    off = progress_bar(total=5, stream=pipe)
    on = progress_bar(total=5, stream=tty, desc="run")
    for bar in (off, on):
        bar.update(5, best=1.5)
        bar.close()
    assert not off.shown and pipe.getvalue() == ""
    assert on.shown and "run: 100%" in tty.getvalue() and "5/5" in tty.getvalue()
    assert "best 1.5" in tty.getvalue()
    assert off.n == on.n == 5 and off.best == on.best == 1.5  # the count is kept either way


def test_forced_on_and_off():
    stream = io.StringIO()
    with progress_bar(total=4, enabled=True, stream=stream, unit="step") as bar:
        bar.update(2)
        bar.update(4)
    assert bar.shown and "4/4" in stream.getvalue() and "step" in stream.getvalue()
    tty = Terminal()
    with progress_bar(total=4, enabled=False, stream=tty) as bar:
        bar.update(4)
    assert not bar.shown and tty.getvalue() == ""


def test_missing_tqdm(monkeypatch):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    assert not progress_bar(stream=Terminal()).shown  # auto: silently off
    with pytest.raises(ImportError, match=r'pip install "tao-opt\[progress\]"'):
        progress_bar(enabled=True)


def test_validation():
    with pytest.raises(ValueError, match="total must be an integer >= 1 or None, got 0"):
        progress_bar(total=0)
    with pytest.raises(ValueError, match="enabled must be True, False or None, got 'yes'"):
        progress_bar(enabled="yes")
    bar = progress_bar(enabled=False)
    with pytest.raises(ValueError, match="n_evaluations must be an integer >= 0, got -1"):
        bar.update(-1)
    with pytest.raises(ValueError, match="best_interval must be a number of seconds >= 0, got -1"):
        bar.tracker(small_optimizer(), best_interval=-1)


def test_tracker_follows_a_parallel_run():
    opt = small_optimizer()
    stream = io.StringIO()
    counts = []
    with progress_bar(total=24, enabled=True, stream=stream) as bar, cf.ThreadPoolExecutor(max_workers=2) as pool:
        track = bar.tracker(opt, best_interval=0.0)

        def progress(event):
            track(event)
            counts.append(bar.n)

        stats = run(opt, peak, executor=pool, progress=progress)
    assert counts == list(range(1, 25)) and stats.n_told == 24
    assert bar.n == opt.n_evaluations == 24
    assert bar.best == pytest.approx(opt.best.value)
    assert "24/24" in stream.getvalue() and f"best {opt.best.value:.6g}" in stream.getvalue()


def test_tracker_reads_the_best_value_rarely_but_shows_the_last():
    opt = small_optimizer(12)
    with progress_bar(total=12, enabled=True, stream=io.StringIO()) as bar:
        run(opt, peak, executor=cf.ThreadPoolExecutor(max_workers=1), progress=bar.tracker(opt, best_interval=3600))
        assert bar.n == 12 and bar.best is not None  # first call only: the best after one result
        first_best = bar.best
    assert bar.best == pytest.approx(opt.best.value) and bar.best >= first_best  # close() shows the final one


def test_cli_bar_only_on_a_terminal_or_when_asked(doe_csv, capsys):
    assert main(["analyze", str(doe_csv), "--objective", "f"]) == 0
    assert capsys.readouterr().err == ""  # pytest's capture is not a terminal: no bar
    assert main(["analyze", str(doe_csv), "--objective", "f", "--progress"]) == 0
    captured = capsys.readouterr()
    assert "tao-opt analyze: 100%" in captured.err and "4/4" in captured.err
    assert "tao-opt analyze" not in captured.out and "Recommendation:" in captured.out


def test_cli_bar_in_a_pseudo_terminal(doe_csv):
    def stderr_of(*extra):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 24 rows, 100 columns
        try:
            proc = subprocess.run([sys.executable, "-m", "tao_opt.cli", "analyze", str(doe_csv), "--objective", "f",
                                   *extra], stdout=subprocess.PIPE, stderr=slave, timeout=120)
            os.close(slave)
            slave = None
            chunks = []
            while True:
                try:
                    data = os.read(master, 4096)
                except OSError:  # EIO: the terminal's other side is closed
                    break
                if not data:
                    break
                chunks.append(data)
        finally:
            os.close(master)
            if slave is not None:
                os.close(slave)
        assert proc.returncode == 0
        return b"".join(chunks).decode()

    assert "tao-opt analyze: 100%" in stderr_of()
    assert stderr_of("--no-progress") == ""


def test_cli_verbose_logs_under_tao_opt(doe_csv, capsys, caplog):
    root = logging.getLogger("tao_opt")
    before = (list(root.handlers), root.level, root.propagate)
    assert main(["analyze", str(doe_csv), "--objective", "f", "-v", "--no-progress"]) == 0
    assert "tao-opt: parameters: a, b" in capsys.readouterr().err.splitlines()
    assert (list(root.handlers), root.level, root.propagate) == before  # the CLI's handler is removed again
    assert main(["analyze", str(doe_csv), "--objective", "f", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""  # without -v: warnings only
    with caplog.at_level(logging.DEBUG, logger="tao_opt"):
        progress_bar(enabled=False)
    assert [(r.name, r.getMessage()) for r in caplog.records] == [("tao_opt.progress", "progress bar off")]
