"""The rotor pipeline script (examples/rotor_bemt.py) end to end with a small budget."""

from __future__ import annotations

import json

import numpy as np
import pytest

import rotor_bemt
import rotor_model


def test_pipeline_small_budget_writes_results_and_improves_fm(tmp_path, capsys):
    out = tmp_path / "run"
    status = rotor_bemt.main(["--budget", "48", "--population", "12",
                              "--seed", "3", "--report-levels", "8", "--out", str(out)])
    text = capsys.readouterr().out
    assert status == 0
    assert "gen   0" in text and "gen   1" in text and "best FM" in text and "N_L" in text
    assert "stop reasons, every phase" in text and "[done] final-answer" in text
    assert "FM improvement over the baseline" in text and "check: FM improvement" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["baseline"]["thrust"] == pytest.approx(2.15, abs=0.01)
    # any twist found in the box beats the baseline by a clear margin (noise-free re-evaluation)
    assert 2.0 < summary["fm_improvement_percent"] < 12.0
    assert summary["n_evaluations"] == 48  # the budget covers every phase and is never exceeded
    assert (out / "archive.csv").read_text().count("\n") >= 48
    assert (out / "twist.png").stat().st_size > 1000


def test_pipeline_noise_off_without_plots(tmp_path, capsys):
    out = tmp_path / "quiet"
    status = rotor_bemt.main(["--budget", "36", "--population", "12",
                              "--noise", "0", "--report-levels", "4", "--no-plots",
                              "--out", str(out)])
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["noise"] == 0.0
    ga = summary["results"]["GA"]
    assert ga["noisy_value"] == pytest.approx(ga["figure_of_merit"], rel=1e-12)
    assert not (out / "twist.png").exists()


def test_validation_table_command(capsys):
    assert rotor_bemt.main(["--validate"]) == 0
    text = capsys.readouterr().out
    assert text.count("\n") >= 21 and "5943.3" in text and "max |error|" in text


def test_bad_options_are_refused(capsys):
    with pytest.raises(SystemExit):
        rotor_bemt.main(["--noise", "-1"])
    assert "--noise" in capsys.readouterr().err


class _Advice:
    def __init__(self, direction):
        self.direction = None if direction is None else np.asarray(direction, dtype=float)


def test_expanded_bounds_moves_the_faces_e_star_points_to():
    bounds = np.array([[0.0, 10.0], [0.0, 10.0], [0.0, 10.0], [0.0, 10.0]])
    new = rotor_bemt.expanded_bounds(bounds, _Advice([0.8, -0.5, 0.1, 0.2]), 5.0)
    np.testing.assert_allclose(new, [[0, 15], [-5, 10], [0, 10], [0, 10]])
    new = rotor_bemt.expanded_bounds(bounds, _Advice([0.2, 0.1, -0.25, 0.1]), 5.0)
    np.testing.assert_allclose(new, [[0, 10], [0, 10], [-5, 10], [0, 10]])
    new = rotor_bemt.expanded_bounds(bounds, _Advice(None), 4.0)
    np.testing.assert_allclose(new, [[-2, 12]] * 4)


def test_default_run_lets_the_library_expand_and_gains_at_least_8_percent(tmp_path, capsys):
    out = tmp_path / "default"
    assert rotor_bemt.main(["--no-plots", "--report-levels", "4", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fm_improvement_percent"] >= rotor_bemt.TARGET_GAIN_PERCENT
    # the library expands the box only when the data presses against it (design record 0012); on this
    # run the one-sided verdict is carried out by the ridgeline stage inside the box
    assert summary["expansions"] <= 1 and summary["n_evaluations"] <= 1200
    assert summary["reasons"][-1]["rule"] == "final-answer"
