"""Markdown reports written by the benchmark scripts (``--markdown PATH``).

Every report starts with the same header: the exact command line, the git commit
(with a ``dirty`` flag when the work tree has uncommitted changes), the UTC date
and the machine (platform, CPU count, Python, numpy and tao_opt versions), so
that a figure in ``docs/benchmarks/`` can always be traced to the code and the
machine that produced it. Reports are never edited by hand: rerun the script.

    from report import Table, write_markdown, Tee
    with Tee() as out:                      # everything printed is also kept
        print("| a | b |")
    write_markdown("docs/benchmarks/x.md", "Title", [("Results", out.text)], sys.argv)
"""

from __future__ import annotations

import datetime as _dt
import io
import os
import platform
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence, Union

__all__ = [
    "Table",
    "Tee",
    "markdown_report",
    "printed_to_markdown",
    "machine_info",
    "git_info",
    "header",
    "write_markdown",
]


@dataclass
class Table:
    """A Markdown table: ``columns`` (header cells) and ``rows`` (lists of cells, any type)."""

    columns: Sequence[str]
    rows: list[Sequence[object]] = field(default_factory=list)

    def to_markdown(self) -> str:
        def cell(value: object) -> str:
            return str(value).replace("|", "\\|").replace("\n", " ")

        lines = [
            "| " + " | ".join(cell(c) for c in self.columns) + " |",
            "| " + " | ".join("---" for _ in self.columns) + " |",
        ]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines)


Section = tuple[str, Union[str, Table, Sequence[Union[str, Table]]]]


class Tee(io.TextIOBase):
    """Context manager: while active, ``sys.stdout`` is copied into ``.text``."""

    def __init__(self) -> None:
        self._buffer = io.StringIO()
        self._stdout = sys.stdout

    def write(self, s: str) -> int:
        self._stdout.write(s)
        return self._buffer.write(s)

    def flush(self) -> None:
        self._stdout.flush()

    @property
    def text(self) -> str:
        """What was printed, as it was printed."""
        return self._buffer.getvalue()

    @property
    def markdown(self) -> str:
        """What was printed, with blank lines around tables so that Markdown renders them."""
        return printed_to_markdown(self.text)

    def __enter__(self) -> "Tee":
        self._stdout = sys.stdout
        sys.stdout = self
        return self

    def __exit__(self, *exc: object) -> None:
        sys.stdout = self._stdout


def printed_to_markdown(text: str) -> str:
    """Separate table blocks (lines starting with ``|``) from the other lines by blank lines."""
    out: list[str] = []
    previous_table = None
    for line in text.splitlines():
        if not line.strip():
            continue
        is_table = line.lstrip().startswith("|")
        if out and not (is_table and previous_table):
            out.append("")
        out.append(line.strip() if is_table else line.rstrip())
        previous_table = is_table
    return "\n".join(out)


def git_info(root: Path | None = None) -> str:
    """``<commit>`` or ``<commit> (dirty)``; ``unknown`` outside a git work tree."""
    cwd = root or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git work tree)"
    return f"{commit} (dirty)" if dirty else commit


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; else ``platform.processor()``): the linear algebra's kernels,
    and so the last bits of a run's fits, depend on it (design record 0040)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, str]:
    """Platform, CPU count and the versions that matter for timings."""
    try:
        import numpy

        numpy_version = numpy.__version__
    except ImportError:  # pragma: no cover
        numpy_version = "not installed"
    try:
        import tao_opt

        tao_version = tao_opt.__version__
    except ImportError:  # pragma: no cover
        tao_version = "not installed"
    try:
        load = "{:.2f} / {:.2f} / {:.2f} (1 / 5 / 15 min, when the report was written)".format(*os.getloadavg())
    except (AttributeError, OSError):  # pragma: no cover - not on every platform
        load = "unknown"
    return {
        "platform": platform.platform(),
        "CPU": cpu_model(),
        "load average": load,
        "CPU count": str(os.cpu_count()),
        "Python": platform.python_version(),
        "numpy": numpy_version,
        "tao_opt": tao_version,
    }


def header(title: str, argv: Sequence[str], commit: str | None = None) -> str:
    """The report's title and provenance block (``commit``: as read when the run started)."""
    command = "python " + " ".join(shlex.quote(a) for a in argv)
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# {title}",
        "",
        "Written by the script; do not edit by hand (rerun it).",
        "",
        f"- command: `{command}`",
        f"- commit: `{commit or git_info()}`",
        f"- date: {date}",
    ]
    lines += [f"- {k}: {v}" for k, v in machine_info().items()]
    return "\n".join(lines)


def _render(part: Union[str, Table]) -> str:
    return part.to_markdown() if isinstance(part, Table) else str(part).rstrip()


def write_markdown(
    path: str | os.PathLike[str],
    title: str,
    sections: Sequence[Section],
    argv: Sequence[str],
    *,
    commit: str | None = None,
) -> Path:
    """Write a report: the header, then one ``## heading`` per section.

    ``sections`` is a list of ``(heading, content)``; content is Markdown text, a
    :class:`Table`, or a list of both. ``argv`` is the command line (``sys.argv``);
    ``commit`` the git state read when the run started (default: read now). The
    folder is created if needed; the file is replaced. Returns the path.
    """
    out = [header(title, argv, commit)]
    for heading, content in sections:
        parts = [content] if isinstance(content, (str, Table)) else list(content)
        out.append(f"## {heading}")
        out.extend(_render(p) for p in parts)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text("\n\n".join(out) + "\n", encoding="utf-8")
    return target


class markdown_report:
    """Context manager for a script's ``main``: tee stdout, then write it as a report.

    ``with markdown_report(args.markdown, "Title", sys.argv): ...`` prints as usual;
    when ``path`` is given (``--markdown PATH``) what was printed becomes the
    report's "Results" section under the standard header. Nothing is written when
    the body raises.
    """

    def __init__(self, path: str | os.PathLike[str] | None, title: str, argv: Sequence[str]) -> None:
        self.path, self.title, self.argv = path, title, list(argv)
        self.tee = Tee()

    def __enter__(self) -> Tee:
        self.commit = git_info()  # the code that runs is the code of the start
        return self.tee.__enter__()

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.tee.__exit__(exc_type, *rest)
        if self.path and exc_type is None:
            write_markdown(self.path, self.title, [("Results", self.tee.markdown)], self.argv, commit=self.commit)
            print(f"report written to {self.path}")
