"""The whole run driven by a plain ask/tell loop: GA, stage, confirmation, final answer."""

import numpy as np
import pytest

import tao_opt
from tao_opt.loop import result_of
from tao_opt import TAOptimizer
from tao_opt.candidate import BestPoint
from tao_opt.monitor import TopologyMonitor
from tao_opt.pipeline import CONFIRM_REPEATS, MODEL_REPEATS, ExpandBounds, Phase
from tao_opt.stopping import MaxGenerations, StopDecision, StopReason
from tao_opt.stopping.defaults import default_stop_rules
from tao_opt.stopping.topology import TopologyConvergence

PEAKS = np.array([[-0.6, -0.5], [0.5, 0.6], [0.6, -0.5]])
HEIGHTS = (1.0, 0.9, 0.8)


def unimodal(x):
    return float(1.0 - np.sum((np.asarray(x) - 0.3) ** 2))


def three_peaks(x):
    return float(max(h * np.exp(-np.sum((np.asarray(x) - p) ** 2) / 0.05) for p, h in zip(PEAKS, HEIGHTS)))


def boundary(x):
    return float(x[0] + 0.5 * x[1] - 0.2 * x[1] ** 2)  # maximum at the corner (1, 1) of the box, 1.3


def stall_rules():
    """The default stop rules with the topology rule deciding on the count and the stall of the best value."""
    return [TopologyConvergence(basin=False, stall=True)] + [r for r in default_stop_rules()
                                                              if not isinstance(r, TopologyConvergence)]


def readme_loop(opt, f):
    """The README's loop, exactly."""
    while not opt.stop():
        for c in opt.ask():
            opt.tell(c, f(c.x))
    return opt.best, opt.stop().reasons


def test_readme_loop_unimodal_ends_with_a_gradient_ascent():
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000)
    best, reasons = readme_loop(opt, unimodal)
    rules = [r.rule for r in reasons]
    assert rules[0] == "topology-convergence" and rules[-1] == "final-answer"
    assert opt.phase == Phase.DONE and opt.n_evaluations <= 2000
    assert [r.figures["phase"] for r in reasons][:1] == ["ga"] and "stage" in {r.figures["phase"] for r in reasons}
    assert np.allclose(best.x, 0.3, atol=1e-3) and best.value > 1 - 1e-6
    assert opt.ask() == [] and opt.stop()  # done is done


def test_readme_loop_three_peaks_hands_over_to_multistart():
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000)
    best, reasons = readme_loop(opt, three_peaks)
    rules = [r.rule for r in reasons]
    assert rules[0] == "few-maxima-convergence" and rules[-1] == "final-answer"
    assert opt.n_evaluations < 1000  # it used to run past 3,000
    sources = {r.source for r in opt.archive.records()}
    assert "multistart-gradient-ascent" in sources
    assert np.allclose(best.x, PEAKS[0], atol=0.01) and best.value > 0.999


def test_readme_loop_boundary_optimum_recommends_expanding():
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000)
    best, reasons = readme_loop(opt, boundary)
    rules = [r.rule for r in reasons]
    # deferred while the best point is short of the face (before 0016 the run ended there, at 1.29688);
    # on the box: the advice, one ridgeline to the face, which hands back (the best point is on it
    # already), deferred again (before 0017 the run ended here, 6.6e-6 below the corner), and the GA
    # runs until its elite reaches the tolerance at the corner
    assert rules == ["expand-bounds-deferred", "boundary-convergence", "expand-bounds", "hand-back",
                     "expand-bounds-deferred", "resolution-reached", "final-answer"]
    assert "recommend only" in reasons[rules.index("expand-bounds")].message
    assert "not on the bounds yet" in reasons[0].message and "gained nothing by N_L" in reasons[4].message
    assert np.allclose(best.x, 1.0, atol=1e-8) and best.value > 1.3 - 1e-8
    result = result_of(opt)
    assert result.status == 3 and not result.success


def test_fixed_box_a_ridgeline_carries_the_best_point_to_the_face():
    # before 0017 this run ended on the advice with the best point at (0.99915, 0.946), value 1.2932; the
    # same GA to the budget of 2,000 ends within 1e-8 of the corner (1, 1)
    opt = TAOptimizer([(-1, 1)] * 2, seed=10, max_evaluations=2000)
    best, reasons = readme_loop(opt, boundary)
    rules = [r.rule for r in reasons]
    assert rules == ["boundary-convergence", "expand-bounds", "at-bounds", "final-answer"]
    assert "recommend only" in reasons[1].message and "ridgeline" in reasons[1].message
    assert np.allclose(best.x, 1.0) and best.value == pytest.approx(1.3, abs=1e-12) and opt.n_evaluations < 500


