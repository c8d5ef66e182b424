"""One plant: the simulated arm is the sampled-data physics its loop model, margins and Ms bound describe.

* The loop model (`robustness`: the coupled arm at qn from its inertia, gravity and the paper's motors,
  sampled exactly) against the simulator's own stepping linearized (`linearization`): the same loops.
* Episodes on the linear arm (Coulomb friction, the amplifier's limits and quantization off): raising one
  joint's gains, the episode turns unstable within 2% of the range of the model's gain margins at the path's
  own poses: the margin at qn on joints 4-6, which the path does not move.
* The physics converged: one "RK4-forward" step per sample against 16 Euler substeps of a quarter of the
  step, MuJoCo's own stepping, on the boundary.
* The legacy stepping (one MuJoCo Euler step with actearly, the releases before) is still an option.
"""

import numpy as np
import pytest

from puma_env.episodes import robustness
from puma_env.episodes.analysis import analyze
from puma_env.episodes.boundary import LINEAR, episode_boundary, fast_mode_grows
from puma_env.episodes.engine import Episode
from puma_env.episodes.gains import tuned_gains
from puma_env.episodes.linearization import simulated_plant
from puma_env.episodes.presets import PRESET_OPTIONS
from puma_env.model.options import LEGACY_STEPPING, ModelOptions


def _structure(preset):
    o = PRESET_OPTIONS[preset]
    return 1e-3, bool(o["control_delay"]), o["derivative_filter"]


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_the_loop_model_is_the_simulators_own_linearization(preset):
    """Per joint, Ms and the gain margin of the model's coupled loop and of the simulated arm's (its stepping
    differentiated over one sample) agree to 1e-3: the model and the simulator are one plant."""
    gains = tuned_gains(preset)
    structure = _structure(preset)
    model, simulated = robustness.sampled_plant(1e-3), simulated_plant(ModelOptions())
    np.testing.assert_allclose(robustness.max_sensitivity(gains, *structure, simulated),
                               robustness.max_sensitivity(gains, *structure, model), rtol=1e-3)
    for joint in range(6):
        assert robustness.stability_factor(gains, joint, True, *structure, simulated) == pytest.approx(
            robustness.stability_factor(gains, joint, True, *structure, model), rel=1e-3)


@pytest.mark.parametrize("preset", ["hardware", "paper"])
def test_analyzes_model_mismatch_is_below_2_percent_and_2_degrees(preset):
    document = analyze(tuned_gains(preset), "circle", duration=0.2, preset=preset, ms_bound=None).to_json()
    assert document["model_mismatch"]["gain"] < 0.02
    assert document["model_mismatch"]["phase_deg"] < 2.0


def _margin(preset, gains, joint, pose=None):
    plant = None if pose is None else robustness.loop_plant(pose=tuple(pose))
    return robustness.stability_factor(gains, joint, True, *_structure(preset), plant)


def _path_margins(preset, gains, joint):
    """The model's gain margin of the joint at sixteen poses along the circle."""
    with Episode(trajectory="circle", preset=preset, **LINEAR) as episode:
        poses = episode.reference.q[:: len(episode.reference.q) // 16]
    return np.array([_margin(preset, gains, joint, pose) for pose in poses])


@pytest.mark.parametrize(("preset", "joint"), [(p, j) for p in ("hardware", "paper") for j in range(6)])
def test_the_episode_turns_unstable_where_the_loop_model_says(preset, joint):
    """Raising one joint's gains, the episode's fast mode decays at 0.98 times the least of the model's gain
    margins along the path and grows at 1.02 times the largest. On joints 4-6, whose loops the path does not
    change, that is the 2% bracket about the margin at qn; joints 1 and 2 see their inertia move along the
    circle, and joint 3 sees joint 2's through the coupling."""
    gains = tuned_gains(preset)
    margins = _path_margins(preset, gains, joint)
    if joint >= 3:
        np.testing.assert_allclose(margins, _margin(preset, gains, joint), rtol=1e-3)
    assert not fast_mode_grows(preset, robustness.scaled_loop(gains, joint, 0.98 * margins.min())[0], joint, 2.0,
                                **LINEAR)
    assert fast_mode_grows(preset, robustness.scaled_loop(gains, joint, 1.02 * margins.max())[0], joint, 2.0, **LINEAR)


def test_one_rk4_forward_step_is_the_converged_physics():
    """The boundary of 16 MuJoCo Euler substeps lies 0.5-2% below the loop model's on the hardware preset's joint
    3 (Euler's first-order error); one RK4-forward step per sample lies on it (1e-3)."""
    gains, structure = tuned_gains("hardware"), _structure("hardware")
    model = _margin("hardware", gains, 2)
    euler = robustness.stability_factor(gains, 2, True, *structure,
                                        simulated_plant(ModelOptions(substeps=16, integrator="Euler")))
    runge_kutta = robustness.stability_factor(gains, 2, True, *structure, simulated_plant(ModelOptions()))
    assert 0.98 * model < euler < 0.995 * model
    assert runge_kutta == pytest.approx(model, rel=1e-3)


def test_the_legacy_stepping_stays_an_option_and_differs():
    """LEGACY_STEPPING (one Euler step with actearly: the releases before the converged plant) runs, and its
    boundary on hardware joint 3 lies about 30% above the model's, as measured before the change."""
    gains, structure = tuned_gains("hardware"), _structure("hardware")
    legacy = robustness.stability_factor(gains, 2, True, *structure, simulated_plant(ModelOptions(**LEGACY_STEPPING)))
    assert legacy == pytest.approx(1.30 * _margin("hardware", gains, 2), rel=0.03)
    with Episode(trajectory="circle", duration=0.2, **LEGACY_STEPPING) as old, Episode(trajectory="circle",
                                                                                       duration=0.2) as new:
        assert old.run(tuned_gains()).itse[0] != new.run(tuned_gains()).itse[0]


def test_the_bisected_boundary_of_a_wrist_joint_is_the_models_margin():
    """`episode_boundary` on the linear arm, joint 4 of the hardware preset (its loop does not move along the
    path): the bisected factor lies within 2% of the model's margin; an empty bracket and an unknown criterion
    are refused by name."""
    gains = tuned_gains("hardware")
    margin = _margin("hardware", gains, 3)
    found = episode_boundary("hardware", gains, 3, 0.8 * margin, 1.25 * margin, 1.0, "fast-mode", 1e-2, **LINEAR)
    assert found == pytest.approx(margin, rel=0.02)
    with pytest.raises(ValueError, match=r"joint 4: the bracket \[0.1, 0.2\] holds no boundary"):
        episode_boundary("hardware", gains, 3, 0.1, 0.2, 0.5, "fast-mode", **LINEAR)
    with pytest.raises(ValueError, match="criterion must be one of fast-mode, itse, fast-energy, got 'growth'"):
        episode_boundary("hardware", gains, 3, 0.1, 0.2, 0.5, "growth", **LINEAR)
