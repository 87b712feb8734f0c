"""Every registered roam id as a single ``gymnasium.Env``: Gymnasium's own checker,
true bounds, reproducible seeds, terminated vs truncated, pictures."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roam


@pytest.mark.parametrize("env_id", sorted(roam.ENV_IDS))
def test_every_env_passes_gymnasiums_checker(env_id):
    for render_mode in (None, "rgb_array"):
        env = gymnasium.make(env_id, render_mode=render_mode)
        check_env(env.unwrapped, skip_render_check=render_mode is None)
        env.close()


def test_every_builtin_scene_is_registered_and_a_ros_map_loads(ros_map):
    assert roam.scenes() == [1, 2, 3, 4]
    names = {gymnasium.make(f"roam/NavScene{n}-v0").unwrapped.world_name for n in roam.scenes()}
    assert len(names) == 4
    env = gymnasium.make("roam/Nav-v0", map=ros_map)
    check_env(env.unwrapped)
    assert "ROS map" in env.unwrapped.world_name


def test_spaces_are_the_true_bounds_after_the_reduction():
    env = gymnasium.make("roam/Nav-v0")
    obs_space = env.observation_space
    assert obs_space.shape == (24,) and obs_space.dtype == np.float32  # 60 beams -> 20 bins + rho, theta, v, w
    assert np.all(obs_space.low[:20] > 0.0) and np.all(obs_space.high[:20] <= 1.0001)
    assert obs_space.high[20] == pytest.approx(6.0 + 300 * 0.5 * 0.1, rel=1e-3)  # max goal distance reached
    assert env.action_space.low.tolist() == [-1.0, -1.0] and env.action_space.high.tolist() == [1.0, 1.0]
    env20 = gymnasium.make("roam/Nav-v0", beams=20, laser_bins=0)
    assert env20.observation_space.shape == (24,)
    pend = gymnasium.make("roam/Pendulum-v0")
    assert pend.action_space.high.tolist() == [2.0] and pend.observation_space.high[2] == pytest.approx(8.0, rel=1e-3)
    assert gymnasium.make("roam/Tracking-v0").observation_space.shape == (10,)


@pytest.mark.parametrize("env_id", ["roam/Nav-v0", "roam/Tracking-v0", "roam/Pendulum-v0"])
def test_reset_with_a_seed_is_reproducible(env_id, rollout):
    env = gymnasium.make(env_id)
    a, b, c = (np.concatenate([obs.ravel(), rewards]) for obs, rewards in (rollout(env, s, 120) for s in (5, 5, 6)))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_collision_terminates_and_the_time_limit_truncates():
    env = gymnasium.make("roam/NavScene2-v0", max_steps=1000, progress_weight=0.0)
    env.reset(seed=0)
    for _ in range(1000):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))  # straight on: a wall
        if term or trunc:
            break
    assert (term, trunc, info["outcome"], r) == (True, False, "collision", -100.0)
    env = gymnasium.make("roam/Nav-v0", max_steps=5)
    env.reset(seed=0)
    results = [env.step(np.zeros(2, dtype=np.float32)) for _ in range(5)]
    assert [(t, u) for _, _, t, u, _ in results] == [(False, False)] * 4 + [(False, True)]
    assert results[-1][4] == {"outcome": "timeout"}
    pend = gymnasium.make("roam/Pendulum-v0")
    pend.reset(seed=0)
    ends = [pend.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(200)]
    assert ends[-1] == (False, True) and not any(t or u for t, u in ends[:-1])


def test_keywords_reach_the_simulator_config():
    env = gymnasium.make("roam/Nav-v0", beams=20, reward_success=50.0, scene=1, laser_bins=10)
    text = env.unwrapped.env_config_toml()
    assert "beams = 20" in text and "reward_success = 50.0" in text and "scene = 1" in text
    assert env.observation_space.shape == (14,)
    t = gymnasium.make("roam/Tracking-v0", episode_time=2.0, **{"robot.mass": 20.0})
    assert "episode_time = 2.0" in t.unwrapped.env_config_toml()


def test_pictures_show_scene_robot_scan_and_goal():
    env = gymnasium.make("roam/Nav-v0", render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    colours = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert {(255, 255, 255), (64, 64, 64), (220, 40, 40), (40, 90, 220)} <= colours, colours
    env.step(np.array([0.5, 0.2], dtype=np.float32))
    assert not np.array_equal(env.render(), frame)
    svg = env.unwrapped.render_svg("scene 2")
    assert svg.startswith("<svg") and "scene 2" in svg
    for env_id in ("roam/Tracking-v0", "roam/Pendulum-v0"):
        e = gymnasium.make(env_id, render_mode="rgb_array")
        e.reset(seed=0)
        assert e.render().shape[2] == 3
        with pytest.raises(NotImplementedError, match="navigation env only"):
            e.unwrapped.render_svg()
