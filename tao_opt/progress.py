"""An optional progress bar (tqdm, the ``progress`` extra) for long runs.

``progress_bar(total=None, enabled=None)`` returns a small object with
``update(n_evaluations, best=None)``, ``track(run)``, ``tracker(run)`` (a
per-result callback, e.g. for ``tao_opt.adapters.run(..., progress=...)``) and
``close()`` (also a context manager). It is a no-op unless shown:

* ``enabled=None`` (default): shown when tqdm is installed and standard error
  is a terminal (``sys.stderr.isatty()``); otherwise silently off, so logs and
  CI output carry no bar.
* ``enabled=True``: shown (also when not a terminal); ImportError naming the
  extra when tqdm is missing.
* ``enabled=False``: off.

The bar writes to standard error; it counts evaluations (of ``total`` when a
budget is known) and shows the best value so far. See the user guide, "The
optimizer: progress and logging" (docs/guide/optimizer.md).
"""

from __future__ import annotations

import logging
import math
import numbers
import sys
import time
from types import TracebackType
from typing import Any, Callable

from tao_opt.validation import check_int

__all__ = ["ProgressBar", "progress_bar", "tqdm_available"]

logger = logging.getLogger("tao_opt.progress")

_EXTRA_HINT = 'the progress bar needs tqdm: pip install "tao-opt[progress]"'


def tqdm_available() -> bool:
    """Whether tqdm can be imported."""
    try:
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def _import_tqdm() -> Any:
    try:
        from tqdm.auto import tqdm
    except ImportError as exc:
        raise ImportError(_EXTRA_HINT) from exc
    return tqdm


def _is_terminal(stream: Any) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (ValueError, OSError):  # a closed stream
        return False


class ProgressBar:
    """A progress bar over evaluations; does nothing when it is not shown.

    Use :func:`progress_bar` to make one. Attributes: ``shown`` (bool),
    ``n`` (the last evaluation count given), ``best`` (the last best value given).
    """

    def __init__(self, total: int | None, shown: bool, *, desc: str, unit: str, stream: Any) -> None:
        self.total = total
        self.shown = shown
        self.n = 0
        self.best: float | None = None
        self._bar: Any = None
        self._final: Any = None
        if shown:
            tqdm = _import_tqdm()
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True, leave=True)

    def update(self, n_evaluations: int, best: float | None = None) -> None:
        """Move the bar to ``n_evaluations`` done (an absolute count) and show ``best``.

        Raises:
            ValueError: ``n_evaluations`` is not an integer >= 0.
        """
        check_int("n_evaluations", n_evaluations, minimum=0)
        n = int(n_evaluations)
        if isinstance(best, numbers.Real) and not isinstance(best, bool) and math.isfinite(best):
            self.best = float(best)
        if self._bar is not None:
            if n != self.n:
                self._bar.update(n - self.n)  # tqdm counts increments
            if self.best is not None:
                self._bar.set_postfix_str(f"best {self.best:.6g}", refresh=False)
        self.n = n

    def track(self, run: Any) -> None:
        """``update`` from anything with ``n_evaluations`` and ``best_values`` or ``best``
        (a :class:`~tao_opt.TAOptimizer`, a stopper, a stage)."""
        best = None
        point = getattr(run, "best", None)
        if point is not None and getattr(point, "value", None) is not None:
            best = point.value
        elif getattr(run, "best_values", None):
            best = run.best_values[-1]
        self.update(int(run.n_evaluations), best)

    def tracker(self, run: Any, *, best_interval: float = 0.5) -> Callable[..., None]:
        """A callback that moves the bar after each result of ``run`` (its arguments are ignored).

        Pass it where a per-result hook is taken, e.g.
        ``tao_opt.adapters.run(opt, f, progress=bar.tracker(opt))``. The count is read
        at every call; the best value (``run.best``, which cleans the archive) at most
        once per ``best_interval`` seconds and at :meth:`close`, so that a long run
        does not pay for it per evaluation. When the bar is not shown the callback
        only records the count.

        Raises:
            ValueError: ``best_interval`` is negative or not a number.
        """
        if not isinstance(best_interval, numbers.Real) or not best_interval >= 0:
            raise ValueError(f"best_interval must be a number of seconds >= 0, got {best_interval!r}")
        last = [-math.inf]

        def callback(*_: Any, **__: Any) -> None:
            now = time.monotonic()
            if self.shown and now - last[0] >= best_interval:
                last[0] = now
                self.track(run)
            else:
                self.update(int(run.n_evaluations))

        self._final = run
        return callback

    def close(self) -> None:
        """Close the bar (idempotent); a tracked run's final count and best value are shown first."""
        if self._bar is not None and self._final is not None:
            self.track(self._final)
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ProgressBar(total={self.total}, shown={self.shown}, n={self.n}, best={self.best})"


def progress_bar(
    total: int | None = None,
    enabled: bool | None = None,
    *,
    desc: str = "tao-opt",
    unit: str = "eval",
    stream: Any = None,
) -> ProgressBar:
    """A progress bar over evaluations (see the module docstring for when it is shown).

    Args:
        total: the evaluation budget, when known (the bar then shows a fraction).
        enabled: None (auto: tqdm installed and a terminal), True (always; tqdm
            required) or False (never).
        desc: the label in front of the bar.
        unit: the unit of the count.
        stream: where the bar writes (default ``sys.stderr``).

    Returns:
        A :class:`ProgressBar` (a no-op when not shown).

    Raises:
        ImportError: ``enabled=True`` and tqdm is missing (the message names the extra).
        ValueError: ``total`` is not an integer >= 1 or None, ``enabled`` not a bool or None.
    """
    check_int("total", total, minimum=1, allow_none=True)
    if enabled is not None and not isinstance(enabled, bool):
        raise ValueError(f"enabled must be True, False or None, got {enabled!r}")
    stream = sys.stderr if stream is None else stream
    if enabled is None:
        shown = _is_terminal(stream) and tqdm_available()
    else:
        shown = enabled
        if shown and not tqdm_available():
            raise ImportError(_EXTRA_HINT)
    logger.debug("progress bar %s", "shown" if shown else "off")
    return ProgressBar(total, shown, desc=desc, unit=unit, stream=stream)
