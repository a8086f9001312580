"""Plots of a topology report, a run's evaluations and its per-generation diagnostics.

matplotlib is an optional extra: ``pip install "tao-opt[plot]"``. Every function
draws on a new :class:`matplotlib.figure.Figure` (not pyplot: no GUI backend, no
global figure list, safe under Agg and in threads) or on the ``ax`` you give,
returns the Figure, and writes a PNG when ``path`` is given.

* :func:`plot_persistence`: the anti-noise persistence curves (ERM interior and
  one-sided, exact and exact-interior counts of maxima vs eps), the eps band
  where exactly one interior maximum remains, N_L and c N_L.
* :func:`plot_proximity_map`: the MDS map of the cleaned points coloured by
  value, global / local / one-sided maxima marked.
* :func:`plot_cliff`: the data projected on the barrier vector e^H (the paper's
  cliff plot), the best point marked.
* :func:`plot_history`: each evaluation's value in order and the best-so-far envelope.
* :func:`plot_diagnostics`: best value, noise level and persistent maxima per generation.
* :func:`save_all`: all of those that apply, as PNG files in a folder.

eps and N_L are in objective units; coordinates of the maps are normalised
(the unit box of the bounds, or of the data range without bounds).
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from tao_opt.archive import Archive
    from tao_opt.report import TopologyReport

__all__ = [
    "plot_persistence",
    "plot_proximity_map",
    "plot_cliff",
    "plot_history",
    "plot_diagnostics",
    "save_all",
    "PLOT_FILES",
]

logger = logging.getLogger("tao_opt.plots")

#: File names :func:`save_all` writes, by plot.
PLOT_FILES = {
    "persistence": "persistence.png",
    "proximity_map": "proximity_map.png",
    "cliff": "cliff.png",
    "history": "history.png",
    "diagnostics": "diagnostics.png",
}

_COLORS = {"erm_interior": "#1f77b4", "erm_one_sided": "#9ecae1", "exact": "#d62728", "exact_interior": "#ff7f0e",
           "band_exact": "#fdd0a2", "band_erm": "#c6dbef", "best": "#d62728", "envelope": "#d62728"}


def _matplotlib() -> Any:
    """Import matplotlib lazily (the ``plot`` extra)."""
    try:
        import matplotlib
        import matplotlib.figure  # noqa: F401  (makes matplotlib.figure available)
        import matplotlib.ticker  # noqa: F401
    except ImportError as exc:
        raise ImportError('tao_opt.plots needs matplotlib: pip install "tao-opt[plot]"') from exc
    return matplotlib


def _axes(ax: Axes | None, size: tuple[float, float] = (7.0, 4.5)) -> tuple[Figure, Axes]:
    mpl = _matplotlib()
    if ax is not None:
        return ax.figure, ax
    fig = mpl.figure.Figure(figsize=size, layout="constrained")
    return fig, fig.add_subplot()


def _finish(fig: Figure, path: str | os.PathLike[str] | None, dpi: int) -> Figure:
    if path is not None:
        path = Path(path)
        if not path.parent.is_dir():
            raise FileNotFoundError(f"path: the folder {str(path.parent)!r} does not exist")
        fig.savefig(path, dpi=dpi)
        logger.info("wrote %s", path)
    return fig


def _check_report(report: Any) -> None:
    if not hasattr(report, "persistence") or not hasattr(report, "maxima"):
        raise ValueError(f"report must be a TopologyReport (from tao_opt.analyze), got {type(report).__name__}")


def _words(report_or_maximize: Any) -> tuple[str, str]:
    """("maxima", "maximum") or ("minima", "minimum") for the report's sense."""
    maximize = report_or_maximize if isinstance(report_or_maximize, bool) else bool(report_or_maximize.maximize)
    return ("maxima", "maximum") if maximize else ("minima", "minimum")


