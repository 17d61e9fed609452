"""``python -m indoor.bench``: environment steps per second on one core, side by side in one
run: the single environment through gymnasium's API, ``SyncVectorEnv`` of N single
environments, and the native vector environment at N = 1, 64, 256 and 1024 (state
observations, random legal actions drawn with NumPy, the actions' drawing included). Rates
are steps per second of this process's CPU time (one thread), so that other work on a shared
machine does not enter them; the ratios are against ``SyncVectorEnv`` at the same N,
measured in the same run."""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import indoor  # noqa: F401  (registers the ids)


def random_legal(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    return (rng.random(masks.shape) * masks).argmax(axis=1)


def single_rate(env_id: str, seconds: float, **kw: object) -> float:
    env = gym.make(env_id, **kw)
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    steps, start = 0, time.process_time()
    while time.process_time() - start < seconds:
        for _ in range(1000):
            legal = np.flatnonzero(info["action_mask"])
            _, _, term, trunc, info = env.step(int(legal[rng.integers(len(legal))]))
            if term or trunc:
                _, info = env.reset()
        steps += 1000
    return steps / (time.process_time() - start)


def vector_rate(env_id: str, n: int, mode: str, seconds: float, **kw: object) -> float:
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, **kw)
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    calls, start = 0, time.process_time()
    while time.process_time() - start < seconds:
        for _ in range(50):
            _, _, _, _, info = env.step(random_legal(rng, info["action_mask"]))
        calls += 50
    env.close()
    return calls * n / (time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m indoor.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="indoor/PacManV2-v0")
    parser.add_argument("--sigma", type=float, default=0.0)
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--sizes", default="1,64,256,1024")
    args = parser.parse_args()
    kw = {"sigma": args.sigma}
    sizes = [int(x) for x in args.sizes.split(",")]
    print(f"{args.env}, sigma {args.sigma}, state observations, random legal actions; steps per CPU second, one core")
    single = single_rate(args.env, args.seconds, **kw)
    print("| N | single env (gymnasium) | SyncVectorEnv | native vector env | native / Sync |")
    print("|---:|---:|---:|---:|---:|")
    for n in sizes:
        sync = vector_rate(args.env, n, "sync", args.seconds, **kw)
        native = vector_rate(args.env, n, "vector_entry_point", args.seconds, **kw)
        print(f"| {n} | {single:,.0f} | {sync:,.0f} | {native:,.0f} | {native / sync:.1f}x |")


if __name__ == "__main__":
    main()
