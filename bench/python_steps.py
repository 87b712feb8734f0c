"""Steps per second of roam's environments from Python, with uniform random actions
drawn before the timing loop (a table cycled through), on whatever cores the process
may use (run it under `taskset -c 0` for one core):

    taskset -c 0 .venv/bin/python bench/python_steps.py [--seconds 2] [--json]

Cases: the navigation env at its defaults (Scene 2, 60 beams min-pooled into 20
bins), at 20 beams, and Pendulum, each as one `roam.RoamEnv` and as a 64-env
`roam.RoamVectorEnv` (`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`);
beside them Gymnasium's own `Pendulum-v1` (one env, and 64 in its `SyncVectorEnv`).
Each figure is the median of three runs of `--seconds` each, as steps per wall-clock
second and per CPU-second of this process (`time.process_time`; they agree on a
quiet core, the second is the fairer one on a busy machine).
"""

import argparse
import json
import statistics
import time

import gymnasium
import numpy as np

import roam

TABLE = 4096  # pre-drawn random action rows


def run_single(env, seconds):
    low, high = env.action_space.low, env.action_space.high
    actions = np.random.default_rng(0).uniform(low, high, (TABLE, low.size)).astype(np.float32)
    env.reset(seed=0)
    step, reset = env.step, env.reset
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    deadline = t0 + seconds
    while True:
        for k in range(1024):
            _, _, term, trunc, _ = step(actions[(n + k) % TABLE])
            if term or trunc:
                reset()
        n += 1024
        if time.perf_counter() >= deadline:
            return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def run_vector(envs, seconds):
    space = envs.single_action_space
    rows = TABLE // 64
    actions = np.random.default_rng(0).uniform(
        space.low, space.high, (rows, envs.num_envs, space.shape[0])).astype(np.float32)
    envs.reset(seed=0)
    step = envs.step
    calls, t0, c0 = 0, time.perf_counter(), time.process_time()
    deadline = t0 + seconds
    while True:
        for k in range(64):
            step(actions[(calls + k) % rows])
        calls += 64
        if time.perf_counter() >= deadline:
            n = calls * envs.num_envs
            return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def cases():
    nav20 = {"beams": 20, "laser_bins": 20}
    yield "roam nav, defaults (60 beams -> 20 bins)", 1, lambda: roam.RoamEnv("nav")
    yield "roam nav, defaults (60 beams -> 20 bins)", 64, lambda: roam.RoamVectorEnv(64, "nav")
    yield "roam nav, 20 beams", 1, lambda: roam.RoamEnv("nav", **nav20)
    yield "roam nav, 20 beams", 64, lambda: roam.RoamVectorEnv(64, "nav", **nav20)
    yield "roam Pendulum", 1, lambda: roam.RoamEnv("pendulum")
    yield "roam Pendulum", 64, lambda: roam.RoamVectorEnv(64, "pendulum")
    yield "Gymnasium Pendulum-v1", 1, lambda: gymnasium.make("Pendulum-v1").unwrapped
    yield "Gymnasium Pendulum-v1 (SyncVectorEnv)", 64, lambda: gymnasium.make_vec(
        "Pendulum-v1", num_envs=64, vectorization_mode="sync")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--json", action="store_true", help="one JSON object per case")
    args = p.parse_args()
    for name, n, make in cases():
        env = make()
        run = run_single if n == 1 else run_vector
        runs = [run(env, args.seconds) for _ in range(3)]
        wall = statistics.median(r[0] for r in runs)
        cpu = statistics.median(r[1] for r in runs)
        if args.json:
            print(json.dumps({"case": name, "envs": n, "steps_per_sec": round(wall),
                              "steps_per_cpu_sec": round(cpu)}), flush=True)
        else:
            print(f"{name:45s} {n:3d} env(s): {wall:12,.0f} steps/s, {cpu:12,.0f} per CPU-second", flush=True)


if __name__ == "__main__":
    main()