def _value_label(objective: str | None) -> str:
    return "objective" if not objective else f"objective: {objective}"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(first, last)] index runs where ``mask`` is True."""
    runs, start = [], None
    for i, on in enumerate(mask):
        if on and start is None:
            start = i
        if not on and start is not None:
            runs.append((start, i - 1))
            start = None
    if start is not None:
        runs.append((start, len(mask) - 1))
    return runs


def _shade_single(ax: Axes, eps: np.ndarray, counts: np.ndarray, color: str, label: str, hatch: str | None) -> None:
    """Shade the eps intervals where ``counts == 1`` (to the next grid level)."""
    step = float(eps[-1] - eps[-2]) if eps.size > 1 else 0.0
    for k, (a, b) in enumerate(_runs(np.asarray(counts) == 1)):
        right = float(eps[b + 1]) if b + 1 < eps.size else float(eps[b]) + step
        ax.axvspan(float(eps[a]), right, color=color, alpha=0.5, lw=0, hatch=hatch, label=label if k == 0 else None,
                   zorder=0)


# ---------------------------------------------------------------------- persistence


def plot_persistence(
    report: TopologyReport,
    *,
    objective: str | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """Counts of maxima vs eps (objective units): ERM interior and one-sided, exact and exact interior.

    Shaded: the eps band where exactly one interior maximum remains (exact
    curve; ERM curve hatched). Dashed: the noise level N_L; dotted: each
    ``c N_L`` of ``report.persistence.at_noise``.

    Args:
        report: a :class:`~tao_opt.report.TopologyReport` with a persistence grid
            (``analyze(..., levels > 0)``).
        objective: the objective's name, for the axis labels.
        ax: draw on these axes (default: a new figure).
        path: write a PNG there.
        dpi: resolution of the PNG.

    Returns:
        The Figure.

    Raises:
        ValueError: not a report, or a report without a grid (``levels=0``).
        ImportError: matplotlib is missing. FileNotFoundError: the folder of ``path`` is missing.
    """
    _check_report(report)
    p = report.persistence
    eps = np.asarray(p.eps, dtype=float)
    if eps.size == 0:
        raise ValueError("report has no persistence grid (it was analysed with levels=0); analyse with levels > 0")
    plural, _ = _words(report)
    fig, ax = _axes(ax, (9.0, 4.8))
    _shade_single(ax, eps, p.exact_interior, _COLORS["band_exact"], f"one interior {_words(report)[1]} (exact)", None)
    _shade_single(ax, eps, p.erm_interior, _COLORS["band_erm"], f"one interior {_words(report)[1]} (ERM)", "//")
    # the exact count of all maxima is drawn wide and first: the interior count often lies on it
    curves = [("exact", f"exact: all {plural}", "-", None, 4.0), ("exact_interior", f"exact: interior {plural}", "-", "s", 1.6),
              ("erm_interior", f"ERM: interior {plural}", "-", "o", 1.6),
              ("erm_one_sided", f"ERM: one-sided {plural}", "--", None, 1.6)]
    for key, label, style, marker, width in curves:
        ax.plot(eps, np.asarray(getattr(p, key)), drawstyle="steps-post", ls=style, marker=marker, ms=3,
                color=_COLORS[key], label=label, lw=width, alpha=0.55 if key == "exact" else 1.0)
    nl = report.noise.level
    if nl is not None and math.isfinite(nl) and nl > 0:
        ax.axvline(nl, color="k", ls="--", lw=1, label=f"noise level $N_L$ = {nl:.3g}")
        for c, entry in sorted(p.at_noise.items()):
            ax.axvline(entry.eps, color="k", ls=":", lw=1.2, label=f"{c:g} $N_L$ = {entry.eps:.3g}")
    unit = f"{objective} units" if objective else "objective units"
    ax.set_xlabel(rf"$\varepsilon$, perturbation size ({unit})")
    ax.set_ylabel(f"number of {plural}")
    ax.yaxis.set_major_locator(_matplotlib().ticker.MaxNLocator(integer=True))
    ax.set_xlim(0, float(eps[-1]) * 1.02 if eps[-1] > 0 else 1)
    ax.set_ylim(bottom=0)
    ax.set_title(f"Anti-noise persistence ({report.n_points} points, {report.n_dims}-D)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- proximity map


def _mds_coordinates(report: TopologyReport) -> np.ndarray:
    if report.mds is not None:
        return np.asarray(report.mds.coords)[:, :2]
    from tao_opt.topology.mds import classical_mds

    return classical_mds(report.unit_coordinates(), 2).coords


def plot_proximity_map(
    report: TopologyReport,
    *,
    objective: str | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The proximity map: 2-D MDS coordinates of the cleaned points, coloured by value.

    Global, local and one-sided maxima (minima when minimising) are marked with a
    star, triangles and open squares. The coordinates are ``report.mds`` when the
    analysis computed it, else classical MDS of the normalised points computed
    here (both preserve the distances the analysis used as well as 2-D allows).

    Args, Returns, Raises: as :func:`plot_persistence` (no grid needed).
    """
    _check_report(report)
    coords = _mds_coordinates(report)
    y = np.asarray(report.y, dtype=float)
    _, single = _words(report)
    fig, ax = _axes(ax, (6.5, 5.2))
    order = np.argsort(y if report.maximize else -y)  # best points drawn last, on top
    # bright is better in both senses: the colour map is reversed when minimising
    cmap = "viridis" if report.maximize else "viridis_r"
    sc = ax.scatter(coords[order, 0], coords[order, 1], c=y[order], cmap=cmap, s=22, edgecolors="none")
    cbar = fig.colorbar(sc, ax=ax)
    cbar.set_label(_value_label(objective))
    styles = {"global": dict(marker="*", s=260, facecolors="#d62728", edgecolors="k", linewidths=0.8),
              "local": dict(marker="^", s=90, facecolors="#ff7f0e", edgecolors="k", linewidths=0.8),
              "one-sided": dict(marker="s", s=70, facecolors="none", edgecolors="k", linewidths=1.2)}
    for kind, style in styles.items():
        rows = [m.index for m in report.maxima if m.kind == kind]
        if rows:
            ax.scatter(coords[rows, 0], coords[rows, 1], label=f"{kind} {single} ({len(rows)})", zorder=3, **style)
    _mark_best_if_not_global(ax, report, coords)
    ax.set_xlabel("MDS coordinate 1 (normalised units)")
    ax.set_ylabel("MDS coordinate 2 (normalised units)")
    ax.set_title(f"Proximity map ({report.n_points} points, {report.n_dims}-D)")
    ax.set_aspect("equal", adjustable="datalim")
    if ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=8, loc="best", framealpha=0.9)
    return _finish(fig, path, dpi)


