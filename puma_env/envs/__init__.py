"""Gymnasium views of the episodes, their rendering and training on them.

- `track`: `Puma560TrackEnv`, the `Puma560Track-v0` environment.
- `vector_env`: `Puma560TrackVectorEnv`, N arms stepped in one batched simulation.
- `render`: off-screen scene rendering with the desired path and the tool's trace, the path camera.
- `plane`: the path's plane in millimetres, whole and magnified, drawn beside the scene.
- `view`: one controller's frame: the scene under a heads-up line, over the plane panel.
- `video`: episodes to MP4, several controllers side by side.
- `sb3`: `Puma560SB3VecEnv`, Stable-Baselines3's `VecEnv` over the batched simulation (optional `rl` extra).
- `train`: Stable-Baselines3 training on it, with `hyperparams.json` (optional `rl` extra).
- `policy_files`, `saved_policy`: a trained policy's files (npz and JSON, nothing unpickled) and loading them.
"""

from puma_env.envs.track import Puma560TrackEnv
from puma_env.envs.vector_env import Puma560TrackVectorEnv

__all__ = ["Puma560TrackEnv", "Puma560TrackVectorEnv"]
