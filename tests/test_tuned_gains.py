"""The shipped tuned gains (`tuned_gains/<preset>.json`, and `<preset>-dob.json` tuned with the feedforward and the
disturbance observer) are what their files say they are."""

import json

import numpy as np
import pytest

from puma_env.episodes.gains import TUNED_GAINS_DIR, gain_bounds, load_gains, tuned_gains, tuned_gains_file
from puma_env.reproduction.tuning import evaluate_scenarios


@pytest.mark.parametrize("preset", ["paper", "hardware"])
def test_shipped_tuned_gains_score_the_itse_their_file_records(preset):
    """Each file records its gains' ITSE on the four scenarios when it was written; a change to the model or the
    episode that moves them, or a file refreshed without its scores, fails here (to 1e-6: the engine is
    deterministic on one machine, but on another the servo loop differs in the last bits, which the hardware
    preset's encoder quantization amplifies to about 1e-9, tests/test_servo_recorded.py).
    The gains lie inside the preset's box, and under the hardware preset they pass its Ms bound
    (a gain set beyond it would score inf)."""
    data = json.loads((TUNED_GAINS_DIR / f"{preset}.json").read_text())
    assert data["preset"] == preset
    gains = tuned_gains(preset)
    lower, upper = gain_bounds(preset=preset)
    assert np.all((lower <= gains) & (gains <= upper))
    scores = evaluate_scenarios(gains, preset=preset)
    assert set(data["itse"]) == set(scores)
    for name, score in scores.items():
        itse = float(score.itse[0])
        assert np.isfinite(itse)
        assert itse == pytest.approx(data["itse"][name], rel=1e-6), name


@pytest.mark.parametrize("preset", ["paper", "hardware"])
def test_the_observers_gain_set_scores_what_its_file_records_with_the_observer(preset):
    """The third gain set: tuned with the inverse-dynamics feedforward and the observer, scored with them as its
    file records, inside the box (and the hardware preset's Ms bound, with the observer in the loop model),
    loaded by 'tuned' for an episode with the observer; on butterfly+D it beats the preset's PID + FF by 4x."""
    data = json.loads(tuned_gains_file(preset, observer=True).read_text())
    assert (data["preset"], data["feedforward"]) == (preset, "inverse_dynamics")
    assert data["observer"].startswith("dob")
    gains = tuned_gains(preset, observer=True)
    np.testing.assert_array_equal(load_gains("tuned", preset, observer=data["observer"]), gains)
    np.testing.assert_array_equal(load_gains("tuned", preset), tuned_gains(preset))
    lower, upper = gain_bounds(preset=preset)
    assert np.all((lower <= gains) & (gains <= upper))
    scores = evaluate_scenarios(gains, preset=preset, feedforward="inverse_dynamics", observer=data["observer"])
    for name, score in scores.items():
        assert np.isfinite(score.itse[0]) and not score.violated[0], name
        assert float(score.itse[0]) == pytest.approx(data["itse"][name], rel=1e-6), name
    plain = evaluate_scenarios(tuned_gains(preset), preset=preset, feedforward="inverse_dynamics")["butterfly+D"]
    assert data["itse"]["butterfly+D"] < 0.25 * plain.itse[0]
