"""The ``tao-opt`` command line: the topological report of a table or a run, and CSV export.

::

    tao-opt analyze DATA.csv [--objective COLUMN] [--params COL ...] [--minimize]
                    [--bounds LO HI ...] [--profile default|paper] [--json OUT] [--plots DIR]
    tao-opt report RUN.sqlite [--minimize | --maximize] [--profile ...] [--json OUT] [--plots DIR]
    tao-opt export RUN.sqlite OUT.csv

``analyze`` reads tao-opt's own CSV export without options (the objective is its
``value`` column). The report and the recommendation go to standard output;
errors are one line on standard error. Exit status: 0 success, 1 bad data (a
missing or unreadable file, a cell that is not a number, too few points, not a
tao-opt archive), 2 a bad command line (an unknown option or column, bounds that
do not match the parameters). See the user guide, "Command line".
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import inspect
import json
import logging
import math
import os
import re
import sqlite3
import sys
import tempfile
from decimal import Decimal
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TextIO

from tao_opt.validation import check_noise_level, check_output_file

__all__ = ["main", "build_parser", "CLIError"]

logger = logging.getLogger("tao_opt.cli")

EXIT_OK, EXIT_DATA, EXIT_USAGE = 0, 1, 2
#: The analysis profiles of ``--profile`` (passed to ``analyze(profile=...)`` when it accepts one).
PROFILES = ("default", "paper")
#: Columns that mark a CSV written by ``Archive.to_csv`` / ``tao-opt export`` (its objective is ``value``).
_EXPORT_COLUMNS = ("id", "generation", "status", "source", "value")
#: Bookkeeping columns of a CSV written by ``Archive.to_csv`` (never parameters).
_BOOKKEEPING = ("id", "generation", "status", "source", "reason", "ask_time", "tell_time", "created_time")
_HISTORY_COLUMNS = (
    ("generation", "gen", "d"),
    ("n_evaluations", "evals", "d"),
    ("n_points", "points", "d"),
    ("best_value", "best", "g"),
    ("noise_level", "N_L", "g"),
    ("eps", "eps", "g"),
    ("persistent_exact", "exact", "d"),
    ("persistent_erm", "erm", "d"),
    ("best_location", "best at", "s"),
    ("depth", "depth", "d"),
    ("recommendation", "recommendation", "s"),
)


class CLIError(Exception):
    """An error for the user: one line on standard error and the exit status ``code``."""

    def __init__(self, message: str, code: int = EXIT_DATA) -> None:
        super().__init__(message)
        self.code = code


# ---------------------------------------------------------------------- output


def _print(lines: Sequence[str], stream: TextIO | None = None) -> None:
    """Write the command's output (the CLI's own channel; the library never prints)."""
    stream = sys.stdout if stream is None else stream
    stream.write("".join(line + "\n" for line in lines))
    stream.flush()


def _err(text: str) -> None:
    sys.stderr.write(f"tao-opt: {text}\n")


class _StderrFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        level = "" if record.levelno == logging.INFO else f"{record.levelname.lower()}: "
        return f"tao-opt: {level}{record.getMessage()}"


@contextlib.contextmanager
def _logging(verbose: bool) -> Iterator[None]:
    """Route the ``tao_opt`` logger to stderr for the command (INFO with --verbose, else WARNING)."""
    root = logging.getLogger("tao_opt")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_StderrFormatter())
    old_level, old_propagate = root.level, root.propagate
    root.addHandler(handler)
    root.setLevel(logging.INFO if verbose else logging.WARNING)
    root.propagate = False
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(old_level)
        root.propagate = old_propagate


# ---------------------------------------------------------------------- parser


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 (0: noise-free), got {text!r}")
    return value


def _levels(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    from tao_opt.analysis import MAX_LEVELS  # deferred like the module's other imports: --help stays fast

    if not 0 <= value <= MAX_LEVELS:
        raise argparse.ArgumentTypeError(f"must be in [0, {MAX_LEVELS}], got {text!r}")
    return value


def _common(parser: argparse.ArgumentParser) -> None:
    out = parser.add_argument_group("output")
    out.add_argument("--json", metavar="OUT", type=Path, help="write the report (and history) as JSON to OUT")
    out.add_argument(
        "--plots",
        metavar="DIR",
        type=Path,
        help='write the PNG plots into DIR (created when missing; needs "tao-opt[plot]")',
    )
    out.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=argparse.SUPPRESS,
        help="log progress of the analysis (INFO) to stderr",
    )
    out.add_argument(
        "--progress",
        dest="progress",
        action="store_true",
        default=None,
        help="show a progress bar on stderr (default: when stderr is a terminal and tqdm is installed)",
    )
    out.add_argument("--no-progress", dest="progress", action="store_false", help="never show a progress bar")
    ana = parser.add_argument_group("analysis")
    ana.add_argument(
        "--levels",
        type=_levels,
        default=50,
        metavar="K",
        help="eps levels of the persistence curve, 0 skips it (default 50)",
    )
    ana.add_argument(
        "--noise-multiple",
        type=_positive_float,
        default=2.0,
        metavar="C",
        help="c in eps = c N_L for the persistence verdict (default 2)",
    )
    ana.add_argument(
        "--noise-level",
        type=_nonnegative_float,
        default=None,
        metavar="N_L",
        help="a known noise level (objective units; 0: noise-free) instead of the data's estimate",
    )
    ana.add_argument("--seed", type=int, default=0, help="seed of the analysis' randomised searches (default 0)")
    ana.add_argument(
        "--profile",
        choices=PROFILES,
        default=None,
        help="analysis settings: the library's defaults, or the paper's (default: default; for report, the run's own)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``tao-opt`` argument parser (subcommands ``analyze``, ``report`` and ``export``)."""
    from tao_opt import __version__

    parser = argparse.ArgumentParser(
        prog="tao-opt",
        description="Topologically Assisted Optimization: the topological report of evaluated data "
        "(maxima, noise level, anti-noise persistence, where the optimum lies) and what to run next.",
        epilog="Exit status: 0 success, 1 bad data, 2 bad command line.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", default=False, help="log INFO messages to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    a = sub.add_parser(
        "analyze",
        help="the topological report of a CSV table of evaluations",
        description="The full topological report of any table of evaluations (one row per evaluation, a "
        "header line, comma-separated). Rows with an empty objective count as failed.",
        epilog="Without --bounds, coordinates are normalised by the data range and the box is unknown "
        "(no expand-bounds advice). Example: tao-opt analyze doe.csv --objective thrust --params "
        "twist chord --bounds -10 10 --bounds 0.05 0.2 --plots figures",
    )
    a.add_argument("data", metavar="DATA.csv", type=Path, help="the table of evaluations")
    a.add_argument(
        "--objective",
        metavar="COLUMN",
        help="name of the objective column (default for tao-opt's own CSV export: value)",
    )
    a.add_argument(
        "--params",
        nargs="+",
        metavar="COL",
        help="parameter columns (default: every numeric column other than the objective and "
        "bookkeeping columns such as id, generation, status)",
    )
    a.add_argument("--minimize", action="store_true", help="smaller objective values are better (default: larger)")
    a.add_argument(
        "--bounds",
        nargs=2,
        action="append",
        type=float,
        metavar=("LO", "HI"),
        help="the search box of one parameter, once per parameter in the order of --params",
    )
    _common(a)

    r = sub.add_parser(
        "report",
        help="the topological report and history of a run's SQLite archive",
        description="The report of a run's archive (TAOptimizer, maximize/minimize, TopologyStopper) and its "
        "per-generation diagnostics. The archive is read from a copy: the file is never written.",
    )
    r.add_argument("archive", metavar="RUN.sqlite", type=Path, help="the run's archive file")
    sense = r.add_mutually_exclusive_group()
    sense.add_argument(
        "--minimize",
        dest="maximize",
        action="store_false",
        default=None,
        help="analyse as minimised (default: the sense stored in the archive)",
    )
    sense.add_argument("--maximize", dest="maximize", action="store_true", help="analyse as maximised")
    _common(r)

    e = sub.add_parser(
        "export",
        help="write every record of a run's SQLite archive to a CSV file",
        description="Every record of a run's archive (evaluated, failed and pending) as one CSV row with its id, "
        "generation, status, source, parameters, value, failure reason and times, numbers in full "
        "precision. The file reads back with Archive.from_csv and 'tao-opt analyze' without options. "
        "The archive is read from a copy: it is never written.",
        epilog="Example: tao-opt export rotor.sqlite rotor.csv && tao-opt analyze rotor.csv",
    )
    e.add_argument("archive", metavar="RUN.sqlite", type=Path, help="the run's archive file")
    e.add_argument("out", metavar="OUT.csv", type=Path, help="the CSV file to write (replaced if it exists)")
    e.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="log INFO messages to stderr"
    )
    e.add_argument("--progress", dest="progress", action="store_true", default=None, help=argparse.SUPPRESS)
    e.add_argument("--no-progress", dest="progress", action="store_false", help=argparse.SUPPRESS)
    return parser


