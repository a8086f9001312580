"""One writer per archive file: an OS advisory lock on a sidecar file, plus a writer row in the file.

The first write of an :class:`~tao_opt.archive.Archive` on a file takes an
exclusive, non-blocking ``flock`` on ``<file>.lock`` (created with the user's
umask and left in place; it is released when the archive is closed or its
process dies, whatever the cause). ``flock`` locks belong to one open file, so
a second Archive in the same process is refused just as another process is.
The holder (pid, host, a random token, the time) is written into the lock file
and into the archive's ``tao_opt_writer`` table; every later write transaction
checks that the row still holds this writer's token, which catches a second
writer where advisory locks do not work (some network file systems). A row
left by a writer whose lock is free (a killed process) is reclaimed.

The lock file is named after the archive's real file (symbolic links resolved),
so a writer that reaches the archive through a link takes the same lock. A row
is reclaimed through a free lock only when the lock file names that row's
writer; when it does not (the lock file was removed and created again, or the
file is reached through a hard link), a row of this host is reclaimed only when
its process has ended.
"""

from __future__ import annotations

import gc
import json
import logging
import os
import secrets
import socket
import time
from pathlib import Path

try:  # pragma: no cover  (absent on Windows: the writer row alone guards the file there)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = ["ArchiveLockedError", "WriterIdentity", "WriterLock", "archive_files", "is_archive_file"]

logger = logging.getLogger("tao_opt.archive")

#: The files SQLite (``-wal``, ``-shm``, ``-journal``) and the writer lock (``.lock``) keep beside an archive.
COMPANION_SUFFIXES = ("-wal", "-shm", "-journal", ".lock")

#: The tokens of the writer locks this process holds (a writer row of this pid is alive when its token is here).
_HELD_TOKENS: set[str] = set()


def _resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, RuntimeError):  # a symbolic-link loop: the path as given
        return path.absolute()


def archive_files(path: str | os.PathLike[str]) -> list[Path]:
    """The archive file ``path`` and its companions (:data:`COMPANION_SUFFIXES`), for the path as given and
    for the file it resolves to through symbolic links (absolute paths, given ones first)."""
    found: list[Path] = []
    for base in (Path(path).absolute(), _resolved(Path(path))):
        for p in (base, *(base.with_name(base.name + suffix) for suffix in COMPANION_SUFFIXES)):
            if p not in found:
                found.append(p)
    return found


def is_archive_file(candidate: str | os.PathLike[str], archive: str | os.PathLike[str]) -> bool:
    """Whether ``candidate`` names the archive file ``archive`` or one of its companions: the same path once
    symbolic links are resolved, or an existing file that is one of them through a hard link."""
    target = _resolved(Path(candidate))
    for p in archive_files(archive):
        if target == p or target == _resolved(p):
            return True
        try:
            if target.exists() and p.exists() and os.path.samefile(target, p):
                return True
        except OSError:
            continue
    return False


class ArchiveLockedError(RuntimeError):
    """Another writer holds the archive file, or waiting for SQLite's write lock timed out."""


class WriterIdentity:
    """Who writes: process id, host name and a random token unique to one Archive object."""

    __slots__ = ("host", "pid", "since", "token")

    def __init__(self) -> None:
        self.pid = os.getpid()
        self.host = socket.gethostname()
        self.token = secrets.token_hex(16)
        self.since = time.time()

    def describe(self) -> str:
        return f"pid {self.pid} on host {self.host!r}"


def describe_holder(pid: object, host: object, since: object) -> str:
    """Human-readable description of a writer row or lock-file content."""
    when = ""
    if isinstance(since, (int, float)):
        when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(since))
    return f"pid {pid} on host {host!r}{when}"


def writer_alive(pid: int, token: object) -> bool:
    """Whether the writer of a row of this host (its pid and token) may still be writing: its token is held
    in this process, or another process with its pid runs."""
    if pid == os.getpid():
        if token in _HELD_TOKENS:
            gc.collect()  # an Archive dropped without close() holds its lock until it is collected
        return token in _HELD_TOKENS
    return pid_alive(pid)


def pid_alive(pid: int) -> bool:
    """True when a process with this id runs on this host (or cannot be signalled by us)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class WriterLock:
    """The exclusive advisory lock on ``<archive>.lock``; see the module docstring.

    Raises:
        ArchiveLockedError: from :meth:`acquire`, when another Archive object
            (in this or another process) holds the lock; the message names the
            holder written in the lock file.
    """

    def __init__(self, path: Path, identity: WriterIdentity) -> None:
        self._fd: int | None = None  # first: __del__ reads it even when the rest fails
        self.path = path.with_name(path.name + ".lock")  # ValueError for a path with no name
        real = _resolved(path)  # a writer through a symbolic link takes the same lock
        if real.name:
            self.path = real.with_name(real.name + ".lock")
        self.archive_path = path
        self.identity = identity
        #: The token the lock file held when :meth:`acquire` took it (None: empty, new or unreadable): the
        #: writer whose lock this was, and which has ended since its lock is free.
        self.previous_token: str | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    @property
    def available(self) -> bool:
        """False where advisory locks do not exist (the writer row guards alone)."""
        return fcntl is not None

    def acquire(self) -> None:
        if self._fd is not None or fcntl is None:
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise ArchiveLockedError(
                f"archive {str(self.archive_path)!r}: cannot create its lock file {str(self.path)!r} ({exc})"
            ) from None
        try:
            if not self._try_lock(fd):
                gc.collect()  # an Archive dropped without close() holds its lock until it is collected
                if not self._try_lock(fd):
                    holder = self._read_holder(fd)
                    raise ArchiveLockedError(
                        f"archive {str(self.archive_path)!r} is being written by another Archive ({holder}); "
                        "a file has one writer at a time: close the other one, or open this one with read_only=True"
                    )
            self.previous_token = self._read_token(fd)
            me = self.identity
            os.ftruncate(fd, 0)
            os.pwrite(
                fd, json.dumps({"pid": me.pid, "host": me.host, "token": me.token, "since": me.since}).encode(), 0
            )
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        _HELD_TOKENS.add(self.identity.token)

    @staticmethod
    def _try_lock(fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        return True

    @staticmethod
    def _read_holder(fd: int) -> str:
        try:
            info = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
            return describe_holder(info.get("pid"), info.get("host"), info.get("since"))
        except (ValueError, AttributeError, OSError):
            return "holder unknown"

    @staticmethod
    def _read_token(fd: int) -> str | None:
        try:
            token = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}").get("token")
        except (ValueError, AttributeError, OSError):
            return None
        return token if isinstance(token, str) else None

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            _HELD_TOKENS.discard(self.identity.token)
            try:
                os.ftruncate(fd, 0)
            except OSError:  # pragma: no cover
                pass
            os.close(fd)  # closing the file releases the lock

    def __del__(self) -> None:
        if self._fd is not None:
            try:
                _HELD_TOKENS.discard(self.identity.token)
                os.close(self._fd)
            except OSError:  # pragma: no cover
                pass
