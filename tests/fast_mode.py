"""Whether an episode's fast mode grows: the stability check the loop-model tests run on simulated episodes."""

import numpy as np

from puma_env.episodes.engine import Episode, trace

LINEAR = {"coulomb": False, "voltage_limit": None, "current_limit": None, "encoder_quantization": False,
          "ms_bound": None}
"""The switches that make the simulated arm linear about the path."""


def fast_mode_grows(preset, gains, joint, duration, **options):
    """Whether the joint's fast mode grows somewhere in a circle episode of the linear arm (`LINEAR`, with
    `options`): the second difference of its tracking error (a high-pass that the slow path and its tracking do
    not reach) carries more energy over some later eighth of the episode than over the second (the first holds
    the start's transient). A stable mode decays through every eighth; where the path's motion moves the
    boundary, an unstable one grows at least where it is beyond it."""
    with Episode(trajectory="circle", preset=preset, duration=duration, **LINEAR, **options) as episode:
        traced = trace(episode, gains)
    fast = np.diff(traced.q_ref[:, joint] - traced.q[:, joint], 2)
    if not np.all(np.isfinite(fast)):
        return True
    eighth = len(fast) // 8
    energy = np.array([np.sum(fast[k * eighth: (k + 1) * eighth] ** 2) for k in range(8)])
    return bool(np.any(energy[2:] > energy[1]))
