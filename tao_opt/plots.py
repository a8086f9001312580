"""Plots of a topology report, a run's evaluations and its per-generation diagnostics.

matplotlib is an optional extra (``pip install "tao-opt[plot]"``). Every function
draws on a new :class:`matplotlib.figure.Figure` (no pyplot: no GUI backend, safe
under Agg and in threads) or on the ``ax`` given, returns the Figure, and writes a
PNG when ``path`` is given. Axis labels name the quantity in words with its symbol
in parentheses; eps and N_L are in objective units, map coordinates normalised.

* :func:`plot_persistence`: number of maxima against eps, with N_L and c N_L;
* :func:`plot_proximity_map`, :func:`plot_cliff`: the MDS map and the projection
  on the barrier vector e^H, raw or ERM-smoothed values (``smoothed_eps=``);
* :func:`plot_history`: every evaluation with the run's phases shaded;
* :func:`plot_diagnostics`: the per-generation history rows, across phases;
* :func:`save_all`: every plot that applies, as PNG files.

See the user guide, "Plots" (docs/guide/plots.md), for pictures of each.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence, cast

import numpy as np

from tao_opt.topology.erm import default_beta, erm_solve, neighborhood_operator
from tao_opt.topology.neighbors import Neighborhoods
from tao_opt.validation import check_number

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
    "smoothed_values",
    "phase_label",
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

#: The eps range :func:`plot_persistence` shows by default: up to this many times c N_L.
DEFAULT_ZOOM = 4.0

_COLORS = {
    "erm_interior": "#1f77b4",
    "erm_one_sided": "#6baed6",
    "exact": "#d62728",
    "exact_interior": "#ff7f0e",
    "band_exact": "#fdd0a2",
    "band_erm": "#1f77b4",
    "best": "#d62728",
    "envelope": "#d62728",
    "points": "#1f77b4",
    "raw": "0.65",
}

#: Words for the archive's ``source`` values (the phase of a run that produced a record).
_PHASE_WORDS = {
    "ga": "GA",
    "prior": "prior data",
    "previous-box": "GA before the bounds expansion",
    "ga-expanded": "GA in the expanded bounds",
    "csv": "imported table",
    "gradient-ascent": "stage: gradient ascent",
    "multistart": "stage: multistart ascents",
    "multistart-gradient-ascent": "stage: multistart ascents",
    "ridgeline": "stage: ridgeline extrapolation",
    "ridgeline-extrapolation": "stage: ridgeline extrapolation",
    "replicate": "replicated evaluations",
    "confirm": "confirmation",
}
_PHASE_COLORS = ["#c7e9c0", "#fdd0a2", "#dadaeb", "#fcbba1", "#c6dbef", "#d9d9d9", "#fee391", "#e5f5e0"]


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
        return cast("Figure", ax.figure), ax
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


def _units(objective: str | None) -> str:
    return f"{objective} units" if objective else "objective units"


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


def _shade_single(ax: Axes, eps: np.ndarray, counts: np.ndarray, label: str, *, hatched: bool) -> None:
    """Mark the eps intervals where ``counts == 1`` (to the next grid level).

    The exact band is filled, the ERM band only hatched, so that where both hold
    the picture shows both marks and no third colour appears."""
    step = float(eps[-1] - eps[-2]) if eps.size > 1 else 0.0
    for k, (a, b) in enumerate(_runs(np.asarray(counts) == 1)):
        right = float(eps[b + 1]) if b + 1 < eps.size else float(eps[b]) + step
        style: dict[str, Any] = (
            {"facecolor": "none", "edgecolor": _COLORS["band_erm"], "hatch": "///", "lw": 0}
            if hatched
            else {"facecolor": _COLORS["band_exact"], "alpha": 0.6, "lw": 0}
        )
        ax.axvspan(float(eps[a]), right, label=label if k == 0 else None, zorder=0, **style)


# ---------------------------------------------------------------------- persistence


def plot_persistence(
    report: TopologyReport,
    *,
    objective: str | None = None,
    noise_multiple: float = 2.0,
    full_range: bool = False,
    zoom: float = DEFAULT_ZOOM,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """Counts of maxima against the perturbation size eps (objective units).

    Four step curves: exact (all and interior) and ERM (interior and one-sided).
    The eps band where one interior maximum remains is filled (exact) or hatched
    (ERM); vertical lines mark N_L and c N_L (each c of ``report.persistence.at_noise``,
    else ``noise_multiple``). The eps axis runs to ``zoom`` times the largest c N_L
    (the range the stop rule reads) unless ``full_range`` or N_L is unknown.

    Args:
        report: a :class:`~tao_opt.report.TopologyReport` analysed with ``levels > 0``.
        objective: the objective's name, for the labels.
        noise_multiple: c when the report holds no ``at_noise`` entry (the stop rule's default).
        full_range: show the whole eps grid instead of zooming.
        zoom: show eps up to this many times the largest c N_L.
        ax: draw on these axes (default: a new figure).
        path: write a PNG there.
        dpi: resolution of the PNG.

    Raises:
        ValueError: not a report, a report without a grid, or ``zoom <= 0``.
        ImportError: no matplotlib. FileNotFoundError: the folder of ``path`` is missing.
    """
    _check_report(report)
    p = report.persistence
    eps = np.asarray(p.eps, dtype=float)
    if eps.size == 0:
        raise ValueError("report has no persistence grid (it was analysed with levels=0); analyse with levels > 0")
    if not (zoom > 0):
        raise ValueError(f"zoom must be > 0, got {zoom!r}")
    plural, singular = _words(report)
    fig, ax = _axes(ax, (9.0, 4.8))
    _shade_single(ax, eps, p.exact_interior, f"one interior {singular} left (exact)", hatched=False)
    _shade_single(ax, eps, p.erm_interior, f"one interior {singular} left (ERM)", hatched=True)
    # (key, label, line style, marker, width): the exact count of all maxima is drawn wide and pale, the
    # interior count on top of it dashed with markers, so that both show where they coincide
    curves = [
        ("exact", f"exact: all {plural}", "-", None, 5.0),
        ("exact_interior", f"exact: interior {plural}", "--", "s", 1.6),
        ("erm_interior", f"ERM: interior {plural}", "-", "o", 1.6),
        ("erm_one_sided", f"ERM: one-sided {plural}", ":", "^", 1.6),
    ]
    for key, label, style, marker, width in curves:
        ax.plot(
            eps,
            np.asarray(getattr(p, key)),
            drawstyle="steps-post",
            ls=style,
            marker=marker,
            ms=4,
            color=_COLORS[key],
            label=label,
            lw=width,
            alpha=0.45 if key == "exact" else 1.0,
            zorder=2 if key == "exact" else 3,
        )
    nl = report.noise.level
    c_lines: list[tuple[float, float]] = []
    if nl is not None and math.isfinite(nl) and nl > 0:
        ax.axvline(nl, color="k", ls="--", lw=1, label=f"noise level ($N_L$) = {nl:.3g}")
        multiples = sorted(p.at_noise.items())
        c_lines = [(float(c), float(e.eps)) for c, e in multiples] or [(noise_multiple, noise_multiple * nl)]
        for c, at in c_lines:
            ax.axvline(at, color="k", ls="-.", lw=1.4, label=f"{c:g} $N_L$ = {at:.3g} (stop rule's $\\varepsilon$)")
    right = float(eps[-1]) * 1.02 if eps[-1] > 0 else 1.0
    zoomed = False
    if not full_range and c_lines:
        wanted = zoom * max(at for _, at in c_lines)
        if wanted < right:
            right, zoomed = max(wanted, 3 * float(eps[1] - eps[0]) if eps.size > 1 else wanted), True
    ax.set_xlim(0, right)
    visible = eps <= right
    top = max(int(np.max(np.asarray(getattr(p, key))[visible])) for key, *_ in curves) if visible.any() else 1
    ax.set_ylim(0, top * 1.08 + 0.5)
    ax.set_xlabel(rf"perturbation size ($\varepsilon$, {_units(objective)})")
    ax.set_ylabel(f"number of {plural}")
    ax.yaxis.set_major_locator(_matplotlib().ticker.MaxNLocator(integer=True))
    shown = f"; zoomed to $\\varepsilon \\leq$ {zoom:g} c $N_L$" if zoomed else ""
    ax.set_title(f"Anti-noise persistence ({report.n_points} points, {report.n_dims}-D{shown})")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- smoothed values


def smoothed_values(report: TopologyReport, eps: float) -> np.ndarray:
    """The ERM-perturbed values ``j`` of the report's cleaned points at ``eps``.

    The elastic response model (the paper's anti-noise smoothing: ``|j - y| <= eps``)
    with tao-opt's default step rule on the ``N + 1`` nearest neighbours in the
    report's normalised coordinates; in the objective's sign and units.

    Raises:
        ValueError: ``eps`` is negative or not finite.
    """
    check_number("smoothed_eps", eps, minimum=0)
    y = np.asarray(report.y, dtype=float)
    sign = 1.0 if report.maximize else -1.0
    if eps == 0:
        return y.copy()
    nb = Neighborhoods(report.unit_coordinates())
    op = neighborhood_operator(nb)
    solution = erm_solve(sign * y, float(eps), op, beta=default_beta(float(np.ptp(y)), y.size))
    return sign * np.asarray(solution.j)


def _values_for(report: TopologyReport, smoothed_eps: float | None, objective: str | None) -> tuple[np.ndarray, str]:
    if smoothed_eps is None:
        return np.asarray(report.y, dtype=float), _value_label(objective)
    label = f"smoothed {objective or 'objective'} (ERM at $\\varepsilon$ = {smoothed_eps:.3g})"
    return smoothed_values(report, smoothed_eps), label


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
    smoothed_eps: float | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The proximity map: 2-D MDS coordinates of the cleaned points, coloured by value.

    Bright is better in both senses. Global, local and one-sided maxima (minima
    when minimising) are marked with a star, triangles and open squares; the best
    point is ringed when it is not the global one. ``smoothed_eps`` colours by the
    ERM-smoothed values at that eps (:func:`smoothed_values`), as the paper's maps do.

    Args, Returns, Raises: as :func:`plot_persistence` (no grid needed).
    """
    _check_report(report)
    coords = _mds_coordinates(report)
    y, value_label = _values_for(report, smoothed_eps, objective)
    _, single = _words(report)
    fig, ax = _axes(ax, (6.5, 5.2))
    order = np.argsort(y if report.maximize else -y)  # best points drawn last, on top
    cmap = "viridis" if report.maximize else "viridis_r"
    sc = ax.scatter(coords[order, 0], coords[order, 1], c=y[order], cmap=cmap, s=22, edgecolors="none")
    cbar = fig.colorbar(sc, ax=ax)
    cbar.set_label(value_label)
    styles: dict[str, dict[str, Any]] = {
        "global": dict(marker="*", s=260, facecolors="#d62728", edgecolors="k", linewidths=0.8),
        "local": dict(marker="^", s=90, facecolors="#ff7f0e", edgecolors="k", linewidths=0.8),
        "one-sided": dict(marker="s", s=70, facecolors="none", edgecolors="k", linewidths=1.2),
    }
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
    ax.scatter(
        coords[best, 0],
        coords[best, 1],
        marker="o",
        s=180,
        facecolors="none",
        edgecolors=_COLORS["best"],
        linewidths=1.8,
        zorder=4,
        label=f"best point ({kind or 'no maximum kind'})",
    )


# ---------------------------------------------------------------------- cliff plot


def plot_cliff(
    report: TopologyReport,
    *,
    objective: str | None = None,
    smoothed_eps: float | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The data projected on the barrier vector e^H (the paper's cliff plot).

    Each cleaned point's coordinate along e^H (the normal of the halfspace that
    realises the best point's depth) from the best point, normalised units,
    against its value; the best point (at 0) is starred. With ``smoothed_eps``
    the ERM-smoothed values at that eps are drawn over the raw ones (grey).

    Raises:
        ValueError: the report holds no projection (depth not computed).
        Otherwise as :func:`plot_persistence`.
    """
    _check_report(report)
    if report.projection is None:
        raise ValueError("report has no projection on e^H (the depth was not computed: analyze(compute_depth=True))")
    t = np.asarray(report.projection, dtype=float)
    y, value_label = _values_for(report, smoothed_eps, objective)
    fig, ax = _axes(ax)
    if smoothed_eps is None:
        ax.scatter(t, y, s=18, color=_COLORS["points"], alpha=0.8, label="cleaned points")
    else:
        ax.scatter(
            t,
            np.asarray(report.y, dtype=float),
            s=10,
            color=_COLORS["raw"],
            alpha=0.7,
            zorder=1,
            label="evaluated values",
        )
        ax.scatter(
            t,
            y,
            s=18,
            color=_COLORS["points"],
            alpha=0.9,
            zorder=2,
            label=f"smoothed values (ERM, $\\varepsilon$ = {smoothed_eps:.3g})",
        )
    b = int(report.best_index)
    ax.scatter(
        [t[b]],
        [y[b]],
        marker="*",
        s=260,
        color=_COLORS["best"],
        edgecolors="k",
        zorder=3,
        label=f"best point ({'smoothed ' if smoothed_eps is not None else ''}{y[b]:.4g})",
    )
    ax.axvline(float(t[b]), color="k", lw=0.8, ls="--")
    depth = "" if report.depth is None else f", depth {'' if report.depth_exact else '<= '}{report.depth}"
    ax.set_xlabel("distance along the barrier vector ($e^H$) from the best point (normalised units)")
    ax.set_ylabel(value_label)
    ax.set_title(f"Projection on the barrier vector ({report.n_points} points{depth})")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- history


def phase_label(source: str) -> str:
    """Words for a record's ``source`` (``"ga"`` -> ``"GA"``, ``"gradient-ascent"`` -> a stage...)."""
    return _PHASE_WORDS.get(source, source)


def _told_records(source: Any) -> list[Any]:
    told = [r for r in source.records() if r.status != "pending"]
    if told and all(r.tell_time is not None for r in told):
        told.sort(key=lambda r: (r.tell_time, r.id))  # the order results arrived in
    return told


def _evaluation_sequence(source: Any) -> np.ndarray:
    """Values in order of evaluation (NaN for a failure) from an Archive or a sequence."""
    if hasattr(source, "records") and callable(source.records):
        return np.array([r.value if r.status == "evaluated" else np.nan for r in _told_records(source)], dtype=float)
    values = [np.nan if v is None else v for v in source]
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("source must be an Archive or a sequence of numbers (None/NaN for failures)") from None
    if arr.ndim != 1:
        raise ValueError(f"source must be one-dimensional, got shape {arr.shape}")
    return np.where(np.isfinite(arr), arr, np.nan)


def _phases(records: Sequence[Any]) -> tuple[list[tuple[str, int, int]], list[int]]:
    """Contiguous runs of one source in evaluation order, and the positions where the bounds were expanded.

    A GA run after an earlier box's data (source ``"previous-box"``), after an earlier GA run, or
    whose generation numbers start again, is counted as a bounds expansion. Replicates (source
    ``"replicate"``, repeated evaluations the monitor asks for) belong to the phase they fall in."""
    phases: list[tuple[str, int, int]] = []
    expansions: list[int] = []
    last_ga_generation = None
    for i, r in enumerate(records):
        src = str(r.source)
        if src == "replicate":
            if phases:
                phases[-1] = (phases[-1][0], phases[-1][1], i)
                continue
            src = "ga"
        restart = src == "ga" and last_ga_generation is not None and r.generation < last_ga_generation
        if not phases or phases[-1][0] != src or restart:
            if (
                src == "ga"
                and phases
                and (phases[-1][0] == "previous-box" or restart or any(ph[0] == "ga" for ph in phases))
            ):
                expansions.append(i)
            phases.append((src, i, i))
        else:
            phases[-1] = (src, phases[-1][1], i)
        if src == "ga":
            last_ga_generation = r.generation
    return phases, expansions


def plot_history(
    source: Archive | Sequence[float | None],
    *,
    maximize: bool = True,
    objective: str | None = None,
    phases: bool = True,
    ax: Axes | None = None,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """Each evaluation's value in order of evaluation, the best-so-far envelope and the run's phases.

    From an :class:`~tao_opt.Archive`, the phases (GA, prior data, each follow-up
    stage; read from the records' ``source``) are shaded, each colour with its
    legend entry, and a bounds expansion is a vertical line.

    Args:
        source: an Archive (its told records, in the order the results arrived when
            every record has a tell time, else in id order) or a sequence of values
            (None/NaN: a failed evaluation; no phases).
        maximize: the sense of the objective (the envelope is the running max or min).
        phases: shade the phases (Archive only).
        objective: the objective's name, for the labels.
        ax: draw on these axes (default: a new figure).
        path: write a PNG there.
        dpi: resolution of the PNG.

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
    fig, ax = _axes(ax, (9.0, 4.8))
    ax.scatter(n[ok], values[ok], s=10, color=_COLORS["points"], alpha=0.6, label="evaluation", zorder=2)
    first = int(np.argmax(ok))
    ax.plot(
        n[first:],
        envelope[first:],
        drawstyle="steps-post",
        color=_COLORS["envelope"],
        lw=2,
        label="best so far",
        zorder=3,
    )
    failed = int((~ok).sum())
    if failed:
        low = np.nanmin(values) if maximize else np.nanmax(values)
        ax.scatter(n[~ok], np.full(failed, low), marker="x", color="0.4", s=20, label=f"failed ({failed})")
    if phases and hasattr(source, "records") and callable(source.records):
        runs, expansions = _phases(_told_records(source))
        colors: dict[str, str] = {}
        starts = {i for i in expansions}
        for src, a, b in runs:
            key = "ga-expanded" if src == "ga" and (a in starts or any(s < a for s in starts)) else src
            first_of_kind = key not in colors
            color = colors.setdefault(key, _PHASE_COLORS[len(colors) % len(_PHASE_COLORS)])
            ax.axvspan(
                a + 0.5, b + 1.5, facecolor=color, lw=0, zorder=0, label=phase_label(key) if first_of_kind else None
            )
        for k, i in enumerate(expansions):
            ax.axvline(i + 0.5, color="k", lw=1.4, ls="--", label="bounds expanded" if k == 0 else None)
    ax.set_xlim(0.5, values.size + 0.5)
    ax.set_xlabel("evaluation number (in order of results)")
    ax.set_ylabel(_value_label(objective))
    ax.set_title(f"Optimisation history ({values.size} evaluations, {'maximised' if maximize else 'minimised'})")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    ax.grid(alpha=0.3)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------- diagnostics


def _column(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    out = []
    for row in rows:
        v = row.get(key)
        out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan)
    return np.array(out, dtype=float)


def _run_generations(rows: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, list[int]]:
    """Generation numbers counted over the whole run, and the rows where a new GA phase starts.

    A row whose ``generation`` is not above the previous row's starts a new phase (a GA
    resumed in expanded bounds numbers its generations from 0 again): it is placed after
    the previous phase's last generation."""
    g, starts, offset, previous = [], [], 0.0, None
    for i, r in enumerate(rows):
        raw = r.get("generation", i)
        value = float(raw) if isinstance(raw, (int, float)) and not isinstance(raw, bool) else float(i)
        if previous is not None and value + offset <= previous:
            offset = previous + 1 - value
            starts.append(i)
        previous = value + offset
        g.append(previous)
    return np.array(g, dtype=float), starts


def plot_diagnostics(
    history: Sequence[Mapping[str, Any]] | Archive,
    *,
    objective: str | None = None,
    maximize: bool = True,
    path: str | os.PathLike[str] | None = None,
    dpi: int = 120,
) -> Figure:
    """The per-generation diagnostics of a run, from its history rows.

    Three panels over the generations of the whole run: the best value; the noise
    level N_L and ``eps = c N_L`` (objective units); the interior maxima persisting
    at eps (exact, ERM) and the one-sided ones, with the line at one. Generations
    without a verdict are shaded; where the generation numbers start again (a GA
    resumed after a bounds expansion) a vertical line marks the new phase.

    Args:
        history: ``opt.history``, rows of several runs in order, or an Archive (all its
            history rows).
        objective: the objective's name, for the labels.
        maximize: only words the labels (maxima or minima).
        path: write a PNG there.
        dpi: resolution of the PNG.

    Raises:
        ValueError: no history row. ImportError: matplotlib is missing.
    """
    source: Sequence[Any] = history.history() if callable(getattr(history, "history", None)) else history  # type: ignore[union-attr,assignment]
    rows = [r for r in source if isinstance(r, Mapping)]
    if not rows:
        raise ValueError("history holds no diagnostics row (a run records one per completed generation)")
    mpl = _matplotlib()
    g, starts = _run_generations(rows)
    plural, singular = _words(bool(maximize))
    fig = mpl.figure.Figure(figsize=(9.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    no_verdict = np.array([r.get("verdict", "analysed") != "analysed" for r in rows])
    for ax in axes:
        for k, (a, b) in enumerate(_runs(no_verdict)):
            ax.axvspan(
                g[a] - 0.5,
                g[b] + 0.5,
                color="0.85",
                lw=0,
                zorder=0,
                label="no verdict (too sparse or no $N_L$)" if k == 0 and ax is axes[0] else None,
            )
        for k, i in enumerate(starts):
            ax.axvline(
                g[i] - 0.5,
                color="k",
                lw=1.4,
                ls="--",
                label="new GA phase (bounds expanded)" if k == 0 and ax is axes[0] else None,
            )
    axes[0].plot(g, _column(rows, "best_value"), marker="o", ms=3, color=_COLORS["points"], label="best value")
    axes[0].set_ylabel(f"best {objective or 'value'}")
    axes[0].set_title(f"Per-generation topology diagnostics ({len(rows)} generations)")
    axes[1].plot(g, _column(rows, "noise_level"), marker="o", ms=3, color="k", label="noise level ($N_L$)")
    axes[1].plot(g, _column(rows, "eps"), ls=":", color="k", label=r"perturbation ($\varepsilon = c\,N_L$)")
    axes[1].set_ylabel(f"noise level ($N_L$)\n({_units(objective)})")
    series = [
        ("persistent_exact", "interior, exact", _COLORS["exact_interior"], "-", "s"),
        ("persistent_erm", "interior, ERM", _COLORS["erm_interior"], "--", "o"),
        ("persistent_one_sided_exact", "one-sided, exact", "0.45", ":", "^"),
    ]
    for key, label, color, style, marker in series:
        axes[2].plot(
            g,
            _column(rows, key),
            drawstyle="steps-mid",
            color=color,
            ls=style,
            lw=1.8,
            marker=marker,
            ms=3,
            label=label,
        )
    axes[2].axhline(1, color="k", lw=0.8, ls="--", label=f"one {singular}")
    axes[2].set_ylabel(f"persistent {plural}\n" + r"at $\varepsilon$")
    axes[2].set_xlabel("generation (counted over the whole run)" if starts else "generation")
    axes[2].yaxis.set_major_locator(mpl.ticker.MaxNLocator(integer=True))
    axes[2].xaxis.set_major_locator(mpl.ticker.MaxNLocator(integer=True))
    axes[2].set_ylim(bottom=0)
    for ax in axes:
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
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
    smoothed_eps: float | None = None,
    dpi: int = 120,
) -> list[Path]:
    """Write every plot that applies as a PNG in ``folder`` (created when missing).

    With a report: the persistence curve (when it has a grid), the proximity map and
    the cliff plot (when it has a projection; both with ``smoothed_eps``); with an
    archive: the history of evaluations; with history rows (or the archive's own,
    when it holds more): the diagnostics. A plot that does not apply is skipped
    (logged at INFO). File names are :data:`PLOT_FILES`.

    Returns:
        The paths written, in the order of :data:`PLOT_FILES`.

    Raises:
        ImportError: matplotlib is missing. ValueError: ``report`` is not a report.
    """
    _matplotlib()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    sense = maximize if maximize is not None else (bool(report.maximize) if report is not None else True)
    rows: list[Mapping[str, Any]] = list(history or [])
    if archive is not None and hasattr(archive, "history"):
        stored = archive.history()
        if len(stored) > len(rows):
            rows = list(stored)
    jobs: list[tuple[str, Any]] = []
    if report is not None:
        _check_report(report)
        jobs += [
            ("persistence", lambda p: plot_persistence(report, objective=objective, path=p, dpi=dpi)),
            (
                "proximity_map",
                lambda p: plot_proximity_map(report, objective=objective, path=p, dpi=dpi, smoothed_eps=smoothed_eps),
            ),
            ("cliff", lambda p: plot_cliff(report, objective=objective, path=p, dpi=dpi, smoothed_eps=smoothed_eps)),
        ]
    if archive is not None:
        jobs.append(("history", lambda p: plot_history(archive, maximize=sense, objective=objective, path=p, dpi=dpi)))
    if rows:
        jobs.append(
            ("diagnostics", lambda p: plot_diagnostics(rows, objective=objective, maximize=sense, path=p, dpi=dpi))
        )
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
