"""Plots: each PNG is written and is a valid image; the drawn data are the report's numbers."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
from matplotlib import image as mpimg  # noqa: E402

from tao_opt import TAOptimizer  # noqa: E402
from tao_opt import plots  # noqa: E402
from tao_opt.stopping import MaxGenerations  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def check_png(path) -> np.ndarray:
    """The file exists, is a PNG, decodes, is of a reasonable size and is not blank."""
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.shape[0] >= 300 and img.shape[1] >= 400
    ink = (img[..., :3] < 0.9).any(axis=-1).mean()  # share of pixels that are not (nearly) white
    assert 0.01 < ink < 0.9  # drawn, not an empty or a solid canvas
    return img


def bimodal(seed):
    rng = np.random.default_rng(seed)

    def f(x):
        x = np.asarray(x)
        return float(np.exp(-8 * np.sum((x - 0.4) ** 2)) + 0.6 * np.exp(-10 * np.sum((x + 0.4) ** 2))
                     + 0.02 * rng.normal())

    return f


@pytest.fixture(scope="module")
def run():
    f = bimodal(0)
    opt = TAOptimizer([(-1, 1), (-1, 1)], population_size=15, seed=1, stop_rules=[MaxGenerations(5)])
    while not opt.stop():
        batch = opt.ask()
        opt.tell(batch, [f(c.x) for c in batch])
    report = opt.analyze(levels=15, noise_multiples=(2.0,))
    return opt, report


@pytest.fixture(scope="module")
def report_with_projection(run):
    opt, report = run
    if report.projection is not None:
        return report
    # until the depth module lands: a barrier vector and projection of the right form
    e = np.array([0.6, 0.8])
    U = opt.space.normalize(report.X)
    return dataclasses.replace(report, barrier_vector=e, projection=(U - U[report.best_index]) @ e, depth=2,
                               depth_exact=True)


def test_save_all_writes_every_plot(run, report_with_projection, tmp_path):
    opt, _ = run
    paths = plots.save_all(report_with_projection, opt.history, opt.archive, folder=tmp_path / "new", objective="thrust")
    assert [p.name for p in paths] == list(plots.PLOT_FILES.values())
    for p in paths:
        check_png(p)


def test_save_all_skips_what_does_not_apply(run, tmp_path):
    opt, report = run
    flat = dataclasses.replace(report, projection=None)
    paths = plots.save_all(flat, folder=tmp_path)
    assert [p.name for p in paths] == ["persistence.png", "proximity_map.png"]
    assert plots.save_all(history=opt.history, folder=tmp_path / "h") == [tmp_path / "h" / "diagnostics.png"]


def test_persistence_curves_and_single_maximum_band(run, tmp_path):
    _, report = run
    fig = plots.plot_persistence(report, objective="thrust", path=tmp_path / "p.png")
    check_png(tmp_path / "p.png")
    ax = fig.axes[0]
    p = report.persistence
    by_label = {line.get_label(): line for line in ax.lines}
    assert np.array_equal(by_label["exact: interior maxima"].get_ydata(), p.exact_interior)
    assert np.array_equal(by_label["ERM: one-sided maxima"].get_ydata(), p.erm_one_sided)
    assert np.allclose(by_label["ERM: interior maxima"].get_xdata(), p.eps)
    # the band starts where exactly one interior maximum is first left on the exact curve
    bands = [patch for patch in ax.patches if patch.get_label() == "one interior maximum left (exact)"]
    if p.eps_single_interior_exact is not None:
        assert bands and bands[0].get_x() == pytest.approx(p.eps_single_interior_exact)
    nl = report.noise.level
    assert any(np.allclose(line.get_xdata(), nl) for line in ax.lines if line.get_label().startswith("noise level"))
    assert "thrust units" in ax.get_xlabel()


def test_persistence_needs_a_grid(run):
    opt, _ = run
    light = opt.analyze(levels=0)
    with pytest.raises(ValueError, match="levels=0"):
        plots.plot_persistence(light)
    with pytest.raises(ValueError, match="report must be a TopologyReport"):
        plots.plot_persistence({"maxima": []})


def test_proximity_map_marks_each_kind_of_maximum(run, tmp_path):
    _, report = run
    fig = plots.plot_proximity_map(report, path=tmp_path / "m.png")
    check_png(tmp_path / "m.png")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    kinds = {m.kind for m in report.maxima}
    for kind in kinds:
        n = sum(m.kind == kind for m in report.maxima)
        assert f"{kind} maximum ({n})" in labels
    assert fig.axes[1].get_ylabel() == "objective"  # the colour bar
    best_kind = next(m.kind for m in report.maxima if m.index == report.best_index)
    assert (best_kind == "global") == ("best point" not in " ".join(labels))


def test_proximity_map_rings_a_best_point_on_the_edge(tmp_path):
    from tao_opt import analyze

    rng = np.random.default_rng(4)
    X = rng.uniform(0, 1, size=(40, 2))
    report = analyze(X, X[:, 0] + 0.3 * X[:, 1], bounds=[(0, 1), (0, 1)], levels=0)
    best = next(m for m in report.maxima if m.index == report.best_index)
    assert best.kind == "one-sided" and not any(m.kind == "global" for m in report.maxima)
    fig = plots.plot_proximity_map(report, path=tmp_path / "edge.png")
    check_png(tmp_path / "edge.png")
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "best point (one-sided)" in labels
    ring = next(c for c in ax.collections if c.get_label() == "best point (one-sided)")
    np.testing.assert_allclose(ring.get_offsets()[0], plots._mds_coordinates(report)[report.best_index])


def test_proximity_map_without_report_mds_keeps_distances_of_planar_data():
    from tao_opt import analyze

    rng = np.random.default_rng(2)
    P = rng.uniform(-1, 1, size=(30, 2))
    basis = np.linalg.qr(rng.normal(size=(3, 2)))[0]  # a plane in 3-D
    X = 0.5 + 0.25 * P @ basis.T
    report = analyze(X, -np.sum(P**2, axis=1), bounds=[(0, 1)] * 3, levels=0, compute_mds=False)
    assert report.mds is None
    U = report.unit_coordinates()
    coords = plots._mds_coordinates(report)
    d_in = np.linalg.norm(U[:, None] - U[None], axis=-1)
    d_out = np.linalg.norm(coords[:, None] - coords[None], axis=-1)
    assert np.allclose(d_in, d_out, atol=1e-9)


def test_cliff_plot_marks_the_best_point(report_with_projection, run, tmp_path):
    fig = plots.plot_cliff(report_with_projection, objective="thrust", path=tmp_path / "c.png")
    check_png(tmp_path / "c.png")
    best = fig.axes[0].collections[1].get_offsets()[0]
    r = report_with_projection
    assert best[0] == pytest.approx(r.projection[r.best_index]) and best[1] == pytest.approx(r.y[r.best_index])
    with pytest.raises(ValueError, match="no projection"):
        plots.plot_cliff(dataclasses.replace(run[1], projection=None))


def test_history_envelope_is_the_running_best(tmp_path):
    values = [1.0, 3.0, None, 2.0, 5.0, float("nan"), 4.0]
    fig = plots.plot_history(values, path=tmp_path / "h.png")
    check_png(tmp_path / "h.png")
    envelope = fig.axes[0].lines[0].get_ydata()
    assert np.array_equal(envelope, [1, 3, 3, 3, 5, 5, 5])
    fig = plots.plot_history(values, maximize=False)
    assert np.array_equal(fig.axes[0].lines[0].get_ydata(), [1, 1, 1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="no successful evaluation"):
        plots.plot_history([None, float("nan")])


def test_history_from_an_archive_in_order_of_results(run):
    opt, _ = run
    fig = plots.plot_history(opt.archive)
    points = fig.axes[0].collections[0].get_offsets()
    told = sorted((r for r in opt.archive.records() if r.status == "evaluated"), key=lambda r: (r.tell_time, r.id))
    assert np.allclose(points[:, 1], [r.value for r in told])


def test_diagnostics_plot_the_history_rows(run, tmp_path):
    opt, _ = run
    fig = plots.plot_diagnostics(opt.history, objective="thrust", path=tmp_path / "d.png")
    check_png(tmp_path / "d.png")
    best_axis, noise_axis, count_axis = fig.axes
    assert np.allclose(best_axis.lines[0].get_ydata(), [r["best_value"] for r in opt.history])
    exact = count_axis.lines[0].get_ydata()
    expected = [np.nan if r["persistent_exact"] is None else r["persistent_exact"] for r in opt.history]
    assert np.allclose(exact, expected, equal_nan=True)
    assert count_axis.get_xlabel() == "generation"
    with pytest.raises(ValueError, match="no diagnostics row"):
        plots.plot_diagnostics([])


def test_missing_folder_and_missing_matplotlib(run, tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        plots.plot_history([1.0, 2.0], path=tmp_path / "absent" / "h.png")
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r'pip install "tao-opt\[plot\]"'):
        plots.plot_history([1.0, 2.0])


# ---------------------------------------------------------------------- what the plots promise


def test_persistence_draws_c_nl_and_zooms_to_the_range_the_stop_rule_reads(run):
    opt, _ = run
    report = opt.analyze(levels=40)  # no noise_multiples: the plot draws the stop rule's c = 2
    nl = report.noise.level
    assert not report.persistence.at_noise and nl > 0
    fig = plots.plot_persistence(report, noise_multiple=2.0)
    ax = fig.axes[0]
    c_lines = [line for line in ax.lines if line.get_label().startswith("2 $N_L$")]
    assert len(c_lines) == 1 and np.allclose(c_lines[0].get_xdata(), 2 * nl)
    right = ax.get_xlim()[1]
    full = plots.plot_persistence(report, full_range=True).axes[0].get_xlim()[1]
    assert full == pytest.approx(1.02 * report.persistence.eps[-1])
    if 8 * nl < report.persistence.eps[-1]:
        assert right == pytest.approx(max(4 * 2 * nl, 3 * report.persistence.eps[1]))
        assert "zoomed" in ax.get_title()
    # the two exact curves differ in line style and marker, so both show where they coincide
    lines = {line.get_label(): line for line in ax.lines}
    a, b = lines["exact: all maxima"], lines["exact: interior maxima"]
    assert (a.get_linestyle(), a.get_marker()) != (b.get_linestyle(), b.get_marker())
    assert ax.get_xlabel().startswith("perturbation size ($\\varepsilon$")
    with pytest.raises(ValueError, match="zoom"):
        plots.plot_persistence(report, zoom=0)


def test_every_shaded_colour_has_a_legend_entry(run):
    _, report = run
    ax = plots.plot_persistence(report).axes[0]
    labelled = {p.get_label() for p in ax.patches if not p.get_label().startswith("_")}
    fills = {tuple(np.round(p.get_facecolor(), 3)) for p in ax.patches}
    assert {"one interior maximum left (exact)", "one interior maximum left (ERM)"} >= labelled
    # the ERM band is hatched only: its face is transparent, so overlapping bands make no third colour
    erm = [p for p in ax.patches if p.get_hatch()]
    assert all(p.get_facecolor()[3] == 0 for p in erm)
    assert len({f for f in fills if f[3] > 0}) <= 1


def test_smoothed_values_stay_in_the_band_and_colour_the_map(run):
    _, report = run
    eps = 2 * report.noise.level
    j = plots.smoothed_values(report, eps)
    y = np.asarray(report.y)
    assert np.all(np.abs(j - y) <= eps + 1e-9)
    assert np.ptp(j) < np.ptp(y)  # smoothing removes the spread the noise adds
    np.testing.assert_array_equal(plots.smoothed_values(report, 0.0), y)
    fig = plots.plot_proximity_map(report, smoothed_eps=eps)
    colours = np.sort(fig.axes[0].collections[0].get_array())
    np.testing.assert_allclose(colours, np.sort(j))
    assert fig.axes[1].get_ylabel().startswith("smoothed objective (ERM")
    with pytest.raises(ValueError, match="smoothed_eps"):
        plots.smoothed_values(report, -1.0)


def test_cliff_plot_with_smoothed_values(report_with_projection):
    r = report_with_projection
    eps = 2 * r.noise.level
    ax = plots.plot_cliff(r, smoothed_eps=eps).axes[0]
    by_label = {c.get_label(): c for c in ax.collections}
    raw = by_label["evaluated values"].get_offsets()[:, 1]
    smooth = next(c for label, c in by_label.items() if label.startswith("smoothed values")).get_offsets()[:, 1]
    np.testing.assert_allclose(raw, r.y)
    np.testing.assert_allclose(smooth, plots.smoothed_values(r, eps))
    assert "barrier vector ($e^H$)" in ax.get_xlabel()


def _expanded_run():
    """A GA, a bounds expansion (a new GA told the earlier points as prior data) and a stage's records."""
    f = bimodal(1)
    first = TAOptimizer([(-1, 0.5), (-1, 0.5)], population_size=12, seed=2, stop_rules=[MaxGenerations(4)],
                          follow_up=False)
    while not first.stop():
        batch = first.ask()
        first.tell(batch, [f(c.x) for c in batch])
    X, y = first.archive.evaluated_arrays()
    second = TAOptimizer([(-1, 1), (-1, 1)], population_size=12, seed=3, stop_rules=[MaxGenerations(3)],
                          follow_up=False)
    second.tell_prior(X, list(y), source="previous-box")
    while not second.stop():
        batch = second.ask()
        second.tell(batch, [f(c.x) for c in batch])
    ids = second.archive.add_candidates([[0.4, 0.4], [0.41, 0.4]], generation=-1, source="gradient-ascent")
    second.archive.mark_asked(ids)
    for i in ids:
        second.archive.set_value(i, 0.9)
    return first, second


