"""SubprocessEvaluator with small Python scripts as the solver (tests/helpers/fake_solver.py)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tao_opt.adapters.external import SubprocessEvaluator, parse_float, placeholders, substitute

SOLVER = str(Path(__file__).resolve().parent / "helpers" / "fake_solver.py")


def solver(*args):
    return [sys.executable, SOLVER, *args]


def pid_running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2] not in "ZX"


def wait_for_file(path: Path, limit: float = 30.0) -> str:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().strip():
            return path.read_text().strip()
        time.sleep(0.05)
    raise AssertionError(f"{path} never appeared")


def test_json_input_and_output_file(tmp_path):
    ev = SubprocessEvaluator(solver("sphere", "{input}", "{output}"), workdir_root=tmp_path, names=["a", "b"])
    result = ev.evaluate(np.array([1.0, -2.0]), candidate_id=7)
    assert result.ok and result.value == -5.0 and result.wall_time > 0
    workdir = tmp_path / "eval-000007"
    data = json.loads((workdir / "input.json").read_text())
    assert data == {"id": 7, "x": [1.0, -2.0], "params": {"a": 1.0, "b": -2.0}}
    assert (workdir / "stdout.txt").exists() and (workdir / "stderr.txt").exists()


def test_stdout_parsing_last_line(tmp_path):
    ev = SubprocessEvaluator(solver("stdout", "{input}"), workdir_root=tmp_path, output_file=None)
    assert ev.evaluate(np.array([0.25, 0.5]), candidate_id=1).value == 0.75


def test_template_input_and_custom_parser(tmp_path):
    template = "# case {id}\nchord = {chord}\naoa = {aoa}\nbraces {{kept}}\n"
    ev = SubprocessEvaluator(
        solver("template", "{input}", "{output}"),
        workdir_root=tmp_path,
        names=["chord", "aoa"],
        input_file="case.dict",
        input_template=template,
        parser=lambda text: 10 * float(text),
    )
    result = ev.evaluate(np.array([0.1, 2.0]), candidate_id=3)
    assert result.value == pytest.approx(21.0)
    written = (tmp_path / "eval-000003" / "case.dict").read_text()
    assert written == "# case 3\nchord = 0.1\naoa = 2.0\nbraces {kept}\n"


def test_cleanup_on_success_and_kept_on_failure(tmp_path):
    ok = SubprocessEvaluator(solver("sphere", "{input}", "{output}"), workdir_root=tmp_path, cleanup_on_success=True)
    assert ok.evaluate(np.array([1.0]), candidate_id=1).ok
    assert not (tmp_path / "eval-000001").exists()
    bad = SubprocessEvaluator(solver("fail"), workdir_root=tmp_path, cleanup_on_success=True)
    assert not bad.evaluate(np.array([1.0]), candidate_id=2).ok
    assert (tmp_path / "eval-000002" / "stderr.txt").exists()


def test_existing_workdir_gets_a_suffix(tmp_path):
    ev = SubprocessEvaluator(solver("sphere", "{input}", "{output}"), workdir_root=tmp_path)
    ev.evaluate(np.array([1.0]), candidate_id=5)
    ev.evaluate(np.array([2.0]), candidate_id=5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval-000005", "eval-000005-2"]
    assert json.loads((tmp_path / "eval-000005-2" / "input.json").read_text())["x"] == [2.0]


def test_no_candidate_id_gives_unique_dirs(tmp_path):
    ev = SubprocessEvaluator(solver("sphere", "{input}", "{output}"), workdir_root=tmp_path)
    ev.evaluate(np.array([1.0]))
    ev.evaluate(np.array([1.0]))
    assert len(list(tmp_path.iterdir())) == 2


def test_nonzero_exit_reports_stderr_tail(tmp_path):
    result = SubprocessEvaluator(solver("fail"), workdir_root=tmp_path).evaluate(np.array([1.0]), candidate_id=1)
    assert not result.ok
    assert result.failure.startswith("solver failed (exit code 3); stderr tail:")
    assert "negative cell volume in cell 42" in result.failure


def test_stderr_tail_is_limited(tmp_path):
    ev = SubprocessEvaluator(solver("fail"), workdir_root=tmp_path, stderr_tail=10)
    failure = ev.evaluate(np.array([1.0]), candidate_id=1).failure
    assert failure.endswith("in cell 42") and "reading mesh" not in failure


def test_parse_error_and_missing_output(tmp_path):
    garbage = SubprocessEvaluator(solver("garbage", "{output}"), workdir_root=tmp_path)
    failure = garbage.evaluate(np.array([1.0]), candidate_id=1).failure
    assert "could not parse the objective from output file 'output.txt': ValueError" in failure
    missing = SubprocessEvaluator(solver("nooutput"), workdir_root=tmp_path)
    assert "solver wrote no output file 'output.txt'" in missing.evaluate(np.array([1.0]), candidate_id=2).failure


def test_missing_program(tmp_path):
    ev = SubprocessEvaluator([str(tmp_path / "no-such-solver")], workdir_root=tmp_path / "runs")
    failure = ev.evaluate(np.array([1.0]), candidate_id=1).failure
    assert failure.startswith("could not start") and "no-such-solver" in failure


def test_timeout_kills_the_process_group_including_grandchild(tmp_path):
    ev = SubprocessEvaluator(solver("grandchild"), workdir_root=tmp_path, timeout=2.0, kill_grace=1.0)
    result = ev.evaluate(np.array([1.0]), candidate_id=1)
    assert not result.ok and result.failure.startswith("timed out after 2 s")
    grandchild = int(wait_for_file(tmp_path / "eval-000001" / "grandchild.pid"))
    deadline = time.monotonic() + 10
    while pid_running(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_running(grandchild)


def test_sigterm_ignored_gets_sigkill(tmp_path):
    ev = SubprocessEvaluator(solver("stubborn"), workdir_root=tmp_path, timeout=1.5, kill_grace=0.3)
    result = ev.evaluate(np.array([1.0]), candidate_id=1)
    assert "timed out after 1.5 s" in result.failure
    assert not pid_running(int(wait_for_file(tmp_path / "eval-000001" / "stubborn.pid")))


def test_sigterm_to_the_worker_kills_the_solver_first(tmp_path):
    """A process-pool worker (or a batch job) terminated mid-evaluation leaves no solver running."""
    worker_code = (
        "import sys, numpy as np; from tao_opt.adapters.external import SubprocessEvaluator; "
        f"SubprocessEvaluator([sys.executable, {SOLVER!r}, 'grandchild'], workdir_root={str(tmp_path)!r}, "
        "kill_grace=1.0).evaluate(np.zeros(1), candidate_id=1)"
    )
    worker = subprocess.Popen([sys.executable, "-c", worker_code], start_new_session=True)
    try:
        grandchild = int(wait_for_file(tmp_path / "eval-000001" / "grandchild.pid"))
        assert pid_running(grandchild)
        worker.terminate()
        assert worker.wait(timeout=30) == -signal.SIGTERM  # still ends by the signal it got
    finally:
        if worker.poll() is None:
            os.killpg(worker.pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while pid_running(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_running(grandchild)


def test_no_shell_anywhere(tmp_path, monkeypatch):
    """Shell metacharacters in names, paths and literal arguments arrive verbatim; nothing is executed."""
    monkeypatch.chdir(tmp_path)
    names = ["a; touch PWNED_A", "$(touch PWNED_B)", "`touch PWNED_C`|x"]
    root = tmp_path / "runs; touch PWNED_D"
    command = solver("argv", "{output}", "{a; touch PWNED_A}", "{$(touch PWNED_B)}", "{`touch PWNED_C`|x}",
                     "; rm -rf / ; touch PWNED_E", "{workdir}")
    ev = SubprocessEvaluator(command, workdir_root=root, names=names)
    result = ev.evaluate(np.array([1.5, -2.0, 1e-300]), candidate_id=4)
    assert result.ok
    workdir = root / "eval-000004"
    argv = json.loads((workdir / "argv.json").read_text())
    assert argv == ["1.5", "-2.0", "1e-300", "; rm -rf / ; touch PWNED_E", str(workdir.resolve())]
    assert json.loads((workdir / "input.json").read_text())["params"] == dict(zip(names, [1.5, -2.0, 1e-300]))
    leaked = [p for p in (tmp_path, workdir, root) for p in p.glob("PWNED*")]
    assert leaked == []


def test_values_round_trip_exactly(tmp_path):
    x = np.array([0.1 + 0.2, 1 / 3, -7e-17])
    ev = SubprocessEvaluator(solver("argv", "{output}", "{x0}", "{x1}", "{x2}"), workdir_root=tmp_path)
    ev.evaluate(x, candidate_id=1)
    argv = json.loads((tmp_path / "eval-000001" / "argv.json").read_text())
    assert [float(v) for v in argv] == x.tolist()


def test_env_is_passed(tmp_path):
    code = "import os; open('output.txt','w').write(os.environ['TAO_CASE_SCALE'])"
    ev = SubprocessEvaluator([sys.executable, "-c", code], workdir_root=tmp_path, env={"TAO_CASE_SCALE": "2.5"})
    assert ev.evaluate(np.array([0.0]), candidate_id=1).value == 2.5


def test_validation(tmp_path):
    with pytest.raises(TypeError, match="never a shell string"):
        SubprocessEvaluator("solver {input}", workdir_root=tmp_path)
    with pytest.raises(ValueError, match="empty list"):
        SubprocessEvaluator([], workdir_root=tmp_path)
    with pytest.raises(ValueError, match=r"unknown placeholder \{chord\}"):
        SubprocessEvaluator(["solver", "{chord}"], workdir_root=tmp_path, names=["span"])
    with pytest.raises(ValueError, match=r"unknown placeholder \{output\}"):
        SubprocessEvaluator(["solver", "{output}"], workdir_root=tmp_path, output_file=None)
    with pytest.raises(ValueError, match="input_template has an unmatched brace"):
        SubprocessEvaluator(["solver"], workdir_root=tmp_path, input_template="a = {x0\n")
    with pytest.raises(ValueError, match="timeout must be a positive number of seconds or None, got 0"):
        SubprocessEvaluator(["solver"], workdir_root=tmp_path, timeout=0)
    with pytest.raises(ValueError, match="output_file must be a file name relative.*'../out'"):
        SubprocessEvaluator(["solver"], workdir_root=tmp_path, output_file="../out")
    with pytest.raises(ValueError, match="reserved placeholder names"):
        SubprocessEvaluator(["solver"], workdir_root=tmp_path, names=["id"])
    ev = SubprocessEvaluator(["solver", "{x3}"], workdir_root=tmp_path)  # names unknown yet: checked on use
    with pytest.raises(ValueError, match=r"unknown placeholder \{x3\}"):
        ev.evaluate(np.zeros(2), candidate_id=1)
    named = SubprocessEvaluator(["solver"], workdir_root=tmp_path, names=["a", "b"])
    with pytest.raises(ValueError, match="x has 3 parameters but names has 2"):
        named.evaluate(np.zeros(3))


def test_substitute_and_parse_float():
    assert substitute("{a}-{{b}}-{a}", {"a": "1"}) == "1-{b}-1"
    assert placeholders("{a} {{c}} {b}") == {"a", "b"}
    assert parse_float("log\n\n 2.5 \n\n") == 2.5
    with pytest.raises(ValueError, match="empty"):
        parse_float("\n \n")


ESCAPER = """
import os, sys, time
child = os.fork()
if child == 0:
    os.setsid()  # leaves the solver's process group
    with open("escaped.pid", "w") as f:
        f.write(str(os.getpid()))
    time.sleep(300)
    os._exit(0)
