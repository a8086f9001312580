"""Run an external solver (CFD, FEM...) as the objective, one process per candidate.

The command is an argument list; placeholders are substituted *inside each
argument*, and the list goes to :class:`subprocess.Popen` with ``shell=False``, so
no parameter value, parameter name or path ever reaches a shell.

Placeholders (in the command and in an input template):

=================  ==============================================================
``{input}``        absolute path of the input file written for this candidate
``{output}``       absolute path of the output file (when ``output_file`` is set)
``{workdir}``      absolute path of the candidate's working directory
``{id}``           the candidate id (archive id; a unique token when unknown)
``{<name>}``       the value of the parameter called ``<name>`` (``{x0}``, ``{chord}``),
                   written as the shortest text that reads back as the same float
``{{`` and ``}}``  literal braces
=================  ==============================================================

Parameter names may be any text without braces; an unknown placeholder is a
``ValueError`` when the evaluator is built (or, when the names are not given, at
the first evaluation, where they default to ``x0, x1, ...``).
"""

from __future__ import annotations

import errno
import json
import logging
import os
import re
import shutil
import signal
import stat
import subprocess
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

import numpy as np

from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE, EvalResult, as_objective_value
from tao_opt.validation import check_int, is_finite_float, is_plain_number

from .evaluators import BaseEvaluator

__all__ = ["SubprocessEvaluator", "parse_float", "substitute"]

logger = logging.getLogger("tao_opt.adapters")

_FIXED_KEYS = ("input", "output", "workdir", "id")
_TOKEN = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")
_XN = re.compile(r"x\d+")
_STDOUT_FILE = "stdout.txt"
_STDERR_FILE = "stderr.txt"


def substitute(text: str, values: Mapping[str, str], *, argument: str = "text") -> str:
    """Replace each ``{key}`` in ``text`` by ``values[key]``; ``{{``/``}}`` are literal braces.

    This is plain string replacement, never ``str.format`` (no attribute access, no
    format specs) and never a shell.

    Raises:
        ValueError: an unknown key, or an unmatched brace; the message names ``argument``.
    """

    def replace(match: re.Match[str]) -> str:
        token = match.group(0)
        if token == "{{":
            return "{"
        if token == "}}":
            return "}"
        key = match.group(1)
        if key is None:
            raise ValueError(f"{argument} has an unmatched brace in {text!r} (write {{{{ or }}}} for a literal one)")
        if key not in values:
            known = ", ".join("{" + k + "}" for k in values)
            raise ValueError(f"{argument} has an unknown placeholder {{{key}}} in {text!r}; known: {known}")
        return values[key]

    return _TOKEN.sub(replace, text)


def placeholders(text: str) -> set[str]:
    """The placeholder keys used in ``text`` (without the braces)."""
    return {m.group(1) for m in _TOKEN.finditer(text) if m.group(1) is not None}