def _default_objective(path: Path) -> str:
    """``value`` for a CSV that tao-opt wrote (its header holds the export's columns); else a usage error."""
    _check_file(path, "data file")
    header, _ = _header(path)
    if all(name in header for name in _EXPORT_COLUMNS):
        logger.info("%s is a tao-opt CSV export: objective 'value'", path)
        return "value"
    raise CLIError(
        f"--objective is required: {str(path)!r} is not a tao-opt CSV export (its header lacks "
        f"{', '.join(c for c in _EXPORT_COLUMNS if c not in header)}); the columns are: "
        f"{', '.join(header)}",
        EXIT_USAGE,
    )


def _profile_options(profile: str) -> dict[str, Any]:
    """``{"profile": profile}`` when ``analyze`` accepts a profile; the default profile needs none."""
    from tao_opt.analysis import analyze

    if "profile" in inspect.signature(analyze).parameters:
        return {"profile": profile}
    if profile != "default":
        raise CLIError(f"--profile {profile}: this version of tao_opt.analyze has no profile option", EXIT_USAGE)
    return {}


# ---------------------------------------------------------------------- loading


def _check_file(path: Path, what: str) -> None:
    if not path.exists():
        raise CLIError(f"{what} {str(path)!r} not found")
    if not path.is_file():
        raise CLIError(f"{what} {str(path)!r} is not a file")


