"""Where the Python vector env's step time goes: steps per second of the full
`RoamVectorEnv.step` and of the native `_batch.step` under it, 64 navigation envs at
the defaults, 20,000 calls each with pre-drawn random actions (compare with the Rust
simulator alone: `orchestrator bench sim --scene 2 --beams 60 --envs 64`):

    taskset -c 0 .venv/bin/python bench/python_step_parts.py
"""

import time

import gymnasium
import numpy as np

import roam  # noqa: F401  (registers the ids)


def rate(step, actions, calls=20_000):
    t = time.perf_counter()
    for k in range(calls):
        step(actions[k % len(actions)])
    return calls * actions.shape[1] / (time.perf_counter() - t)


def main():
    envs = gymnasium.make_vec("roam/Nav-v0", num_envs=64, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    space = envs.single_action_space
    actions = np.random.default_rng(0).uniform(space.low, space.high, (256, 64) + space.shape).astype(np.float32)
    print(f"RoamVectorEnv.step: {rate(envs.step, actions):,.0f} steps/s")
    print(f"native _batch.step: {rate(envs.unwrapped._batch.step, actions):,.0f} steps/s")


if __name__ == "__main__":
    main()
