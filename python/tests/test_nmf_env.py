"""``reduction="nmf"``: the Gymnasium env observes ``laser_bins`` NMF features of the
scan (a basis fitted from ``nmf={...}``, the ``[env.nmf]`` keys) and the rest of the
observation, within the declared space, reproducibly; bad ``[env.nmf]`` keys are
refused naming the key. The fits are small (a few hundred scans) to stay fast."""

import gymnasium
import numpy as np
import pytest

import roam  # noqa: F401  (registers the roam/ ids)

SMALL = {"beams": 24, "laser_bins": 6, "scene": 1, "nmf": {"scans": 200, "fit_iters": 30}}


def test_nmf_features_are_the_observation_within_its_space_and_reproducible(rollout):
    env = gymnasium.make("roam/Nav-v0", reduction="nmf", **SMALL)
    space = env.observation_space
    assert space.shape == (6 + 4,)  # laser_bins features + rho, theta, v, omega
    text = env.unwrapped.env_config_toml()
    assert 'reduction = "nmf"' in text and "scans = 200" in text and "fit_iters = 30" in text
    a, b, c = (rollout(env, seed, 80)[0] for seed in (3, 3, 4))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    features = a[:, :6]
    assert np.all(features >= 0.0) and np.all(np.isfinite(features))
    assert np.all(space.low <= a) and np.all(a <= space.high), "an observation outside the declared space"
    # Features, not sector minima: every one moves with the scan.
    assert np.ptp(features, axis=0).min() > 0.0
    minpool = gymnasium.make("roam/Nav-v0", **SMALL)
    assert not np.array_equal(rollout(minpool, 3, 80)[0][:, :6], features)
    # The same keywords fit the same basis in a fresh env (every process fits it itself).
    again = gymnasium.make("roam/Nav-v0", reduction="nmf", **SMALL)
    assert np.array_equal(rollout(again, 3, 80)[0], a)


@pytest.mark.parametrize(
    "nmf, message",
    [
        ({"scanz": 200}, r"env\.nmf\.scanz.*scans"),
        ({"scans": 0}, r"`env\.nmf\.scans` = 0"),
        ({"encode_tol": 0.9}, r"`env\.nmf\.encode_tol` = 0\.9"),
    ],
)
def test_a_bad_nmf_key_is_refused_naming_it(nmf, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make("roam/Nav-v0", reduction="nmf", beams=24, laser_bins=6, nmf=nmf)