def test_steady_state_noise_free_corner_optimum_stops_at_the_tolerance():
    # the steady-state GA collapses its elite onto the corner: the data is a plateau at the analysis's
    # resolution (no maximum, verdict continue-ga). Before ResolutionConvergence it ran to its budget of 2,000
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000, mode="steady-state")
    best, reasons = readme_loop(opt, boundary)
    rules = [r.rule for r in reasons]
    assert rules == ["resolution-reached", "final-answer"]
    assert opt.n_evaluations < 1200 and best.value > 1.3 - 1e-8 and np.allclose(best.x, 1.0, atol=1e-8)
    assert "noise-free" in reasons[0].message and reasons[0].figures["elite_spread"] <= 10 * reasons[0].figures[
        "noise_level"]


def test_expand_bounds_on_lets_the_library_widen_the_box():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=30, seed=1, max_evaluations=1200,
                      expand_bounds=ExpandBounds(factor=0.5, max_expansions=2))

    def f(x):  # maximum at (2.4, 0.5), outside the box
        return float(-np.sum((np.asarray(x) - [2.4, 0.5]) ** 2))

    best, reasons = readme_loop(opt, f)
    expansions = [r for r in reasons if r.rule == "expand-bounds" and "expansion" in r.figures]
    assert len(expansions) == 2 and opt.space.upper[0] == pytest.approx(3.0)
    assert opt.archive.space.upper[0] == 1.0  # the archive keeps the box it was created with
    assert best.x[0] > 2.0 and best.value > -0.1  # beyond the original box
    assert opt.n_evaluations <= 1200


def test_max_evaluations_is_never_exceeded_and_the_last_generation_is_completed():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=20, seed=2, max_evaluations=50, monitor=None,
                      stop_rules=[MaxGenerations(100)])
    sizes = []
    while not opt.stop():
        batch = opt.ask()
        sizes.append(len(batch))
        opt.tell(batch, [unimodal(c.x) for c in batch])
    assert opt.n_evaluations == 50 and sizes == [20, 20, 10]
    assert len(opt.history) == 3 and opt.history[-1]["n_points"] == 50
    assert opt.stop().rules == ["max-evaluations", "final-answer"]
    assert result_of(opt).status == 1


class FakeStage:
    """A stage that asks ``n`` points near ``x`` and then says ``rule``."""

    name = "fake"

    def __init__(self, archive, space, x, n, rule, value_of_best=None):
        self.archive, self.space, self.x, self.left, self.rule = archive, space, np.asarray(x, float), n, rule
        self._out = {}
        self.n_evaluations = 0
        self.value_of_best = value_of_best

    def owns(self, i):
        return i in self._out

    @property
    def pending(self):
        return [c for c in self._out.values()]

    def ask(self, n=None):
        if self.left <= 0 or self._out:
            return []
        k = self.left if n is None else min(n, self.left)
        xs = self.space.clip(self.x + 0.001 * np.arange(1, k + 1)[:, None])
        ids = self.archive.add_candidates(xs, 0, source="gradient-ascent")
        self.archive.mark_asked(ids)
        out = [tao_opt.Candidate(i, self.archive.record(i).x, 0) for i in ids]
        self._out.update((c.id, c) for c in out)
        self.left -= k
        return out

    def tell(self, c, v):
        self._out.pop(c)
        self.archive.set_value(c, v)
        self.n_evaluations += 1

    def tell_failure(self, c, reason):
        self._out.pop(c)
        self.archive.set_failed(c, reason)
        self.n_evaluations += 1

    def stop(self):
        if self.left > 0 or self._out:
            return StopDecision(())
        return StopDecision((StopReason(self.rule, f"fake stage says {self.rule}", {}),))

    @property
    def best(self):
        r = self.archive.records(source="gradient-ascent", status="evaluated")[-1]
        return BestPoint(r.x, r.value if self.value_of_best is None else self.value_of_best, 1, r.id)


