"""Fixtures of the roam Python tests."""

import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture
def ros_map() -> str:
    """The ROS map fixture of roam-sim's tests (a 160 × 160 cell `map.yaml`)."""
    path = ROOT / "sim" / "tests" / "data" / "map.yaml"
    assert path.is_file(), path
    return str(path)


def random_rollout(env, seed, steps):
    """``steps`` uniformly random steps from ``reset(seed=seed)`` (the action space
    seeded too), resetting when an episode ends: every observation (reset ones
    included) stacked, and every step's reward."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        if term or trunc:
            observations.append(env.reset()[0])
    return np.stack(observations), np.array(rewards)


@pytest.fixture
def rollout():
    """:func:`random_rollout`, for the tests that compare two rollouts."""
    return random_rollout