def _header(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as exc:
        raise CLIError(f"{str(path)!r} is not a UTF-8 text table ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise CLIError(f"{str(path)!r}: not a readable CSV table ({exc})") from None
    except OSError as exc:
        raise CLIError(f"cannot read {str(path)!r}: {exc.strerror}") from None
    if not rows:
        raise CLIError(f"{str(path)!r} is empty (no header line)")
    return [name.strip() for name in rows[0]], [row for row in rows[1:] if any(c.strip() for c in row)]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parameter_columns(path: Path, objective: str, params: Sequence[str] | None) -> list[str]:
    """Check the named columns exist (usage error otherwise) and choose the parameters."""
    header, rows = _header(path)
    available = ", ".join(header)
    if objective not in header:
        raise CLIError(
            f"{str(path)!r} has no column {objective!r} (--objective); the columns are: {available}", EXIT_USAGE
        )
    if params:
        unknown = [p for p in params if p not in header]
        if unknown:
            raise CLIError(
                f"{str(path)!r} has no column {', '.join(map(repr, unknown))} (--params); the columns are: {available}",
                EXIT_USAGE,
            )
        if objective in params:
            raise CLIError(f"--params must not include the objective column {objective!r}", EXIT_USAGE)
        return list(params)
    from tao_opt.archive.csvio import parameter_columns

    try:  # the archive's rules: a column of numbers with a non-number cell is refused, not dropped
        names = parameter_columns(path, objective=objective)
    except ValueError as exc:
        if "no parameter column" not in str(exc):
            raise CLIError(str(exc)) from None
        names = []
    if not names:
        raise CLIError(
            f"{str(path)!r}: no numeric parameter column besides {objective!r}; the columns are: {available}",
            EXIT_USAGE,
        )
    logger.info("parameters: %s", ", ".join(names))
    return names


def _space(bounds: Sequence[Sequence[float]] | None, names: Sequence[str]) -> Any:
    if bounds is None:
        return None
    from tao_opt.space import SearchSpace

    if len(bounds) != len(names):
        raise CLIError(
            f"--bounds given {len(bounds)} times for {len(names)} parameters ({', '.join(names)}); "
            "give one LO HI pair per parameter, in the order of --params",
            EXIT_USAGE,
        )
    try:
        return SearchSpace.from_bounds([tuple(b) for b in bounds], names=list(names))
    except ValueError as exc:
        raise CLIError(f"--bounds: {exc}", EXIT_USAGE) from None


def _load_csv(args: argparse.Namespace) -> tuple[Any, list[str], Any]:
    from tao_opt.archive import Archive

    _check_file(args.data, "data file")
    names = _parameter_columns(args.data, args.objective, args.params)
    space = _space(args.bounds, names)
    try:
        archive = Archive.from_csv(args.data, objective=args.objective, params=names, space=space)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(str(exc)) from None
    return archive, names, space


@contextlib.contextmanager
def _archive_copy(path: Path) -> Iterator[Any]:
    """Open a run's archive from a private copy, so the user's file is never written.

    The archive classes open files in WAL mode, which writes; here a read-only
    connection copies the file. A file with no ``-wal`` beside it (a run that was
    closed) is read as immutable, so that not even SQLite's ``-shm``/``-wal``
    companions are created; with a ``-wal`` (a live or killed run) the ordinary
    read-only mode reads its committed transactions too.
    """
    from tao_opt.archive import Archive

    _check_file(path, "archive")
    real = path.resolve()  # through a symbolic link, the -wal is the one beside the real file
    wal = real.with_name(real.name + "-wal")
    if real.stat().st_size == 0 and not wal.exists():
        raise CLIError(f"{str(path)!r} is an empty file, not a tao-opt archive")
    with tempfile.TemporaryDirectory(prefix="tao-opt-report-") as tmp:
        copy = Path(tmp) / "archive.sqlite"
        try:
            mode = "mode=ro" if wal.exists() else "mode=ro&immutable=1"
            source = sqlite3.connect(f"{real.as_uri()}?{mode}", uri=True)
            try:
                target = sqlite3.connect(copy)
                with target:
                    source.backup(target)
                target.close()
            finally:
                source.close()
            archive = Archive(copy)
        except sqlite3.DatabaseError as exc:
            raise CLIError(f"{str(path)!r} is not a SQLite archive ({exc})") from None
        except ValueError as exc:
            raise CLIError(f"{str(path)!r}: {exc}") from None
        try:
            yield archive
        finally:
            archive.close()


def _stored_setting(archive: Any, key: str, valid: Callable[[Any], bool] = lambda v: v is not None) -> Any:
    """A setting a run stored (the optimizer's, else a stopper's) that ``valid`` accepts, or None."""
    for meta in ("ga_settings", "stopper_settings"):
        settings = archive.get_meta(meta)
        if isinstance(settings, dict) and valid(settings.get(key)):
            return settings[key]
    return None


def _stored_sense(archive: Any) -> bool | None:
    sense: bool | None = _stored_setting(archive, "maximize", lambda v: isinstance(v, bool))
    return sense


def _stored_noise_level(archive: Any) -> float | None:
    """The noise level the run decided with (given as ``noise_level=`` or to its monitor), when the archive
    records a valid one."""
    try:
        return check_noise_level(_stored_setting(archive, "noise_level"))
    except ValueError:  # a damaged or hand-edited setting: the data's own estimate instead
        return None


def _stored_profile(archive: Any) -> str:
    """The analysis profile the run used (``TAOptimizer(profile=...)``), ``"default"`` when none valid is stored."""
    profile = _stored_setting(archive, "profile")
    return profile if profile in PROFILES else "default"


# ---------------------------------------------------------------------- analysis and output


def _analyze(archive: Any, space: Any, maximize: bool, args: argparse.Namespace, source: str) -> tuple[Any, Any]:
    from tao_opt.analysis import analyze
    from tao_opt.decisions import recommend

    X, y = archive.evaluated_arrays()
    dim = X.shape[1] if X.ndim == 2 else 0
    if space is not None:
        try:
            space.check_points(X, argument="the evaluated points", inside=True)
        except ValueError as exc:  # rows count the evaluated points from 0, in file order
            raise CLIError(f"{source}: the bounds do not contain the data: {exc}", EXIT_USAGE) from None
    if y.size < dim + 2:
        raise CLIError(
            f"{source}: {y.size} evaluated points; the analysis needs at least N + 2 = {dim + 2} "
            f"in {dim} dimensions ({archive.n_failed} failed rows are not counted)"
        )
    try:
        report = analyze(
            X,
            y,
            maximize=maximize,
            bounds=space,
            levels=args.levels,
            noise_multiples=(args.noise_multiple,),
            noise_level=args.noise_level,
            seed=args.seed,
            **_profile_options(getattr(args, "profile", None) or "default"),
        )
        advice = recommend(report, noise_multiple=args.noise_multiple, noise_level=args.noise_level)
    except ValueError as exc:
        raise CLIError(f"{source}: {exc}") from None
    return report, advice


def _fmt_cell(value: Any, kind: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if kind == "g" and isinstance(value, (int, float)):
        return f"{value:.5g}"
    if kind == "d" and isinstance(value, (int, float)):
        return str(int(value))
    return str(value)


def history_table(history: Sequence[dict[str, Any]]) -> str:
    """The per-generation rows as a fixed-width text table (one line per generation)."""
    cells = [[label for _, label, _ in _HISTORY_COLUMNS]]
    cells += [[_fmt_cell(row.get(key), kind) for key, _, kind in _HISTORY_COLUMNS] for row in history]
    widths = [max(len(r[i]) for r in cells) for i in range(len(_HISTORY_COLUMNS))]
    kinds = [kind for _, _, kind in _HISTORY_COLUMNS]
    return "\n".join(
        "  ".join(c.ljust(w) if k == "s" else c.rjust(w) for c, w, k in zip(r, widths, kinds)).rstrip() for r in cells
    )


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one existing file (through links, ``..`` or another spelling)."""
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _archive_or_companion(out: Path, archive: Path) -> bool:
    """Whether ``out`` is the archive file or one of its companions (``-wal``, ``-shm``, ``-journal``,
    ``.lock``), through symbolic or hard links too: writing it would destroy committed records."""
    from tao_opt.archive import is_archive_file

    return is_archive_file(out, archive)


def _write_json(path: Path, document: dict[str, Any]) -> None:
    from tao_opt.report import jsonable

    if not path.parent.is_dir():
        raise CLIError(f"--json: the folder {str(path.parent)!r} does not exist")
    try:
        path = check_output_file(path, "--json")
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    text = json.dumps(jsonable(document), indent=2, allow_nan=False)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise CLIError(f"--json: cannot write {str(path)!r}: {exc.strerror}") from None


def _write_plots(
    folder: Path, report: Any, archive: Any, history: Sequence[dict[str, Any]] | None, objective: str | None
) -> list[Path]:
    try:
        from tao_opt.plots import save_all

        return save_all(report, history or None, archive, folder=folder, objective=objective)
    except ImportError as exc:
        raise CLIError(f"--plots: {exc}") from None
    except OSError as exc:
        raise CLIError(f"--plots: cannot write into {str(folder)!r}: {exc.strerror or exc}") from None


def _document(
    command: str, source: dict[str, Any], report: Any, advice: Any, history: Sequence[dict[str, Any]] | None
) -> dict[str, Any]:
    from tao_opt import __version__

    doc: dict[str, Any] = {
        "tao_opt_version": __version__,
        "command": command,
        "source": source,
        "report": report.to_dict(),
        "recommendation": advice.to_dict(),
    }
    if history is not None:
        doc["history"] = list(history)
    return doc


def _finish(
    args: argparse.Namespace,
    command: str,
    source: dict[str, Any],
    report: Any,
    advice: Any,
    archive: Any,
    history: Sequence[dict[str, Any]] | None,
    objective: str | None,
    bar: Any,
    out: list[str],
) -> None:
    out += [report.summary(), "", f"Recommendation: {advice.text}"]
    if history is not None:
        out += ["", f"History ({len(history)} generations):" if history else "History: no generation recorded."]
        if history:
            out.append(history_table(history))
    if args.json is not None:
        read = source.get("path")
        if read is not None and _same_file(args.json, Path(read)):
            raise CLIError(f"--json {str(args.json)!r} is the file being read; give another file name", EXIT_USAGE)
        if read is not None and command == "report" and _archive_or_companion(args.json, Path(read)):
            raise CLIError(
                f"--json {str(args.json)!r} is a companion file of the archive being read (its -wal, -shm, "
                "-journal or .lock); give another file name",
                EXIT_USAGE,
            )
        _write_json(args.json, _document(command, source, report, advice, history))
        out += ["", f"JSON written to {args.json}"]
    bar.update(3)
    if args.plots is not None:
        paths = _write_plots(args.plots, report, archive, history, objective)
        out.append(f"Plots written to {args.plots}: {', '.join(p.name for p in paths) or 'none applied'}")
    bar.update(4)


def _cmd_analyze(args: argparse.Namespace, bar: Any, out: list[str]) -> int:
    if args.objective is None:
        args.objective = _default_objective(args.data)
    archive, names, space = _load_csv(args)
    bar.update(1)
    maximize = not args.minimize
    out += [
        f"{args.data}: objective {args.objective!r} ({'maximised' if maximize else 'minimised'}), parameters "
        f"{', '.join(names)}; {len(archive)} rows, {archive.n_evaluated} evaluated, {archive.n_failed} failed"
        f"{'' if space is not None else '; no bounds: coordinates normalised by the data range'}.",
        "",
    ]
    report, advice = _analyze(archive, space, maximize, args, str(args.data))
    bar.update(2)
    source = {
        "path": str(args.data),
        "objective": args.objective,
        "params": names,
        "maximize": maximize,
        "bounds": None if space is None else space.to_dict(),
        "rows": len(archive),
        "evaluated": archive.n_evaluated,
        "failed": archive.n_failed,
    }
    _finish(args, "analyze", source, report, advice, archive, None, args.objective, bar, out)
    return EXIT_OK


def _cmd_report(args: argparse.Namespace, bar: Any, out: list[str]) -> int:
    with _archive_copy(args.archive) as archive:
        bar.update(1)
        maximize = args.maximize
        if maximize is None:
            maximize = _stored_sense(archive)
        if maximize is None:
            maximize = True
            _err(
                "warning: the archive does not record whether it was maximised; analysing as maximised "
                "(give --minimize otherwise)"
            )
        history = archive.history()
        space = archive.space
        told = _stored_noise_level(archive) if args.noise_level is None else None
        if told is not None:  # the run's decisions used this level: so does its report
            args.noise_level = told
        if args.profile is None:  # likewise its analysis profile
            args.profile = _stored_profile(archive)
        out += [
            f"{args.archive}: {len(archive)} records, {archive.n_evaluated} evaluated, {archive.n_failed} failed, "
            f"{archive.n_pending} pending; {len(history)} generations; {'maximised' if maximize else 'minimised'}"
            f"{'' if space is not None else '; no bounds stored: coordinates normalised by the data range'}"
            f"{'' if told is None else f'; the run decided with noise_level={told:g} (--noise-level overrides it)'}"
            f"{'' if args.profile == 'default' else f'; profile {args.profile!r}'}.",
            "",
        ]
        report, advice = _analyze(archive, space, maximize, args, str(args.archive))
        bar.update(2)
        source = {
            "path": str(args.archive),
            "maximize": maximize,
            "bounds": None if space is None else space.to_dict(),
            "records": len(archive),
            "evaluated": archive.n_evaluated,
            "failed": archive.n_failed,
            "pending": archive.n_pending,
        }
        _finish(args, "report", source, report, advice, archive, history, None, bar, out)
    return EXIT_OK


def _cmd_export(args: argparse.Namespace, bar: Any, out: list[str]) -> int:
    if not args.out.parent.is_dir():
        raise CLIError(f"OUT.csv: the folder {str(args.out.parent)!r} does not exist")
    if _same_file(args.out, args.archive):
        raise CLIError("OUT.csv must not be the archive itself", EXIT_USAGE)
    if _archive_or_companion(args.out, args.archive):
        raise CLIError(
            f"OUT.csv {str(args.out)!r} is the archive or one of its companion files (-wal, -shm, -journal, "
            ".lock); give another file name",
            EXIT_USAGE,
        )
    with _archive_copy(args.archive) as archive:
        bar.update(2)
        try:
            archive.to_csv(args.out)
        except OSError as exc:
            raise CLIError(f"cannot write {str(args.out)!r}: {exc.strerror or exc}") from None
        except ValueError as exc:  # a folder or no file name, a parameter name that clashes
            raise CLIError(f"OUT.csv: {exc}", EXIT_USAGE) from None
        out.append(
            f"{args.archive}: {len(archive)} records ({archive.n_evaluated} evaluated, {archive.n_failed} "
            f"failed, {archive.n_pending} pending) written to {args.out}"
        )
    bar.update(2)
    return EXIT_OK


#: A negative number in scientific notation ("-1e-3"), which argparse would take for an option.
_NEGATIVE_EXPONENT = re.compile(r"-(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][+-]?[0-9]+")


def _negative_numbers(argv: list[str]) -> list[str]:
    """``argv`` with each negative number in scientific notation written positionally ("-0.001"),
    the form argparse reads as a value (``--bounds -1e-3 1``); the value is the same float."""
    return [format(Decimal(arg), "f") if _NEGATIVE_EXPONENT.fullmatch(arg) else arg for arg in argv]


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tao-opt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Never raises for a user error: the message goes to stderr as one line and the
    status is 1 (bad data) or 2 (bad command line); ``--help`` returns 0.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(_negative_numbers(sys.argv[1:] if argv is None else list(argv)))
    except SystemExit as exc:  # --help, --version, or a usage error (argparse printed it)
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    from tao_opt.progress import progress_bar

    command = {"analyze": _cmd_analyze, "report": _cmd_report, "export": _cmd_export}[args.command]
    out: list[str] = []  # printed once the progress bar is closed, so that the two never mix
    try:
        with (
            _logging(args.verbose),
            progress_bar(total=4, enabled=args.progress, desc=f"tao-opt {args.command}", unit="step") as bar,
        ):
            code = command(args, bar, out)
        _print(out)
        return code
    except CLIError as exc:
        _err(f"error: {exc}")
        return exc.code
    except ImportError as exc:  # --progress without tqdm
        _err(f"error: {exc}")
        return EXIT_USAGE
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