def test_a_stage_that_hands_back_sends_the_run_back_to_the_ga(monkeypatch):
    built = []

    def fake_build(spec, *, archive, space, maximize):
        built.append(spec)
        rule = "hand-back" if len(built) == 1 else "converged"
        return FakeStage(archive, space, spec["starts"][0], 5, rule)

    monkeypatch.setattr(tao_opt.pipeline, "build_stage", fake_build)
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000)
    phases = []
    while not opt.stop():
        phases.append(opt.phase.value)
        generation = opt.generation
        for c in opt.ask():
            opt.tell(c, unimodal(c.x))
    rules = [r.rule for r in opt.stop().reasons]
    assert len(built) == 2 and rules.count("hand-back") == 1
    # back in the GA after the hand-back, for at least one more generation before the second stage
    first_stage = phases.index("stage")
    assert "ga" in phases[first_stage:] and generation > 0
    assert len(opt.archive.records(source="gradient-ascent")) == 10  # both stages' evaluations stay
    gen_after = [r for r in opt.archive.records(source="ga") if r.id > built[0]["first_id"]]
    assert gen_after, "the GA continued after the hand-back"


def test_final_answer_confirms_a_close_call_and_is_never_worse_than_the_ga(monkeypatch):
    rng = np.random.default_rng(0)

    def noisy(x):
        return unimodal(x) + 0.02 * rng.standard_normal()

    def fake_build(spec, *, archive, space, maximize):
        # a stage whose "best" claims a value just above the incumbent's: a close call that needs confirming
        inc = spec["incumbent"]
        return FakeStage(archive, space, np.asarray(spec["starts"][0]) + 0.3, 3, "converged",
                         value_of_best=inc["value"] + 1e-4)

    monkeypatch.setattr(tao_opt.pipeline, "build_stage", fake_build)
    # the GA phase ends on an explicit rule (the count and the stall of the best value), so that this test of the
    # confirmation does not hang on the default rule's evidence test (tests/test_validation_topology.py tests that)
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000, stop_rules=stall_rules())
    readme_loop(opt, noisy)
    assert opt.stop().rules[0] == "topology-convergence"
    confirm = opt.archive.records(source="confirm")
    confirmed = next(r for r in opt.stop().reasons if r.rule == "confirmed")
    model = confirmed.figures["model"] is not None  # the quadratic model's maximum, evaluated beside them (0022)
    assert len(confirm) == 2 * CONFIRM_REPEATS + MODEL_REPEATS * model and all(r.status == "evaluated" for r in confirm)
    assert "confirm" in [r.figures["phase"] for r in opt.stop().reasons]
    # the stage's point is 0.3 off in each coordinate (true value 0.82 or less); it loses, to the GA's incumbent
    # or to the model's maximum
    assert confirmed.figures["winner"] in ("ga", "model") and unimodal(opt.best.x) > 0.95
    assert np.allclose(opt.best.x, confirm[0].x if confirmed.figures["winner"] == "ga" else confirm[-1].x)