def parse_float(text: str) -> float:
    """Default parser: the objective is the single number on the last non-empty line of ``text``.

    For an output file holding just ``"0.8123\\n"`` this is that number; for a solver's
    stdout it is the last line it printed.

    Raises:
        ValueError: no non-empty line, or the last one is not a single plain number (ASCII
            digits, an optional sign, point and exponent, or inf/nan).
        TypeError: ``text`` is not a string.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be a string (the solver's output), got {type(text).__name__}")
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        raise ValueError("the output is empty")
    if not is_plain_number(lines[-1]):  # as the CSV reader: no "1_000", no non-ASCII digits
        raise ValueError(f"the last line of the output is not a single number: {lines[-1][:80]!r}")
    return float(lines[-1])


@dataclass(frozen=True)
class _Run:
    """What came out of one solver process."""

    returncode: int | None  # None when it was killed for its time limit
    timed_out: bool
    stderr_tail: str


class SubprocessEvaluator(BaseEvaluator):
    """Evaluate each candidate by running an external command in its own working directory.

    For each candidate: create ``<workdir_root>/eval-<id>`` (``-2``, ``-3``... appended when
    it exists), write the input file there, run the command there (``stdin`` closed,
    ``stdout.txt`` and ``stderr.txt`` kept), then read the objective from ``output_file`` (or
    stdout) with ``parser``. The candidate fails, with the tail of stderr in its reason and
    its directory kept, when the command cannot start, exits non-zero or by a signal, exceeds
    ``timeout``, writes no output file, or the parser raises or returns a non-finite number.
    On a timeout, and after a normal exit for any process left behind, the solver's processes
    get SIGTERM, then SIGKILL after ``kill_grace`` seconds. How those processes are found
    (process group, ``TAO_OPT_SOLVER_TOKEN``) and the output limit: "External solvers" in
    ``docs/guide/parallel-and-distributed.md``.

    Args:
        command: the argument list, e.g. ``["simpleFoam", "-case", "{workdir}"]``
            (placeholders as in the module docstring).
        workdir_root: the folder holding the working directories (created if needed).
        names: the parameter names usable as placeholders (default ``x0, x1, ...``).
        input_file: the input file's name inside the working directory (a subfolder, such as
            ``case/params.json``, is created as needed).
        input_template: a text in which placeholders are substituted; None to write
            JSON ``{"id": id, "x": [...], "params": {name: value}}``.
        output_file: the solver's output file, relative to the working directory;
            None to parse stdout instead.
        parser: ``parser(text) -> float`` (default :func:`parse_float`); module-level
            (picklable) to run in a process pool or on Dask.
        timeout: the time limit per evaluation, seconds (None: no limit).
        kill_grace: seconds between SIGTERM and SIGKILL.
        cleanup_on_success: remove the working directory after a successful evaluation.
        env: extra environment variables for the solver (added to the current environment).
        stderr_tail: how many characters of the end of stderr go into a failure reason.
        output_tail: bytes of the end of the output (file or stdout) handed to
            ``parser`` (None: all of it).

    Raises:
        TypeError: ``command`` is a string (give a list) or holds non-strings; ``parser`` is not callable;
            ``workdir_root``, ``input_file`` or ``output_file`` of the wrong type.
        ValueError: an empty command, an unknown placeholder, ``{output}`` without an
            ``output_file``, a non-positive ``timeout``, a negative ``kill_grace``,
            an ``input_file``/``output_file`` that is not a plain relative file path,
            ``names`` repeated, empty or with braces, an ``env`` name with ``=`` or NUL.
    """

    batch_size: int | None = 1

    def __init__(
        self,
        command: Sequence[str],
        *,
        workdir_root: str | os.PathLike[str],
        names: Sequence[str] | None = None,
        input_file: str = "input.json",
        input_template: str | None = None,
        output_file: str | None = "output.txt",
        parser: Callable[[str], float] | None = None,
        timeout: float | None = None,
        kill_grace: float = 5.0,
        cleanup_on_success: bool = False,
        env: Mapping[str, str] | None = None,
        stderr_tail: int = 2000,
        output_tail: int | None = 1 << 20,
    ) -> None:
        self.command = _check_command(command)
        if not isinstance(workdir_root, (str, os.PathLike)):
            raise TypeError(f"workdir_root must be a folder path, got {type(workdir_root).__name__} {workdir_root!r}")
        self.workdir_root = Path(workdir_root)
        self.names = None if names is None else tuple(str(n) for n in names)
        if self.names is not None:
            bad = [n for n in self.names if not n or "{" in n or "}" in n]
            if bad or len(set(self.names)) != len(self.names):
                raise ValueError(f"names must be distinct, non-empty and without braces, got {list(self.names)}")
        self.input_file = _check_relative(input_file, "input_file")
        self.output_file = None if output_file is None else _check_relative(output_file, "output_file")
        self.input_template = input_template
        if parser is not None and not callable(parser):
            raise TypeError(f"parser must be callable, got {type(parser).__name__} {parser!r}")
        self.parser = parser if parser is not None else parse_float
        self.timeout = _check_positive(timeout, "timeout", allow_none=True)
        self.kill_grace = _check_non_negative(kill_grace, "kill_grace")
        self.cleanup_on_success = bool(cleanup_on_success)
        self.env = None if env is None else {str(k): str(v) for k, v in env.items()}
        for key, val in (self.env or {}).items():
            if not key or "=" in key or "\0" in key or "\0" in val:
                raise ValueError(f"env: {key!r} is not a valid environment variable (no '=' or NUL in a name)")
        check_int("stderr_tail", stderr_tail, minimum=0)
        self.stderr_tail = stderr_tail
        check_int("output_tail", output_tail, minimum=1, allow_none=True)
        self.output_tail = output_tail
        # Without names, {x0}, {x1}... are allowed now and checked against len(x) on use.
        used = placeholders(" ".join(self.command) + " " + (input_template or ""))
        self._check_placeholders(self.names if self.names is not None else sorted(k for k in used if _XN.fullmatch(k)))

    # --- public -------------------------------------------------------------------------

    def evaluate(self, x: np.ndarray, *, candidate_id: int | None = None) -> EvalResult:
        """Run the command for one candidate and return its result (never raises for solver errors).

        Raises:
            ValueError: ``x`` is not 1-D or its length does not match ``names``; ``candidate_id``
                is not an integer or None.
            OSError: the working directory or the input file cannot be created.
            KeyboardInterrupt: re-raised after the solver's process group was killed.
        """
        if candidate_id is not None and (
            isinstance(candidate_id, (bool, np.bool_)) or not isinstance(candidate_id, (int, np.integer))
        ):
            raise ValueError(f"candidate_id must be an integer or None, got {candidate_id!r}")
        x = np.asarray(x, dtype=float)
        names = self._names_for(x)
        start = time.perf_counter()
        workdir = self._make_workdir(candidate_id)
        token = str(candidate_id) if candidate_id is not None else workdir.name
        values = self._values(x, names, workdir, token)
        self._write_input(workdir, x, names, token, values)
        argv = [substitute(arg, values, argument="command") for arg in self.command]
        run = self._run(argv, workdir)
        result = self._result(run, workdir, time.perf_counter() - start)
        if result.ok and self.cleanup_on_success:
            shutil.rmtree(workdir, ignore_errors=True)
        elif not result.ok:
            logger.info("candidate %s failed in %s: %s", token, workdir, result.failure)
        return result

    def __repr__(self) -> str:
        return f"SubprocessEvaluator({self.command!r}, workdir_root={str(self.workdir_root)!r})"

    # --- steps --------------------------------------------------------------------------

    def _names_for(self, x: np.ndarray) -> tuple[str, ...]:
        if x.ndim != 1:
            raise ValueError(f"x must be a 1-D array, got shape {x.shape}")
        if self.names is None:
            names = tuple(f"x{i}" for i in range(len(x)))
            self._check_placeholders(names)
            return names
        if len(self.names) != len(x):
            raise ValueError(f"x has {len(x)} parameters but names has {len(self.names)}: {list(self.names)}")
        return self.names

    def _check_placeholders(self, names: Sequence[str]) -> None:
        clash = sorted(set(names) & set(_FIXED_KEYS))
        if clash:
            raise ValueError(f"names must not use the reserved placeholder names {list(_FIXED_KEYS)}, got {clash}")
        known = {key: "" for key in (*_FIXED_KEYS, *names)}
        if self.output_file is None:
            del known["output"]
        for arg in self.command:
            substitute(arg, known, argument="command")
        if self.input_template is not None:
            substitute(self.input_template, known, argument="input_template")

    def _make_workdir(self, candidate_id: int | None) -> Path:
        self.workdir_root.mkdir(parents=True, exist_ok=True)
        stem = f"eval-{candidate_id:06d}" if candidate_id is not None else f"eval-{uuid.uuid4().hex[:12]}"
        # os.mkdir is atomic: two processes never get the same folder.
        for attempt in range(1, 10_000):
            path = self.workdir_root / (stem if attempt == 1 else f"{stem}-{attempt}")
            try:
                path.mkdir()
                return path.resolve()
            except FileExistsError:
                continue
        raise OSError(f"could not create a working directory for {stem} under {self.workdir_root}")

    def _values(self, x: np.ndarray, names: Sequence[str], workdir: Path, token: str) -> dict[str, str]:
        values = {
            "input": str(workdir / self.input_file),
            "workdir": str(workdir),
            "id": token,
        }
        if self.output_file is not None:
            values["output"] = str(workdir / self.output_file)
        values.update({name: repr(float(v)) for name, v in zip(names, x)})
        return values

    def _write_input(
        self, workdir: Path, x: np.ndarray, names: Sequence[str], token: str, values: Mapping[str, str]
    ) -> None:
        if self.input_template is None:
            ident: int | str = int(token) if token.isdigit() else token
            payload = {
                "id": ident,
                "x": [float(v) for v in x],
                "params": {name: float(v) for name, v in zip(names, x)},
            }
            text = json.dumps(payload, indent=2) + "\n"
        else:
            text = substitute(self.input_template, values, argument="input_template")
        target = workdir / self.input_file
        target.parent.mkdir(parents=True, exist_ok=True)  # "case/params.json": its folder in the working directory
        target.write_text(text, encoding="utf-8")

    def _run(self, argv: list[str], workdir: Path) -> _Run:
        token = uuid.uuid4().hex
        env = {**os.environ, **(self.env or {}), TOKEN_VARIABLE: token}
        with open(workdir / _STDOUT_FILE, "wb") as out, open(workdir / _STDERR_FILE, "wb") as err:
            try:
                proc = subprocess.Popen(
                    argv,
                    cwd=workdir,
                    stdin=subprocess.DEVNULL,
                    stdout=out,
                    stderr=err,
                    env=env,
                    shell=False,
                    start_new_session=True,  # own process group: a timeout kills its children too
                )
            except OSError as exc:
                return _Run(None, False, f"could not start {argv[0]!r}: {exc}")
            timed_out = False
            try:
                with _kill_on_sigterm(proc, self.kill_grace, token):
                    proc.wait(timeout=self.timeout)
            except subprocess.TimeoutExpired:
                timed_out = True
                logger.warning("solver in %s exceeded %s s: killing its processes", workdir, self.timeout)
                kill_group(proc, self.kill_grace, token)
            except BaseException:  # Ctrl-C or cancellation: never leave a solver running
                kill_group(proc, self.kill_grace, token)
                raise
            # Stragglers (daemons started by the solver) go with it.
            kill_group(proc, self.kill_grace, token)
        tail = _tail(workdir / _STDERR_FILE, self.stderr_tail)
        return _Run(None if timed_out else proc.returncode, timed_out, tail)

    def _result(self, run: _Run, workdir: Path, elapsed: float) -> EvalResult:
        if run.timed_out:
            return EvalResult.failed(_with_tail(f"timed out after {self.timeout:g} s", run.stderr_tail), elapsed)
        if run.returncode is None:  # could not start
            return EvalResult.failed(run.stderr_tail, elapsed)
        if run.returncode != 0:
            what = f"killed by signal {-run.returncode}" if run.returncode < 0 else f"exit code {run.returncode}"
            return EvalResult.failed(_with_tail(f"solver failed ({what})", run.stderr_tail), elapsed)
        source = workdir / (self.output_file or _STDOUT_FILE)
        label = f"output file {self.output_file!r}" if self.output_file else "stdout"
        try:
            text, n_read, size = _read_output(source, self.output_tail, last_line_only=self.parser is parse_float)
        except FileNotFoundError:
            return EvalResult.failed(_with_tail(f"solver wrote no {label}", run.stderr_tail), elapsed)
        except OSError as exc:  # a folder or a named pipe in its place, or the working directory replaced
            reason = f"cannot read the {label}: {exc.strerror or exc}"
            return EvalResult.failed(_with_tail(reason, run.stderr_tail), elapsed)
        try:
            raw = self.parser(text)
            value = as_objective_value(raw)
        except Exception as exc:  # the parser is user code
            reason = f"could not parse the objective from {label}: {type(exc).__name__}: {exc}"
            if n_read < size and self.output_tail is not None and n_read >= self.output_tail:
                reason += f" (only its last {n_read} of {size} bytes were read: output_tail={self.output_tail})"
            return EvalResult.failed(_with_tail(reason, run.stderr_tail), elapsed)
        if value is None:
            if raw is not None and np.isfinite(np.asarray(raw, dtype=float)).all():  # a real number: too large
                reason = (
                    f"the objective read from {label}, {raw!r}, is beyond the largest magnitude accepted "
                    f"({MAX_OBJECTIVE_MAGNITUDE:g}: the analysis squares values)"
                )
            else:
                reason = f"the objective read from {label} is not finite"
            return EvalResult.failed(_with_tail(reason, run.stderr_tail), elapsed)
        return EvalResult(value, None, elapsed)


# --- process groups ----------------------------------------------------------------------


#: Environment variable carrying a random token per solver run; its descendants inherit it.
TOKEN_VARIABLE = "TAO_OPT_SOLVER_TOKEN"


def _read_output(path: Path, limit: int | None, *, last_line_only: bool) -> tuple[str, int, int]:
    """The output's text, or only its last ``limit`` bytes; ``last_line_only``: back to the last
    non-empty line. Returns the text, the bytes read and the file's size.

    Raises:
        OSError: ``path`` cannot be opened, or is not a regular file (a folder, a named pipe,
            a device, a socket: a solver may leave one there, and reading a pipe would block
            for good, whatever the timeout).
    """
    # O_NONBLOCK: opening a named pipe does not wait for a writer; it is refused by the check below
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        mode = os.fstat(fd).st_mode
    except BaseException:
        os.close(fd)
        raise
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        raise OSError(errno.EINVAL, f"not a regular file but {_file_kind(mode)}", str(path))
    with os.fdopen(fd, "rb") as f:
        size = f.seek(0, os.SEEK_END)
        cap = size if limit is None else min(size, limit)
        if not last_line_only:
            f.seek(size - cap)
            return f.read(cap).decode("utf-8", errors="replace"), cap, size
        block = 4096
        while True:  # grow the window until it holds a whole non-empty last line (or the cap)
            take = min(cap, block)
            f.seek(size - take)
            data = f.read(take)
            stripped = data.rstrip()
            if take == cap or (stripped and b"\n" in stripped.lstrip()) or (stripped and take == size):
                return data.decode("utf-8", errors="replace"), take, size
            block *= 4


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return f"a special file (mode {stat.S_IFMT(mode):#o})"


@contextmanager
def _kill_on_sigterm(proc: subprocess.Popen[bytes], grace: float, token: str | None = None) -> Iterator[None]:
    """While the block runs, a SIGTERM to this process first kills the solver's group.

    The solver runs in its own session, so a process-pool worker terminated by the
    runner, or a batch job cancelled by SLURM/PBS, would otherwise leave it running.
    After the clean-up the previous handler is restored and the signal re-sent, so
    the process still ends as the sender intended. Signal handlers can be set only
    in the main thread (process-pool workers); elsewhere (Dask worker threads) this
    does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is None:  # installed from C: restore the default action
        previous = signal.SIG_DFL

    def handler(signum: int, frame: object) -> None:
        logger.warning("SIGTERM while solver %d runs: killing its processes first", proc.pid)
        kill_group(proc, grace, token)
        signal.signal(signal.SIGTERM, previous)
        os.kill(os.getpid(), signum)

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def kill_group(proc: subprocess.Popen[bytes], grace: float, token: str | None = None) -> None:
    """SIGTERM the solver's processes, then SIGKILL what is left after ``grace`` seconds.

    The solver's processes: the process group led by ``proc`` and, with
    ``token`` (on Linux), every process whose environment holds
    ``TAO_OPT_SOLVER_TOKEN=token`` (descendants that left the group with
    ``setsid()``). Reaps ``proc``. Does nothing when none is alive.
    """
    pgid = proc.pid  # start_new_session=True: the solver leads its own group
    escaped = _token_members(token)
    if _group_alive(pgid) or escaped:
        _signal_group(pgid, signal.SIGTERM)
        _signal_pids(escaped, signal.SIGTERM)
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and (_group_alive(pgid) or _token_members(token)):
            _reap(proc)
            time.sleep(0.05)
        if _group_alive(pgid):
            _signal_group(pgid, signal.SIGKILL)
        _signal_pids(_token_members(token), signal.SIGKILL)
    try:
        proc.wait(timeout=max(grace, 1.0))
    except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL cannot be ignored
        logger.error("solver process %d did not exit after SIGKILL", proc.pid)