def _mark_best_if_not_global(ax: Axes, report: TopologyReport, coords: np.ndarray) -> None:
    """Ring the best point when it is not the global (interior) maximum, e.g. one-sided on the box's edge."""
    best = report.best_index
    if best is None:
        return
    kind = next((m.kind for m in report.maxima if m.index == best), None)
    if kind == "global":
        return
    ax.scatter(coords[best, 0], coords[best, 1], marker="o", s=180, facecolors="none", edgecolors=_COLORS["best"],
               linewidths=1.8, zorder=4, label=f"best point ({kind or 'no maximum kind'})")


# ---------------------------------------------------------------------- cliff plot


def plot_cliff(
    report: TopologyReport,
    *,
    objective: str | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The data projected on the barrier vector e^H: projection coordinate vs value.

    The coordinate of each cleaned point along e^H (the normal of the halfspace
    that realises the best point's depth), measured from the best point, in
    normalised units; the best point (at 0) is marked. Few points on the
    positive side and a drop of value there is the paper's "cliff".

    Raises:
        ValueError: the report holds no projection (depth not computed).
        Otherwise as :func:`plot_persistence`.
    """
    _check_report(report)
    if report.projection is None:
        raise ValueError("report has no projection on e^H (the depth was not computed: analyze(compute_depth=True))")
    t = np.asarray(report.projection, dtype=float)
    y = np.asarray(report.y, dtype=float)
    fig, ax = _axes(ax)
    ax.scatter(t, y, s=18, color="#1f77b4", alpha=0.8, label="cleaned points")
    b = int(report.best_index)
    ax.scatter([t[b]], [y[b]], marker="*", s=260, color=_COLORS["best"], edgecolors="k", zorder=3,
               label=f"best point ({y[b]:.4g})")
    ax.axvline(float(t[b]), color="k", lw=0.8, ls="--")
    depth = "" if report.depth is None else f", depth {'' if report.depth_exact else '<= '}{report.depth}"
    ax.set_xlabel("coordinate along $e^H$ from the best point (normalised units)")
    ax.set_ylabel(_value_label(objective))
    ax.set_title(f"Projection on the barrier vector $e^H$ ({report.n_points} points{depth})")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- history


def _evaluation_sequence(source: Any) -> np.ndarray:
    """Values in order of evaluation (NaN for a failure) from an Archive or a sequence."""
    if hasattr(source, "records") and callable(source.records):
        told = [r for r in source.records() if r.status != "pending"]
        if told and all(r.tell_time is not None for r in told):
            told.sort(key=lambda r: (r.tell_time, r.id))  # the order results arrived in
        return np.array([r.value if r.status == "evaluated" else np.nan for r in told], dtype=float)
    values = [np.nan if v is None else v for v in source]
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("source must be an Archive or a sequence of numbers (None/NaN for failures)") from None
    if arr.ndim != 1:
        raise ValueError(f"source must be one-dimensional, got shape {arr.shape}")
    return np.where(np.isfinite(arr), arr, np.nan)


def plot_history(
    source: Archive | Sequence[float | None],
    *,
    maximize: bool = True,
    objective: str | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """Each evaluation's value in order of evaluation, and the best-so-far envelope.

    Args:
        source: an :class:`~tao_opt.Archive` (its told records, in the order the
            results arrived when every record has a tell time, else in id order)
            or a sequence of values (None/NaN: a failed evaluation).
        maximize: the sense of the objective (the envelope is the running max or min).
        objective, ax, path, dpi: as :func:`plot_persistence`.

    Raises:
        ValueError: nothing evaluated, or a bad ``source``. ImportError: no matplotlib.
    """
    values = _evaluation_sequence(source)
    ok = np.isfinite(values)
    if not ok.any():
        raise ValueError("source holds no successful evaluation to plot")
    n = np.arange(1, values.size + 1)
    filled = np.where(ok, values, -np.inf if maximize else np.inf)
    envelope = np.maximum.accumulate(filled) if maximize else np.minimum.accumulate(filled)
    fig, ax = _axes(ax)
    ax.scatter(n[ok], values[ok], s=10, color="#1f77b4", alpha=0.6, label="evaluation")
    first = int(np.argmax(ok))
    ax.plot(n[first:], envelope[first:], drawstyle="steps-post", color=_COLORS["envelope"], lw=2, label="best so far")
    failed = int((~ok).sum())
    if failed:
        low = np.nanmin(values) if maximize else np.nanmax(values)
        ax.scatter(n[~ok], np.full(failed, low), marker="x", color="0.4", s=20, label=f"failed ({failed})")
    ax.set_xlabel("evaluation number")
    ax.set_ylabel(_value_label(objective))
    ax.set_title(f"Optimisation history ({values.size} evaluations, {'maximised' if maximize else 'minimised'})")
    ax.legend(fontsize=8, loc="lower right" if maximize else "upper right")
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- diagnostics


def _column(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    out = []
    for row in rows:
        v = row.get(key)
        out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan)
    return np.array(out, dtype=float)


def plot_diagnostics(
    history: Sequence[Mapping[str, Any]],
    *,
    objective: str | None = None,
    maximize: bool = True,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The per-generation diagnostics of a run, from its history rows (``opt.history``).

    Three panels over the generations: the best value; the noise level N_L and
    ``eps = c N_L`` (objective units); the interior maxima persisting at eps on
    the exact and the ERM curve and the one-sided ones (exact), with the line
    at one. Generations without a verdict (too sparse, no noise level) are shaded.
    ``maximize`` only words the labels (maxima or minima).

    Raises:
        ValueError: ``history`` is empty or holds no row with a ``generation``.
        ImportError: matplotlib is missing.
    """
    rows = [r for r in history if isinstance(r, Mapping)]
    if not rows:
        raise ValueError("history holds no diagnostics row (a run records one per completed generation)")
    mpl = _matplotlib()
    g = np.array([r.get("generation", i) for i, r in enumerate(rows)], dtype=float)
    plural, singular = _words(bool(maximize))
    fig = mpl.figure.Figure(figsize=(9.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    no_verdict = np.array([r.get("verdict", "analysed") != "analysed" for r in rows])
    for ax in axes:
        for k, (a, b) in enumerate(_runs(no_verdict)):
            ax.axvspan(g[a] - 0.5, g[b] + 0.5, color="0.85", lw=0, zorder=0,
                       label="no verdict (too sparse or no $N_L$)" if k == 0 and ax is axes[2] else None)
    axes[0].plot(g, _column(rows, "best_value"), marker="o", ms=3, color="#1f77b4")
    axes[0].set_ylabel(f"best {objective or 'value'}")
    axes[0].set_title("Per-generation topology diagnostics")
    axes[1].plot(g, _column(rows, "noise_level"), marker="o", ms=3, color="k", label="noise level $N_L$")
    axes[1].plot(g, _column(rows, "eps"), ls=":", color="k", label=r"$\varepsilon = c\,N_L$")
    axes[1].set_ylabel(f"{objective} units" if objective else "objective units")
    series = [("persistent_exact", "interior, exact", _COLORS["exact_interior"], "-"),
              ("persistent_erm", "interior, ERM", _COLORS["erm_interior"], "--"),
              ("persistent_one_sided_exact", "one-sided, exact", "0.5", ":")]
    for key, label, color, style in series:
        axes[2].plot(g, _column(rows, key), drawstyle="steps-mid", color=color, ls=style, lw=1.8, label=label)
    axes[2].axhline(1, color="k", lw=0.8, ls="--", label=f"one {singular}")
    axes[2].set_ylabel(f"persistent {plural} at " + r"$\varepsilon$")
    axes[2].set_xlabel("generation")
    axes[2].yaxis.set_major_locator(mpl.ticker.MaxNLocator(integer=True))
    axes[2].xaxis.set_major_locator(mpl.ticker.MaxNLocator(integer=True))
    axes[2].set_ylim(bottom=0)
    for ax in axes[1:]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- all of them


def save_all(
    report: TopologyReport | None = None,
    history: Sequence[Mapping[str, Any]] | None = None,
    archive: Archive | None = None,
    *,
    folder: str | os.PathLike[str],
    objective: str | None = None,
    maximize: bool | None = None,
    dpi: int = 120,
) -> list[Path]:
    """Write every plot that applies as a PNG in ``folder`` (created when missing).

    With a report: the persistence curve (when it has a grid), the proximity
    map, the cliff plot (when it has a projection); with an archive: the
    history of evaluations; with history rows: the diagnostics. A plot that
    does not apply is skipped (logged at INFO). File names are :data:`PLOT_FILES`.

    Args:
        report, history, archive: what to plot (any may be None).
        folder: where to write.
        objective: the objective's name, for the labels.
        maximize: the sense, for the history plot (default: the report's, else True).
        dpi: resolution.

    Returns:
        The paths written, in the order of :data:`PLOT_FILES`.

    Raises:
        ImportError: matplotlib is missing. ValueError: ``report`` is not a report.
    """
    _matplotlib()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    sense = maximize if maximize is not None else (bool(report.maximize) if report is not None else True)
    jobs: list[tuple[str, Any]] = []
    if report is not None:
        _check_report(report)
        jobs += [("persistence", lambda p: plot_persistence(report, objective=objective, path=p, dpi=dpi)),
                 ("proximity_map", lambda p: plot_proximity_map(report, objective=objective, path=p, dpi=dpi)),
                 ("cliff", lambda p: plot_cliff(report, objective=objective, path=p, dpi=dpi))]
    if archive is not None:
        jobs.append(("history", lambda p: plot_history(archive, maximize=sense, objective=objective, path=p, dpi=dpi)))
    if history:
        jobs.append(("diagnostics", lambda p: plot_diagnostics(history, objective=objective, maximize=sense, path=p,
                                                               dpi=dpi)))
    written = []
    for name, draw in jobs:
        path = out / PLOT_FILES[name]
        try:
            draw(path)
        except ValueError as exc:
            logger.info("plot %s skipped: %s", name, exc)
            continue
        written.append(path)
    return written

