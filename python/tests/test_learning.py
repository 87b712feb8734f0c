"""A tiny policy trained from Python through the vector API, numpy only: the
cross-entropy method on a linear policy ``a = tanh(W·obs + b)`` for the navigation
env (Scene 2, the defaults), then 100 evaluation episodes against the random
policy's 100. Measured over training seeds 0-4: trained -9.9 to -47.9 against random
-126.5 to -133.7, a difference of 7.6 to 10.0 standard errors (of the difference);
the test asks for 3. About 16 s on a busy 2-core machine."""

import gymnasium
import numpy as np
import pytest

import roam  # noqa: F401  (registers the ids)

ENV_ID = "roam/Nav-v0"


def first_episode_returns(envs, policy, seed):
    """Return of every env's first episode (one episode per env), stepping them together."""
    obs, _ = envs.reset(seed=seed)
    total = np.zeros(envs.num_envs)
    done = np.zeros(envs.num_envs, dtype=bool)
    while not done.all():
        obs, rew, term, trunc, _ = envs.step(policy(obs))
        total += np.where(done, 0.0, rew)
        done |= term | trunc
    return total


def linear(theta, obs_dim):
    w = theta[: 2 * obs_dim].reshape(2, obs_dim)
    b = theta[2 * obs_dim:]
    return lambda obs: np.tanh(obs @ w.T + b)


def train_cem(seed, iterations=8, population=24, elite=6, episodes=16):
    envs = gymnasium.make_vec(ENV_ID, num_envs=episodes, vectorization_mode="vector_entry_point")
    obs_dim = envs.single_observation_space.shape[0]
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(2 * obs_dim + 2), np.full(2 * obs_dim + 2, 0.5)
    for it in range(iterations):
        thetas = mean + std * rng.standard_normal((population, mean.size))
        scores = [first_episode_returns(envs, linear(t, obs_dim), seed * 1000 + it).mean() for t in thetas]
        best = thetas[np.argsort(scores)[-elite:]]
        mean, std = best.mean(axis=0), best.std(axis=0) + 0.05
    return linear(mean, obs_dim), obs_dim


@pytest.mark.parametrize("seed", [0])
def test_cem_on_a_linear_policy_beats_random_by_three_standard_errors(seed):
    policy, obs_dim = train_cem(seed)
    evals = gymnasium.make_vec(ENV_ID, num_envs=100, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(seed + 77)
    trained = first_episode_returns(evals, policy, 123_456)
    random = first_episode_returns(evals, lambda obs: rng.uniform(-1, 1, (len(obs), 2)), 123_456)
    se = np.sqrt(trained.var(ddof=1) / 100 + random.var(ddof=1) / 100)
    margin = (trained.mean() - random.mean()) / se
    print(f"trained {trained.mean():.1f}, random {random.mean():.1f}, difference {margin:.1f} standard errors")
    assert margin >= 3.0, f"trained {trained.mean():.1f} vs random {random.mean():.1f}: {margin:.1f} SE"