class ReplicateMonitor(TopologyMonitor):
    """The monitor asking for the incumbent to be evaluated again after every generation."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.requests = 0

    def diagnose(self, X, y, **kw):
        row = dict(super().diagnose(X, y, **kw))
        best = int(np.argmax(y))
        row["replicate_x"] = [list(map(float, X[best])), list(map(float, X[best]))]
        self.requests += 1
        return row


def test_replicate_requests_are_handed_out_first_and_leave_the_ga_alone():
    # the reference run asks for no replicates of its own (the default monitor would ask for some)
    plain = TAOptimizer([(-1, 1)] * 2, population_size=10, seed=4, stop_rules=[MaxGenerations(4)], follow_up=False,
                        monitor=TopologyMonitor(replicate_budget=0))
    readme_loop(plain, unimodal)
    opt = TAOptimizer([(-1, 1)] * 2, population_size=10, seed=4, stop_rules=[MaxGenerations(4)], follow_up=False,
                      monitor=ReplicateMonitor())
    first_of_generation = {}
    while not opt.stop():
        batch = opt.ask()
        if batch:
            first_of_generation.setdefault(batch[0].generation, opt.archive.record(batch[0].id).source)
        opt.tell(batch, [unimodal(c.x) for c in batch])
    reps = opt.archive.records(source="replicate")
    assert len(reps) == 2 * 3  # two per request, after generations 0, 1, 2 (none after the last)
    assert all(r.status == "evaluated" and r.ask_time is not None for r in reps)
    assert first_of_generation == {0: "ga", 1: "replicate", 2: "replicate", 3: "replicate"}
    ga = np.array([r.x for r in opt.archive.records(source="ga")])
    assert np.array_equal(ga, np.array([r.x for r in plain.archive.records(source="ga")]))  # same GA stream
    assert opt.n_evaluations == plain.n_evaluations + 6


def test_replicates_never_pass_the_budget():
    opt = TAOptimizer([(-1, 1)] * 2, population_size=10, seed=4, stop_rules=[MaxGenerations(50)],
                      monitor=ReplicateMonitor(), max_evaluations=21)
    readme_loop(opt, unimodal)
    assert opt.n_evaluations == 21
    asked = [r.source for r in opt.archive.records() if r.ask_time is not None]
    assert asked[10:12] == ["replicate", "replicate"] and len(asked) == 21


@pytest.mark.parametrize("seed", [1, 2, 7, 3, 9])
def test_maximize_noisy_hill_final_value_within_two_noise_levels(seed):
    """Seeds 1, 2, 7 stop on topology (below 250 evaluations), seeds 3, 9 end on the budget: both ways the
    answer is within 2 N_L (largest loss 0.012 < 0.045). The ten-seed rate (target >= 9 of 10) is
    benchmarks/bench_noisy_hill.py."""
    sd = 0.02
    nl = 2 * sd / np.sqrt(np.pi)
    rng = np.random.default_rng(1000 + seed)

    def f(x):
        return float(np.exp(-np.sum((np.asarray(x) - 0.2) ** 2) / 0.5) + rng.normal(0, sd))

    result = tao_opt.maximize(f, [(-1, 1)] * 3, seed=seed, progress=False, max_evaluations=600, population_size=30)
    true = float(np.exp(-np.sum((result.x - 0.2) ** 2) / 0.5))
    assert 1.0 - true < 2 * nl, (1.0 - true, 2 * nl)
    assert result.nfev <= 600 and result.fun == result.value and result.nfev == result.n_evaluations
    assert result.phases[0] == "ga" and result.phases[-1] == "done"


def test_steady_state_with_candidates_always_out_still_reaches_the_stage():
    """An asynchronous driver keeps candidates out; when the GA is done, no new GA candidate goes out,
    the last results come in, and the stage starts."""
    rng = np.random.default_rng(0)
    # the GA ends on the count and the stall of the best value (see the confirmation test above)
    opt = TAOptimizer([(-1, 1)] * 2, population_size=20, seed=3, mode="steady-state", max_evaluations=1500,
                      stop_rules=stall_rules())
    out = list(opt.ask(4))
    most_out = 0
    while not opt.stop():
        c = out.pop(0)
        opt.tell(c, unimodal(c.x) + 0.01 * rng.standard_normal())
        if len(out) < 4:
            out += opt.ask(4 - len(out))
        most_out = max(most_out, len(out))
    phases = [r.figures["phase"] for r in opt.stop().reasons]
    assert opt.stop().rules[0] == "topology-convergence"
    assert phases[0] == "ga" and "stage" in phases and opt.n_evaluations < 400 and most_out == 4
    assert np.allclose(opt.best.x, 0.3, atol=0.05)


def _noisy_corner(seed):
    rng = np.random.default_rng(seed + 99)
    return lambda x: boundary(x) + 0.01 * float(rng.standard_normal())


def test_a_limit_rule_is_never_deferred_on_the_box():
    # before, once the face ridgeline had handed back, every GA stop was deferred: MaxGenerations(100) ran
    # to generation 165, and a broken evaluator's FailureStreak was deferred too
    rules = [r for r in default_stop_rules() if not isinstance(r, MaxGenerations)] + [MaxGenerations(25)]
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, stop_rules=rules)  # no budget
    best, reasons = readme_loop(opt, _noisy_corner(1))
    rules_seen = [r.rule for r in reasons]
    first_limit = rules_seen.index("max-generations")
    # the limit ends the GA at once (the last verdict's stage, if any, then finishes the run)
    assert "expand-bounds-deferred" in rules_seen[:first_limit]
    assert "expand-bounds-deferred" not in rules_seen[first_limit:] and rules_seen[-1] == "final-answer"
    assert opt.generation <= 26


def test_with_expand_bounds_the_used_up_expansions_end_the_run_as_before():
    # the face ridgeline and its deferrals are for a fixed box: with the expansions used up the run ends
    # on the advice (before the fix it was deferred to the budget of 2,000)
    opt = TAOptimizer([(-1, 1)] * 2, seed=1, max_evaluations=2000, expand_bounds=ExpandBounds(max_expansions=1))
    best, reasons = readme_loop(opt, _noisy_corner(1))
    rules_seen = [r.rule for r in reasons]
    assert "expand-bounds-deferred" not in rules_seen and rules_seen[-2:] == ["expand-bounds", "final-answer"]
    assert "allowed are used" in reasons[-2].message and opt.n_evaluations < 2000 and best.x[0] > 1.9