def _token_members(token: str | None) -> list[int]:
    """Live processes (not this one, not zombies) whose environment holds this solver run's token."""
    proc_root = Path("/proc")
    if token is None or not proc_root.is_dir():
        return []
    needle = f"{TOKEN_VARIABLE}={token}".encode()
    me = os.getpid()
    found = []
    for entry in proc_root.iterdir():
        if not entry.name.isdigit() or int(entry.name) == me:
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:  # gone, or another user's process
            continue
        if needle in environ.split(b"\0") and _not_zombie(entry):
            found.append(int(entry.name))
    return found


def _not_zombie(entry: Path) -> bool:
    try:
        stat = (entry / "stat").read_text()
    except OSError:
        return False
    fields = stat[stat.rfind(")") + 2 :].split()
    return bool(fields) and fields[0] not in ("Z", "X")


def _signal_pids(pids: list[int], sig: signal.Signals) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except (ProcessLookupError, PermissionError):
            pass


def _reap(proc: subprocess.Popen[bytes]) -> None:
    # The leader turns into a zombie when it exits; reaping it lets the group disappear.
    proc.poll()


def _signal_group(pgid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _group_alive(pgid: int) -> bool:
    """True while some process of group ``pgid`` runs (zombies do not count)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    proc_root = Path("/proc")
    if not proc_root.is_dir():  # not Linux: killpg(0) succeeding is all we know
        return True
    for entry in proc_root.iterdir():
        if entry.name.isdigit() and _live_member(entry, pgid):
            return True
    return False


def _live_member(entry: Path, pgid: int) -> bool:
    try:
        stat = (entry / "stat").read_text()
    except OSError:
        return False
    # Format: "pid (comm) state ppid pgrp ..."; comm may contain spaces and parentheses.
    fields = stat[stat.rfind(")") + 2 :].split()
    return len(fields) > 2 and int(fields[2]) == pgid and fields[0] not in ("Z", "X")


# --- small helpers -------------------------------------------------------------------------


def _tail(path: Path, n: int) -> str:
    """The last ``n`` characters of a (possibly huge) log file, trailing blanks removed."""
    if n == 0:
        return ""
    try:
        with open(path, "rb") as f:
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - 4 * n - 1024))  # UTF-8: at most 4 bytes per character
            data = f.read()
    except OSError:
        return ""
    return data.decode("utf-8", errors="replace").rstrip()[-n:].strip()


def _with_tail(reason: str, tail: str) -> str:
    return f"{reason}; stderr tail:\n{tail}" if tail else f"{reason}; stderr was empty"


def _check_command(command: Sequence[str]) -> tuple[str, ...]:
    if isinstance(command, (str, bytes)):
        raise TypeError(
            f"command must be a list of arguments (never a shell string), got the string {command!r}; "
            "split it yourself, e.g. ['solver', '-i', '{input}']"
        )
    args = tuple(command)
    if not args:
        raise ValueError("command must hold at least the program to run, got an empty list")
    bad = [a for a in args if not isinstance(a, (str, os.PathLike))]
    if bad:
        raise TypeError(f"command arguments must be strings, got {bad!r}")
    return tuple(os.fspath(a) for a in args)


def _check_relative(name: str, argument: str) -> str:
    if not isinstance(name, str):
        raise TypeError(f"{argument} must be a file name (a string), got {type(name).__name__} {name!r}")
    path = Path(name)
    if not name or "\0" in name or path.is_absolute() or ".." in path.parts or path.name in ("", "."):
        raise ValueError(f"{argument} must be a file name relative to the working directory, got {name!r}")
    return name


def _check_positive(value: float | None, argument: str, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not is_finite_float(value) or value <= 0:
        raise ValueError(
            f"{argument} must be a positive number of seconds{' or None' if allow_none else ''}, got {value!r}"
        )
    return float(value)


def _check_non_negative(value: float, argument: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not is_finite_float(value) or value < 0:
        raise ValueError(f"{argument} must be a non-negative number of seconds, got {value!r}")
    return float(value)
