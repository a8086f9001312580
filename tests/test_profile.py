"""Analysis profiles (tao_opt.profile): the paper's settings behind one switch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tao_opt import analyze
from tao_opt.analysis import DEFAULT_TIE_TOL
from tao_opt.profile import PROFILES, AnalysisSettings, Profile, settings_for
from tao_opt.topology.erm import BETA_FACTOR, DEFAULT_MAX_ITER

from paper_1d import paper_data


def test_profiles_and_their_settings():
    assert PROFILES == ("default", "paper")
    d, p = settings_for("default"), settings_for(Profile.PAPER)
    assert settings_for() is d and settings_for(Profile.DEFAULT) is d
    assert (d.erm_step, d.erm_solver, d.erm_beta_factor, d.erm_max_iter) == ("normalized", "active-set",
                                                                           BETA_FACTOR, DEFAULT_MAX_ITER)
    assert d.tie_tol == DEFAULT_TIE_TOL and (d.noise_estimator, d.noise_scope) == ("corrected", "local")
    assert (p.erm_step, p.erm_solver, p.noise_estimator, p.maximality) == ("paper", "iterate", "close-pairs", "strict")
    assert p.noise_scope == "global"
    assert p.erm_beta_factor < d.erm_beta_factor and p.erm_max_iter > d.erm_max_iter
    assert p.erm_beta(2.0, 100) == pytest.approx(p.erm_beta_factor * 2.0 * 10)
    assert Profile("paper") is Profile.PAPER and Profile.PAPER == "paper"
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.erm_step = "paper"  # type: ignore[misc]
    assert isinstance(p, AnalysisSettings)


@pytest.mark.parametrize("bad", ["Paper", "", None, 3, ["paper"]])
def test_unknown_profile_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="profile must be one of"):
        settings_for(bad)
    with pytest.raises(ValueError, match="profile"):
        analyze(np.random.default_rng(0).random((10, 1)), np.arange(10.0), profile=bad)


def test_analyze_applies_the_profile_and_explicit_arguments_override_it():
    b, J = paper_data(1)
    kw = dict(bounds=[(-3, 3)], levels=10, compute_depth=False, compute_mds=False)
    default = analyze(b, J, **kw).persistence
    paper = analyze(b, J, profile="paper", **kw).persistence
    assert (default.profile, default.erm_step, default.erm_solver) == ("default", "normalized", "active-set")
    assert (paper.profile, paper.erm_step, paper.erm_solver, paper.erm_max_iter) == ("paper", "paper", "iterate",
                                                                                     100_000)
    s = settings_for("paper")
    assert paper.erm_beta == pytest.approx(s.erm_beta(J.max() - J.min(), J.size))
    assert not np.array_equal(paper.erm_interior + paper.erm_one_sided, default.erm_interior + default.erm_one_sided)
    mixed = analyze(b, J, profile=Profile.PAPER, erm_step="normalized", erm_solver="active-set", erm_beta=1e-3, **kw)
    m = mixed.persistence
    assert (m.profile, m.erm_step, m.erm_solver, m.erm_beta) == ("paper", "normalized", "active-set", 1e-3)
    assert np.array_equal(m.erm_interior, analyze(b, J, erm_beta=1e-3, **kw).persistence.erm_interior)
    explicit = analyze(b, J, erm_step="paper", erm_solver="iterate", erm_max_iter=100_000,
                       erm_beta=s.erm_beta(J.max() - J.min(), J.size), **kw).persistence
    assert np.array_equal(explicit.erm_interior, paper.erm_interior)
    assert np.array_equal(explicit.erm_one_sided, paper.erm_one_sided)


def test_paper_profile_uses_the_close_pair_noise_level():
    b, J = paper_data(2)
    report = analyze(b, J, bounds=[(-3, 3)], levels=0, profile="paper", compute_mds=False)
    assert report.noise.estimator == "close-pairs" and report.noise.level == report.noise.close_pair_level
    corrected = analyze(b, J, bounds=[(-3, 3)], levels=0, profile="paper", noise_estimator="corrected",
                        compute_mds=False)
    assert corrected.noise.estimator == "corrected"


def test_profile_reaches_the_monitor_the_optimizer_and_the_stoppers(tmp_path):
    from tao_opt import TAOptimizer
    from tao_opt.adapters.stoppers import TopologyStopper
    from tao_opt.monitor import TopologyMonitor

    rng = np.random.default_rng(3)
    X = rng.random((80, 2))
    X = np.vstack([X, X[:20] + 1e-4])
    y = -np.sum((X - 0.5) ** 2, axis=1) + 0.01 * rng.standard_normal(len(X))
    paper = TopologyMonitor(profile="paper")
    paper.diagnose(X, y, space=[(0, 1)] * 2, maximize=True, generation=1)
    assert paper.last_report.persistence.profile == "paper"
    assert paper.last_report.noise.estimator == "close-pairs" and paper.last_report.noise.method == "close pairs"
    default = TopologyMonitor()
    default.diagnose(X, y, space=[(0, 1)] * 2, maximize=True, generation=1)
    assert default.last_report.persistence.profile == "default" and default.last_report.noise.estimator == "corrected"
    opt = TAOptimizer([(0, 1)] * 2, seed=1, profile="paper", archive=tmp_path / "run.sqlite")
    assert opt.monitor.profile == "paper" and "default TopologyMonitor" in repr(TAOptimizer.__init__.__kwdefaults__["monitor"])
    opt.archive.close()
    with pytest.raises(ValueError, match="profile"):
        TAOptimizer([(0, 1)] * 2, seed=1, profile="default", archive=tmp_path / "run.sqlite")  # resumed with another profile
    with pytest.raises(ValueError, match="profile"):
        TAOptimizer([(0, 1)] * 2, profile="papers")
    with pytest.raises(ValueError, match="profile"):
        TAOptimizer([(0, 1)] * 2, profile="paper", monitor=TopologyMonitor())
    assert TopologyStopper([(0, 1)] * 2, profile="paper").monitor.profile == "paper"
    with pytest.raises(ValueError, match="profile"):
        TopologyMonitor(profile="x")
