"""Bad input raises a Python exception that names the problem; the interpreter lives on."""

import gymnasium
import numpy as np
import pytest

import roam


def test_wrong_action_shapes_and_non_finite_actions():
    env = gymnasium.make("roam/Nav-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2,\), got \[3\]"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match=r"action\[1\] = NaN is not a finite number"):
        env.step(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match=r"action\[0\] = inf"):
        env.step([np.inf, 0.0])
    envs = gymnasium.make_vec("roam/Nav-v0", num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(3, 2\), got \[2, 2\]"):
        envs.step(np.zeros((2, 2)))
    bad = np.zeros((3, 2), dtype=np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2, 1\] = NaN"):
        envs.step(bad)
    obs, *_ = envs.step(np.zeros((3, 2)))  # still usable after the refusals
    assert obs.shape == (3, 24) and np.isfinite(obs).all()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"scene": 7}, r"`env.scene` = 7; allowed"),
        ({"beams": 0}, r"`env.nav.beams` = 0; allowed: 1 ..= 4096"),
        ({"beems": 20}, r"env.nav.beems.*beams"),
        ({"reward_success": "lots"}, r"env.nav.reward_success"),
        ({"laser_bins": 61}, r"laser_bins"),
        ({"map": "/nonexistent/map.yaml"}, r"/nonexistent/map.yaml"),
        ({"scene_file": "/nonexistent/scene.toml"}, r"/nonexistent/scene.toml"),
        ({"env.kind": "pendulum"}, r"`env.kind` is fixed by the environment id"),
    ],
)
def test_bad_configuration_names_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make("roam/Nav-v0", **kwargs)
    with pytest.raises(ValueError, match=message):
        gymnasium.make_vec("roam/Nav-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


def test_bad_arguments(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        gymnasium.make("roam/Nav-v0", config=tmp_path / "missing.toml")
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[env.nav]\nmax_range = -1.0\n")
    with pytest.raises(ValueError, match=r"bad.toml.*`env.nav.max_range` = -1"):
        gymnasium.make("roam/Nav-v0", config=cfg)
    with pytest.raises(TypeError, match=r"`beams` = <object"):
        gymnasium.make("roam/Nav-v0", beams=object())
    with pytest.raises(ValueError, match=r"render_mode='human'"):
        roam.RoamEnv(render_mode="human")
    with pytest.raises(ValueError, match="num_envs = 0"):
        roam.RoamVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match='env kind "boat"; allowed: nav, tracking, pendulum'):
        roam.RoamEnv(kind="boat")
