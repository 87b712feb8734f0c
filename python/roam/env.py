"""`RoamEnv`: one roam simulator as a ``gymnasium.Env``.

Spaces are ``Box`` es with the true bounds of what the env can produce
(``roam_sim::bounds``, after the laser min-pooling of ``env.laser_bins``).
``reset(seed=s)`` reseeds the simulator's own stream (ChaCha8), so the same seed
and actions give the same episode; ``reset()`` continues the stream.
``terminated`` is a true terminal state (navigation: goal reached or collision;
tracking: too far off the path), ``truncated`` the simulator's time limit.
``render_mode="rgb_array"`` draws the scene, robot, lidar rays and goal in Rust;
:meth:`render_svg` gives the SVG picture of ``roam_sim::nav::render``.
"""

import gymnasium
import numpy as np
from gymnasium import spaces

from roam import _args
from roam._roam import Env as _Env


class RoamEnv(gymnasium.Env):
    """A roam environment of ``kind`` ``"nav"``, ``"tracking"`` or ``"pendulum"``.

    ``config``: a TOML file of roam's configuration to start from; every other
    keyword is a key of ``[env]`` or of the simulator's section (``beams=20``,
    ``map="map.yaml"``, ``reward_success=50.0``), validated by roam.
    """

    metadata = {"render_modes": _args.RENDER_MODES, "render_fps": 10}

    def __init__(self, kind: str = "nav", config=None, render_mode=None, **overrides):
        self.render_mode = _args.render_mode(render_mode)
        self._env = _Env(kind, _args.config_path(config), _args.overrides(overrides))
        self.kind = kind
        low, high = self._env.observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        low, high = self._env.action_bounds()
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self._env.dt))}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._env.reset(seed), {}

    def step(self, action):
        obs, reward, terminated, truncated, outcome = self._env.step(np.asarray(action, dtype=np.float32))
        info = {"outcome": outcome} if terminated or truncated else {}
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render_rgb()
        return None

    def render_svg(self, title=None) -> str:
        """The current state as an SVG document (navigation only)."""
        return self._env.render_svg(title)

    def env_config_toml(self) -> str:
        """The resolved ``[env]`` section: every key and the value this env uses."""
        return self._env.env_config_toml()

    @property
    def world_name(self) -> str:
        return self._env.world_name
