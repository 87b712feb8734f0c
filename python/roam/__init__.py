"""roam's simulators as Gymnasium environments.

Importing the package registers the environment ids (``roam/Nav-v0``,
``roam/NavScene1-v0`` … for every built-in scene, ``roam/Tracking-v0``,
``roam/Pendulum-v0``) with both an ``entry_point`` (:class:`roam.env.RoamEnv`)
and a ``vector_entry_point`` (:class:`roam.vector.RoamVectorEnv`, batched in Rust)::

    import gymnasium as gym
    import roam

    env = gym.make("roam/Nav-v0", beams=20, reward_success=50.0)
    envs = gym.make_vec("roam/Nav-v0", num_envs=64, vectorization_mode="vector_entry_point")

Keywords are the keys of roam's TOML configuration: ``[env]`` (``scene``,
``laser_bins``, ``laser_beams``) and the simulator's section (``[env.nav]`` or
``[env.tracking]``), validated by roam itself; ``config=`` names a TOML file of
roam's configuration to start from. ``default_config()`` prints every key.
"""

from roam._roam import __version__, default_config, scenes
from roam.env import RoamEnv
from roam.registration import ENV_IDS, register_envs
from roam.vector import RoamVectorEnv

register_envs()

__all__ = [
    "ENV_IDS",
    "RoamEnv",
    "RoamVectorEnv",
    "__version__",
    "default_config",
    "register_envs",
    "scenes",
]