if sys.argv[1] == "exit":
    while not os.path.exists("escaped.pid"):
        time.sleep(0.01)
    with open("output.txt", "w") as f:
        f.write("1.5\\n")
    sys.exit(0)
time.sleep(300)
"""


@pytest.mark.parametrize("mode", ["hang", "exit"])
def test_a_child_that_calls_setsid_is_killed_too(tmp_path, mode):
    """A descendant in its own session is found by the run's environment token and killed."""
    ev = SubprocessEvaluator([sys.executable, "-c", ESCAPER, mode], workdir_root=tmp_path, timeout=3.0,
                             kill_grace=0.5)
    result = ev.evaluate(np.array([1.0]), candidate_id=1)
    assert result.ok == (mode == "exit")
    escaped = int(wait_for_file(tmp_path / "eval-000001" / "escaped.pid"))
    deadline = time.monotonic() + 10
    while pid_running(escaped) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_running(escaped)


MEASURE = """
import resource, sys
import numpy as np
from tao_opt.adapters.external import SubprocessEvaluator
solver = "import sys\\nblock = b'x' * 1023 + b'\\\\n'\\nfor _ in range(100 * 1024): sys.stdout.buffer.write(block)\\nprint(2.5)"
ev = SubprocessEvaluator([sys.executable, "-c", solver], workdir_root=sys.argv[1], output_file=None)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
result = ev.evaluate(np.array([1.0]), candidate_id=1)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(result.value, (after - before) / 1024)
"""


