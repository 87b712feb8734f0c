"""The batched vector env: a real ``gymnasium.vector.VectorEnv`` behind
``make_vec(..., vectorization_mode="vector_entry_point")``, same-step autoreset as
Gymnasium defines it, fresh arrays every step, threads that change nothing."""

import threading

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import roam


def make_vec(env_id="roam/Nav-v0", n=4, **kwargs):
    return gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


@pytest.mark.parametrize("env_id", sorted(roam.ENV_IDS))
def test_make_vec_gives_the_batched_env(env_id):
    envs = make_vec(env_id, 3)
    assert isinstance(envs, roam.RoamVectorEnv) and isinstance(envs, gymnasium.vector.VectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    single = gymnasium.make(env_id)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    obs, info = envs.reset(seed=1)
    assert obs.shape == (3, *single.observation_space.shape) and info == {}
    assert obs in envs.observation_space
    obs, rew, term, trunc, _ = envs.step(envs.action_space.sample())
    assert obs.dtype == np.float32 and rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
    assert rew.shape == term.shape == trunc.shape == (3,)


def run_same_step(envs, actions):
    """Every step's results, with the final observations where episodes ended."""
    out = [envs.reset(seed=10)[0]]
    for a in actions:
        obs, rew, term, trunc, info = envs.step(a)
        fin = np.stack([info["final_obs"][i] if info.get("_final_obs", np.zeros(len(a), bool))[i] else obs[i]
                        for i in range(len(a))])
        out += [obs, rew, term, trunc, fin]
    return out


@pytest.mark.parametrize("env_id, steps", [("roam/Nav-v0", 600), ("roam/Pendulum-v0", 450), ("roam/Tracking-v0", 50)])
def test_autoreset_is_gymnasiums_same_step_mode(env_id, steps):
    """Bit for bit what Gymnasium's own SyncVectorEnv in SAME_STEP mode gives over
    the single envs (env i seeded with seed + i, reset again without a seed)."""
    n = 4
    kwargs = {"roam/Nav-v0": {"max_steps": 40}, "roam/Tracking-v0": {"episode_time": 2.0}}.get(env_id, {})
    rng = np.random.default_rng(0)
    space = gymnasium.make(env_id).action_space
    actions = rng.uniform(space.low, space.high, size=(steps, n, space.shape[0])).astype(np.float32)
    ours = run_same_step(make_vec(env_id, n, **kwargs), actions)
    sync = SyncVectorEnv([lambda: gymnasium.make(env_id, **kwargs) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    theirs = run_same_step(sync, actions)
    assert len(ours) == len(theirs)
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert np.array_equal(a, b), f"entry {k}"
    ended = sum(int(np.sum(t | u)) for t, u in zip(ours[3::5], ours[4::5]))
    assert ended >= n, f"only {ended} episodes ended"


def test_ended_episodes_are_reported_with_return_length_and_outcome():
    envs = make_vec("roam/Nav-v0", 8, max_steps=30)
    envs.reset(seed=3)
    returns = np.zeros(8)
    length = np.zeros(8, dtype=np.int64)
    seen = 0
    for _ in range(60):
        obs, rew, term, trunc, info = envs.step(np.tile([0.6, 0.0], (8, 1)))
        returns += rew
        length += 1
        done = term | trunc
        if done.any():
            assert np.array_equal(info["_final_obs"], done) and np.array_equal(info["_episode"], done)
            for i in np.flatnonzero(done):
                assert info["episode"]["r"][i] == pytest.approx(returns[i])
                assert info["episode"]["l"][i] == length[i]
                want = "timeout" if trunc[i] else ("success", "collision")
                assert info["final_info"]["outcome"][i] in want
                assert not np.array_equal(info["final_obs"][i], obs[i])  # obs is the next episode's first
                seen += 1
            returns[done] = 0.0
            length[done] = 0
        else:
            assert info == {}
    assert seen >= 8


def test_returned_arrays_stay_valid_after_the_next_step():
    envs = make_vec("roam/Nav-v0", 5, max_steps=20)
    obs0, _ = envs.reset(seed=0)
    first = np.copy(obs0)
    kept = []
    rng = np.random.default_rng(1)
    for _ in range(50):
        result = envs.step(rng.uniform(-1, 1, (5, 2)))
        kept.append((result[:4], [np.copy(x) for x in result[:4]]))
    assert np.array_equal(obs0, first)
    for live, frozen in kept:
        for x, y in zip(live, frozen):
            assert np.array_equal(x, y)
    for (a, _), (b, _) in zip(kept, kept[1:]):
        assert not any(np.shares_memory(x, y) for x, y in zip(a, b))
    assert len({id(x) for live, _ in kept for x in live}) == 4 * len(kept)


def test_threads_give_the_same_results_and_python_runs_meanwhile():
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1, 1, (200, 16, 2)).astype(np.float32)
    results = []
    for threads in (1, 3):
        envs = make_vec("roam/Nav-v0", 16, num_threads=threads, max_steps=50)
        envs.reset(seed=4)
        results.append([envs.step(a)[:4] for a in actions])
    for a, b in zip(*results):
        for x, y in zip(a, b):
            assert np.array_equal(x, y)
    # Stepping from two Python threads at once (the GIL is released inside step):
    # both finish with the results a single thread gets.
    outs = {}

    def work(name):
        envs = make_vec("roam/Nav-v0", 16, max_steps=50)
        envs.reset(seed=4)
        outs[name] = [envs.step(a)[1] for a in actions]

    workers = [threading.Thread(target=work, args=(k,)) for k in ("a", "b")]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
    for name in ("a", "b"):
        assert all(np.array_equal(x, y[1]) for x, y in zip(outs[name], results[0]))


def test_vector_pictures_and_seeds():
    envs = make_vec("roam/Nav-v0", 2, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].shape[2] == 3
    assert not np.array_equal(frames[0], frames[1])
    a, _ = envs.reset(seed=9)
    b, _ = envs.reset(seed=9)
    assert np.array_equal(a, b)


def test_reset_takes_one_seed_or_gymnasiums_list_of_seeds():
    """seed=s seeds env i with s + i; a list of num_envs entries seeds env i with
    seed[i] (None: its stream goes on); a wrong list is refused, naming the problem."""
    envs = make_vec("roam/Nav-v0", 3)
    base, _ = envs.reset(seed=7)
    for seeds in ([7, 8, 9], (7, 8, 9), np.array([7, 8, 9])):
        assert np.array_equal(envs.reset(seed=seeds)[0], base)
    assert np.array_equal(envs.reset(seed=np.int64(7))[0], base)
    listed, _ = envs.reset(seed=[7, 8, 9])
    mixed, _ = envs.reset(seed=[9, None, 7])
    assert np.array_equal(mixed[0], base[2]) and np.array_equal(mixed[2], base[0])
    assert not np.array_equal(mixed[1], listed[1])  # env 1 went on with its stream
    with pytest.raises(ValueError, match="a list of 2 seeds for 3 envs"):
        envs.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="list of 4 seeds for 3 envs"):
        envs.reset(seed=[1, 2, 3, 4])
    with pytest.raises(ValueError, match=r"seed\[1\] = -1"):
        envs.reset(seed=[1, -1, 2])
    with pytest.raises(ValueError, match="seed = -3"):
        envs.reset(seed=-3)
    with pytest.raises(TypeError, match="one int"):
        envs.reset(seed="7")
