"""`RoamVectorEnv`: N roam simulators batched in Rust, a ``gymnasium.vector.VectorEnv``.

Autoreset is same-step (``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``),
what roam's Rust ``VecEnv`` does: an env whose episode ends is reset inside the
same ``step``, its row of the returned observations is already the next episode's
first, and the observation the episode ended in is ``info["final_obs"][i]``
(mask ``info["_final_obs"]``), with ``info["final_info"]["outcome"]`` and
``info["episode"]`` (``r`` return, ``l`` length). Each ``step`` returns new numpy
arrays (one allocation per field), so arrays from earlier steps stay valid; the
GIL is released while Rust steps, on ``num_threads`` threads. ``reset(seed=...)``
takes one int (env i gets ``seed + i``) or Gymnasium's list of ``num_envs`` ints or
Nones.
"""

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from roam import _args
from roam._roam import VecEnv as _VecEnv


class RoamVectorEnv(VectorEnv):
    """``num_envs`` roam envs of ``kind``, configured like :class:`roam.env.RoamEnv`."""

    metadata = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": _args.RENDER_MODES,
        "render_fps": 10,
    }

    def __init__(self, num_envs: int = 1, kind: str = "nav", config=None, num_threads: int = 1,
                 render_mode=None, **overrides):
        self.render_mode = _args.render_mode(render_mode)
        self._batch = _VecEnv(kind, num_envs, _args.config_path(config), _args.overrides(overrides), num_threads)
        self.kind = kind
        self.num_envs = num_envs
        low, high = self._batch.observation_bounds()
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        low, high = self._batch.action_bounds()
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self._batch.dt))}

    def reset(self, *, seed=None, options=None):
        """``seed``: None, one int (env i gets ``seed + i``), or a list of
        ``num_envs`` ints or Nones (env i gets ``seed[i]``; None: its stream goes on)."""
        obs = self._batch.reset(seed)  # checks the seeds, with errors that name the problem
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
        return obs, {}

    def step(self, actions):
        # Everything, the info of ended episodes included, is built natively.
        return self._batch.step(actions)

    def render(self):
        if self.render_mode == "rgb_array":
            return tuple(self._batch.render_rgb(i) for i in range(self.num_envs))
        return None

    def env_config_toml(self) -> str:
        """The resolved ``[env]`` section: every key and the value these envs use."""
        return self._batch.env_config_toml()