def test_100_mb_on_stdout_is_not_read_whole(tmp_path):
    out = subprocess.run([sys.executable, "-c", MEASURE, str(tmp_path)], capture_output=True, text=True, timeout=300,
                         check=True).stdout.split()
    value, grown_mb = float(out[0]), float(out[1])
    assert value == 2.5
    assert (tmp_path / "eval-000001" / "stdout.txt").stat().st_size > 100e6
    assert grown_mb < 20  # the whole output would cost more than 100 MB (bytes) plus its text


def test_output_tail_limits_what_a_custom_parser_sees(tmp_path):
    seen = []
    ev = SubprocessEvaluator([sys.executable, "-c", "print('a' * 5000); print(3.25)"], workdir_root=tmp_path,
                             output_file=None, parser=lambda t: seen.append(len(t)) or float(t.split()[-1]),
                             output_tail=100)
    assert ev.evaluate(np.array([1.0]), candidate_id=1).value == 3.25
    assert seen == [100]
    with pytest.raises(ValueError, match="output_tail"):
        SubprocessEvaluator(["x"], workdir_root=tmp_path, output_tail=0)


def test_a_parse_failure_on_a_cut_output_says_it_was_cut(tmp_path):
    # the number, then more blank lines than output_tail keeps: the tail alone holds no number
    ev = SubprocessEvaluator([sys.executable, "-c", "print(1.5); print(' ' * 30 + chr(10) * 300)"],
                             workdir_root=tmp_path, output_file=None, output_tail=100)
    result = ev.evaluate(np.array([1.0]), candidate_id=1)
    assert result.value is None
    assert "the output is empty" in result.failure and "only its last 100 of" in result.failure
    assert "output_tail=100" in result.failure
    # an output within the limit is not called cut
    short = SubprocessEvaluator([sys.executable, "-c", "print('  ')"], workdir_root=tmp_path, output_file=None,
                                output_tail=100)
    reason = short.evaluate(np.array([1.0]), candidate_id=2).failure
    assert "the output is empty" in reason and "only its last" not in reason


