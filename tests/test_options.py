"""Episode options are values: a preset is resolved once and for good, and no default can be changed in place."""

import dataclasses

import numpy as np
import pytest

from puma_env.episodes import presets, trajectories
from puma_env.episodes.engine import Episode
from puma_env.episodes.setup import EpisodeOptions


@pytest.mark.parametrize(("start", "changed"), [("paper", "hardware"), ("hardware", "paper")])
def test_replacing_the_preset_of_resolved_options_is_refused(start, changed):
    options = EpisodeOptions(preset=start, duration=0.05)
    with pytest.raises(ValueError, match=f"preset={changed!r}.*keywords"):
        dataclasses.replace(options, preset=changed)
    with pytest.raises(ValueError, match="keywords"):
        Episode(options, preset=changed)


def test_replacing_other_options_keeps_the_preset_and_its_values():
    hardware = EpisodeOptions(preset="hardware", duration=0.05)
    shorter = dataclasses.replace(hardware, duration=0.02, encoder_quantization=False)
    assert shorter.preset == "hardware" and shorter.control_delay and not shorter.encoder_quantization
    assert shorter.ms_bound == presets.MS_BOUND


def test_no_default_array_can_be_written():
    first, second = EpisodeOptions(), EpisodeOptions(preset="hardware")
    arrays = [trajectories.DEFAULT_ROTATION, presets.AMPLIFIER_CURRENT_LIMIT, first.rotation, first.initial_q,
              second.rotation, second.current_limit]
    for array in arrays:
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    np.testing.assert_array_equal(first.rotation, trajectories.tool_rotation(0.0, -np.pi / 4))


def test_an_array_given_to_the_options_is_copied_not_shared():
    start = np.full(6, 0.1)
    options = EpisodeOptions(initial_q=start)
    start[:] = 0.2
    np.testing.assert_array_equal(options.initial_q, np.full(6, 0.1))
