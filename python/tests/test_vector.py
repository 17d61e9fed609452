"""The native vector environment against gymnasium's SyncVectorEnv of single environments."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import indoor


def random_legal(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    scores = rng.random(masks.shape) * masks
    return scores.argmax(axis=1).astype(np.int64)


@pytest.mark.parametrize("sigma,fidelity", [(0.0, "exact"), (0.5, "exact"), (0.5, "noise-per-episode"), (0.5, "jump")])
def test_native_vector_env_equals_sync_vector_env(sigma: float, fidelity: str) -> None:
    n = 6
    kw = dict(sigma=sigma, noise_seed=2, fidelity=fidelity, max_steps=30)
    native = gym.make_vec("indoor/PacManV3-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("indoor/PacManV3-v0", num_envs=n, vectorization_mode="sync", **kw)
    assert native.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert native.action_space == sync.action_space
    assert native.observation_space == sync.observation_space
    o1, i1 = native.reset(seed=11)
    o2, i2 = sync.reset(seed=11)
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(400):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["action_mask"], i2["action_mask"])
        assert list(i1["state"]) == list(i2["state"])
        a = random_legal(rng, i1["action_mask"])
        o1, r1, t1, u1, i1 = native.step(a)
        o2, r2, t2, u2, i2 = sync.step(a)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(u1, u2)
        ends += int(t1.sum() + u1.sum())
    assert ends > 20  # the autoreset was exercised


def test_grid_observations_and_mask_shapes() -> None:
    env = indoor.make_vec("b1", 4, obs="grid")
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 4, 7, 11) and obs.dtype == np.uint8
    assert info["action_mask"].shape == (4, 3)
    assert env.observation_space.contains(obs)


def test_per_env_noise_draws_differ_and_shared_ones_do_not() -> None:
    def first_steps(noise: str) -> np.ndarray:
        env = indoor.make_vec("v3", 8, sigma=1.0, noise=noise)
        env.reset(seed=[0] * 8)  # one episode seed for all: only the draw can differ
        out = []
        rng = np.random.default_rng(0)
        _, info = env.reset()
        for _ in range(5):
            a = np.full(8, random_legal(rng, info["action_mask"][:1])[0])
            a = np.where(info["action_mask"][np.arange(8), a] == 1, a, info["action_mask"].argmax(axis=1))
            obs, _, _, _, info = env.step(a)
            out.append(obs)
        return np.array(out)

    shared = first_steps("shared")
    assert (shared == shared[:, :1]).all()
    per_env = first_steps("per-env")
    assert not (per_env == per_env[:, :1]).all()


def test_bad_actions_name_the_sub_environment() -> None:
    env = indoor.make_vec("v3", 3)
    _, info = env.reset(seed=0)
    a = info["action_mask"].argmax(axis=1)
    bad = a.copy()
    bad[1] = int(np.flatnonzero(info["action_mask"][1] == 0)[0])
    with pytest.raises(ValueError, match=r"sub-environment 1: action \d \(\w+\) is not legal in state 0"):
        env.step(bad)
    with pytest.raises(ValueError, match="3 integers"):
        env.step(a[:2])
    # Nothing moved: the legal actions still step.
    obs, *_ = env.step(a)
    assert obs.shape == (3,)
