"""Domain randomization: drawn per reset from np_random, reproducible by seed, reported, and really applied."""

import gymnasium as gym
import numpy as np
import pytest

from puma_env.episodes.disturbance import paper_disturbance

RANGES = {"payload": (0.5, 2.5), "mass_scale": (0.8, 1.2), "friction_scale": (0.5, 1.5),
          "disturbance_scale": (0.5, 1.5), "disturbance_phase": (0.0, 2.0)}
SHORT = {"duration": 0.05, "disturbance": True, "action_mode": "residual"}


def _run(env, seed):
    obs, info = env.reset(seed=seed)
    observations = [obs]
    for _ in range(5):
        obs, *_ = env.step(np.full(6, 0.1, np.float32))
        observations.append(obs)
    return info, np.array(observations)


def _episode(env, seed):
    info, trace = _run(env, seed)
    return {name: info[name] for name in RANGES}, trace


def test_draws_are_reproducible_by_seed_inside_their_ranges_and_reported_in_info():
    env = gym.make("Puma560Track-v0", randomize=RANGES, **SHORT)
    drawn, trace = _episode(env, 3)
    again, trace_again = _episode(env, 3)
    other, _ = _episode(env, 4)
    assert drawn == again
    np.testing.assert_array_equal(trace, trace_again)
    assert all(drawn[k] != other[k] for k in RANGES)
    for name, (lo, hi) in RANGES.items():
        assert lo <= drawn[name] <= hi
    follow_up, _ = _episode(env, None)
    assert follow_up != drawn, "each reset draws anew"


def test_a_drawn_arm_runs_exactly_as_an_env_built_with_the_drawn_values():
    env = gym.make("Puma560Track-v0", randomize=RANGES, **SHORT)
    drawn, trace = _episode(env, 11)
    a, phi = drawn["disturbance_scale"], drawn["disturbance_phase"]
    fixed = gym.make("Puma560Track-v0", payload=drawn["payload"], mass_scale=drawn["mass_scale"],
                     friction_scale=drawn["friction_scale"],
                     **{**SHORT, "disturbance": lambda t: a * paper_disturbance(t + phi)})
    np.testing.assert_allclose(trace, _run(fixed, 11)[1], rtol=1e-12, atol=1e-12)
    nominal = gym.make("Puma560Track-v0", **SHORT)
    assert np.abs(trace - _run(nominal, 11)[1]).max() > 1e-6, "the draw changes the episode"


def test_off_by_default_and_bad_ranges_are_named():
    env = gym.make("Puma560Track-v0", duration=0.05)
    _, info = env.reset(seed=0)
    assert not set(RANGES) & set(info)
    with pytest.raises(ValueError, match="unknown parameters gravity"):
        gym.make("Puma560Track-v0", randomize={"gravity": (0, 1)})
    with pytest.raises(ValueError, match=r"randomize\['payload'\] must lie at or above 0 kg, got \(-0.5, 2.5\)"):
        gym.make("Puma560Track-v0", randomize={"payload": (-0.5, 2.5)})
    with pytest.raises(ValueError, match=r"randomize\['mass_scale'\] must lie above 0"):
        gym.make("Puma560Track-v0", randomize={"mass_scale": (0.0, 1.2)})
    with pytest.raises(ValueError, match="low <= high"):
        gym.make("Puma560Track-v0", randomize={"mass_scale": (1.2, 0.8)})
    with pytest.raises(ValueError, match="need a disturbance"):
        gym.make("Puma560Track-v0", randomize={"disturbance_scale": (0.5, 1.5)})


def test_hardware_preset_randomizes_through_the_servo():
    env = gym.make("Puma560Track-v0", preset="hardware", randomize=RANGES, **SHORT)
    drawn, trace = _episode(env, 2)
    again, trace_again = _episode(env, 2)
    assert drawn == again
    np.testing.assert_array_equal(trace, trace_again)


@pytest.mark.parametrize("preset", ["paper", "hardware"])
def test_a_payload_drawn_from_a_range_that_starts_at_0_kg_is_no_mass_at_0_kg(preset):
    """A payload range from 0 builds the payload's body in every arm, so that all arms have the same sizes; at
    0 kg that body must weigh nothing: the episode is the nominal arm's, which has no such body."""
    options = {**SHORT, "preset": preset}
    zero = gym.make("Puma560Track-v0", randomize={"payload": (0.0, 0.0)}, **options)
    info, trace = _run(zero, 5)
    assert info["payload"] == 0.0
    nominal = gym.make("Puma560Track-v0", **options)
    assert zero.unwrapped.batch.models[0].nbody == nominal.unwrapped.batch.model.nbody + 1
    np.testing.assert_allclose(trace, _run(nominal, 5)[1], rtol=1e-12, atol=1e-12)
    drawn = gym.make("Puma560Track-v0", randomize={"payload": (0.0, 2.5)}, **options)
    masses = [_run(drawn, seed)[0]["payload"] for seed in range(4)]
    assert all(0.0 <= m <= 2.5 for m in masses) and len(set(masses)) == 4


def test_the_named_model_error_set_and_the_command_line_form():
    from puma_env.episodes.randomization import MODEL_ERROR, parse_randomize

    assert parse_randomize("model-error") == MODEL_ERROR
    assert MODEL_ERROR["payload"] == (0.0, 2.5), "up to the PUMA 560's rated payload"
    assert MODEL_ERROR["mass_scale"] == MODEL_ERROR["friction_scale"] == (0.8, 1.2)
    assert parse_randomize("payload=0:2.5, disturbance_phase=-1:1") == {"payload": (0.0, 2.5),
                                                                        "disturbance_phase": (-1.0, 1.0)}
    for bad, named in (("payload=1", "'payload=1'"), ("gravity=0:1", "gravity"), ("payload=-1:1", "-1.0")):
        with pytest.raises(ValueError, match=named):
            parse_randomize(bad)