def _evaluate_in_a_thread(ev, x, limit):
    """``ev.evaluate(x)`` in a daemon thread: the result, or None when it did not return within ``limit`` s."""
    out = []
    worker = threading.Thread(target=lambda: out.append(ev.evaluate(np.array(x), candidate_id=1)), daemon=True)
    worker.start()
    worker.join(limit)
    return out[0] if out else None


def test_a_named_pipe_left_as_the_output_fails_its_candidate_instead_of_hanging(tmp_path):
    # open() of a FIFO waits for a writer, and timeout= covered only the solver: the evaluation hung for good
    ev = SubprocessEvaluator([sys.executable, "-c", "import os; os.mkfifo('output.txt')"], workdir_root=tmp_path,
                             timeout=5, kill_grace=1)  # fmt: skip
    result = _evaluate_in_a_thread(ev, [0.5], 10)
    if result is None:  # unblock the reader (a writer end) so that the thread ends
        os.close(os.open(tmp_path / "eval-000001" / "output.txt", os.O_WRONLY | os.O_NONBLOCK))
    assert result is not None, "evaluate() blocked on the named pipe"
    assert not result.ok
    assert "cannot read the output file 'output.txt': not a regular file but a named pipe" in result.failure


def test_an_objective_beyond_the_accepted_magnitude_is_said_so_not_called_not_finite(tmp_path):
    ev = SubprocessEvaluator([sys.executable, "-c", "print(-1.1e150)"], workdir_root=tmp_path, output_file=None)
    failure = ev.evaluate(np.array([0.5]), candidate_id=1).failure
    assert "the objective read from stdout, -1.1e+150, is beyond the largest magnitude accepted (1e+150" in failure
    assert "not finite" not in failure
    ev = SubprocessEvaluator([sys.executable, "-c", "print(1e150)"], workdir_root=tmp_path, output_file=None)
    assert ev.evaluate(np.array([0.5]), candidate_id=2).value == 1e150