def test_history_plot_marks_the_phases_and_the_expansion():
    first, second = _expanded_run()
    ax = plots.plot_history(second.archive).axes[0]
    spans = [p for p in ax.patches]
    labels = [p.get_label() for p in spans if not p.get_label().startswith("_")]
    assert labels == ["GA before the bounds expansion", "GA in the expanded bounds", "stage: gradient ascent"]
    n_prior = first.archive.n_evaluated
    expansion = [line for line in ax.lines if line.get_label() == "bounds expanded"]
    assert len(expansion) == 1 and expansion[0].get_xdata()[0] == pytest.approx(n_prior + 0.5)
    # each phase spans its own evaluations, in order of results
    assert spans[0].get_x() == pytest.approx(0.5)
    n_ga = second.archive.n_evaluated - n_prior - 2
    widths = [p.get_width() for p in spans]
    np.testing.assert_allclose(widths, [n_prior, n_ga, 2])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert set(labels) <= set(legend) and "bounds expanded" in legend
    # a sequence of values has no phases
    assert not plots.plot_history([1.0, 2.0, 3.0]).axes[0].patches


def test_diagnostics_show_every_generation_across_an_expansion(tmp_path):
    first, second = _expanded_run()
    rows = list(first.history) + list(second.history)
    fig = plots.plot_diagnostics(rows, path=tmp_path / "d.png")
    check_png(tmp_path / "d.png")
    best_axis = fig.axes[0]
    x = next(line for line in best_axis.lines if line.get_label() == "best value").get_xdata()
    assert len(x) == len(rows) == len(first.history) + len(second.history)
    assert np.all(np.diff(x) > 0)  # one place per generation of the whole run
    phase = [line for line in best_axis.lines if line.get_label() == "new GA phase (bounds expanded)"]
    assert len(phase) == 1 and phase[0].get_xdata()[0] == pytest.approx(x[len(first.history)] - 0.5)
    assert "whole run" in fig.axes[2].get_xlabel()
    assert "noise level ($N_L$)" in fig.axes[1].get_ylabel()
    # from an archive: all of its history rows
    from_archive = plots.plot_diagnostics(second.archive)
    x2 = next(line for line in from_archive.axes[0].lines if line.get_label() == "best value").get_xdata()
    assert len(x2) == len(second.archive.history())
