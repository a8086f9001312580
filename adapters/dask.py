"""Dask distributed as the evaluation engine for more than one machine (the ``dask`` extra).

:class:`DaskExecutor` wraps a ``dask.distributed.Client`` as a
``concurrent.futures.Executor`` through ``Client.get_executor`` (whose futures are
real ``concurrent.futures.Future`` objects, so :func:`~tao_opt.adapters.run` treats
Dask like a process pool). ``run(opt, f, executor=client)`` wraps a client itself.

Two decisions are fixed here:

* tasks are submitted with ``pure=False``: the same candidate submitted again after a
  lost worker must run again, not be served from Dask's result cache by key;
* ``retries=0``: the objective's own errors are already results (failures), so a
  Dask-level retry would only rerun a failing CFD case. Lost workers are handled by
  the runner's ``retries`` (attempts counted per candidate id). Dask itself also
  reschedules a task whose worker died, up to the scheduler's
  ``distributed.scheduler.allowed-failures`` times (default 3), before raising
  ``KilledWorker``; that happens below tao-opt and the result is still told once. Set
  it to 0 on the scheduler for tao-opt's policy alone.

``dask`` is imported only when a DaskExecutor is built.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
from typing import Any, Callable

__all__ = ["DaskExecutor", "import_distributed"]

logger = logging.getLogger("tao_opt.adapters")

_ALLOWED = frozenset({"workers", "resources", "allow_other_workers"})


def import_distributed() -> Any:
    """Import ``dask.distributed``.

    Raises:
        ImportError: dask is not installed; the message names the ``dask`` extra.
    """
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(
            "Dask support needs dask.distributed: install the 'dask' extra, pip install 'tao-opt[dask]'"
        ) from exc
    return distributed


class DaskExecutor(cf.Executor):
    """A ``concurrent.futures.Executor`` that evaluates on a Dask cluster.

    Args:
        client: a connected ``dask.distributed.Client`` (``LocalCluster``,
            ``dask_jobqueue.SLURMCluster``, ``PBSCluster``...). It is not closed by
            :meth:`shutdown`: the caller owns it.
        **submit_kwargs: passed to every ``client.submit``; only ``workers``,
            ``resources`` (e.g. ``{"licence": 1}`` to cap concurrent solver licences)
            and ``allow_other_workers``. Resources that no worker offers at construction are
            logged (a warning): the evaluations wait until such a worker joins.

    Raises:
        ImportError: dask is not installed (names the ``dask`` extra).
        TypeError: ``client`` is not a ``dask.distributed.Client``, or an unsupported
            keyword is given.
    """

    def __init__(self, client: Any, **submit_kwargs: Any) -> None:
        distributed = import_distributed()
        if not isinstance(client, distributed.Client):
            raise TypeError(f"client must be a dask.distributed.Client, got {type(client).__name__} {client!r}")
        unknown = sorted(set(submit_kwargs) - _ALLOWED)
        if unknown:
            raise TypeError(f"unsupported DaskExecutor arguments {unknown}; allowed: {sorted(_ALLOWED)}")
        self.client = client
        wanted = submit_kwargs.get("resources")
        if wanted:
            # a task whose resources no worker offers waits until one joins (an adaptive cluster may add
            # one later, so this is a warning, not an error): say so once, or the run seems to hang
            workers = client.scheduler_info().get("workers", {}).values()
            if not any(all(w.get("resources", {}).get(k, 0) >= v for k, v in wanted.items()) for w in workers):
                logger.warning(
                    "no worker of the cluster offers the resources %s now: the evaluations wait until one joins",
                    wanted,
                )
        self._inner = client.get_executor(pure=False, retries=0, **submit_kwargs)
        self.lost_worker_errors: tuple[type[BaseException], ...] = (distributed.KilledWorker,)

    @property
    def n_workers(self) -> int:
        """The number of evaluations the cluster runs at once now (sum of worker threads; at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        """Submit ``fn(*args, **kwargs)`` to the cluster; returns a ``concurrent.futures.Future``."""
        return self._inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop accepting tasks; cancel the outstanding ones when ``cancel_futures`` or not ``wait``.

        The client and its cluster stay up. A cancelled task already running on a
        worker runs to its end (Dask does not interrupt running Python code).
        """
        self._inner.shutdown(wait=wait and not cancel_futures)

    def __repr__(self) -> str:
        return f"DaskExecutor({self.client!r})"
