"""indoor.train against `indoor train --json`, and a plain-Python agent learning through the
gymnasium environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import indoor


@pytest.mark.parametrize(
    "agent,extra",
    [
        ("qlearning-boltzmann", {"sigma": 0.5, "test_on": ["random/0.5", "random/0"]}),
        ("sarsa-egreedy", {"dynamics": "directional:0.5", "fidelity": "authors", "test_on": ["random/0"]}),
    ],
)
def test_train_equals_indoor_train_json(cli: Any, agent: str, extra: dict[str, Any]) -> None:
    args = ["train", "v3", "--agent", agent, "--seeds", "6", "--episodes", "60", "--block-size", "10", "--json"]
    if "sigma" in extra:
        args += ["--sigma", str(extra["sigma"])]
    if "dynamics" in extra:
        args += ["--dynamics", extra["dynamics"]]
    if "fidelity" in extra:
        args += ["--fidelity", extra["fidelity"]]
    for t in extra["test_on"]:
        args += ["--test-on", t]
    ref = cli(*args)
    got = indoor.train(
        "v3",
        agent=agent,
        seeds=6,
        protocol={"blocks": 6, "block_size": 10},
        progress=False,
        **extra,
    )
    assert got.train == ref["train"] and got.steps == ref["steps"]
    assert list(got.targets) == [t["target"] for t in ref["targets"]]
    for t in ref["targets"]:
        mine = got[t["target"]]
        assert list(mine.curve_mean) == t["curve_mean"]
        assert [None if np.isnan(x) else x for x in mine.curve_sem] == t["curve_sem"]
        assert list(mine.final) == t["per_seed_final"]
        assert int(mine.truncated.sum()) == t["truncated_test_episodes"]
        assert mine.scores.shape == (6, 6)


def test_dqn_equals_indoor_train_json(cli: Any) -> None:
    dqn = {"learning_starts": 20, "batch_size": 8, "train_period": 4, "epsilon_decay_steps": 100}
    args = ["train", "v2", "--agent", "dqn-egreedy", "--seeds", "2", "--episodes", "4", "--block-size", "2"]
    args += ["--test-episodes", "2", "--max-steps", "60", "--json"]
    for k, v in dqn.items():
        args += ["--dqn", f"{k}={v}"]
    ref = cli(*args)
    got = indoor.train(
        "v2",
        agent="dqn-egreedy",
        seeds=2,
        protocol={"blocks": 2, "block_size": 2, "test_episodes": 2, "max_steps": 60},
        hyper=dqn,
        progress=False,
    )
    assert got.agent == "dqn-egreedy" and got.steps == ref["steps"]
    (t,) = ref["targets"]
    assert list(got[t["target"]].final) == t["per_seed_final"]
    assert list(got[t["target"]].curve_mean) == t["curve_mean"]
    # Another DQN value changes the runs; a tabular key, or a DQN key for a tabular agent, is refused.
    other = indoor.train(
        "v2",
        agent="dqn-egreedy",
        seeds=2,
        protocol={"blocks": 2, "block_size": 2, "test_episodes": 2, "max_steps": 60},
        hyper={**dqn, "authors_rewards": True, "learning_rate": 0.01},
        progress=False,
    )
    assert not np.array_equal(other.train_returns, got.train_returns)
    with pytest.raises(ValueError, match='hyper "temperature=1.0": unknown field .temperature.'):
        indoor.train("v2", agent="dqn-egreedy", hyper={"temperature": 1.0}, progress=False)
    with pytest.raises(ValueError, match="batch_size"):
        indoor.train("v2", agent="dqn-egreedy", hyper={"batch_size": 0}, progress=False)
    with pytest.raises(ValueError, match='hyper "learning_starts": not a hyper-parameter of qlearning-boltzmann'):
        indoor.train("v2", agent="qlearning-boltzmann", hyper={"learning_starts": 5}, progress=False)


def test_progress_callback_and_bad_input() -> None:
    seen: list[tuple[int, int]] = []
    indoor.train("b3", seeds=3, protocol={"blocks": 2}, progress=lambda d, n: seen.append((d, n)))
    assert seen[-1] == (3, 3)
    with pytest.raises(ValueError, match="unknown agent"):
        indoor.train("b3", agent="ppo")
    with pytest.raises(ValueError, match='hyper "beta": not a hyper-parameter'):
        indoor.train("b3", hyper={"beta": 1.0})
    with pytest.raises(ValueError, match="protocol key"):
        indoor.train("b3", protocol={"episodes": 3})


def test_hyper_parameters_change_the_runs() -> None:
    base = indoor.train("b3", seeds=2, protocol={"blocks": 3}, progress=False)
    hot = indoor.train("b3", seeds=2, protocol={"blocks": 3}, hyper={"temperature": 50.0}, progress=False)
    assert not np.array_equal(base.train_returns, hot.train_returns)


def q_learning_scores(env: gym.Env, episodes: int, seed: int, rng: np.random.Generator) -> float:
    """Plain tabular Q-learning (ε-greedy over legal actions); returns the mean return of 20
    greedy test episodes after training."""
    n_s, n_a = env.observation_space.n, env.action_space.n
    q = np.zeros((n_s, n_a))
    alpha, gamma, eps = 0.1, 0.95, 0.1

    def act(s: int, mask: np.ndarray, explore: bool) -> int:
        legal = np.flatnonzero(mask)
        if explore and rng.random() < eps:
            return int(rng.choice(legal))
        values = q[s, legal]
        return int(legal[rng.choice(np.flatnonzero(values == values.max()))])

    obs, info = env.reset(seed=seed)
    for _ in range(episodes):
        done = False
        while not done:
            s = int(obs)
            a = act(s, info["action_mask"], True)
            obs, r, term, trunc, info = env.step(a)
            target = r if term else r + gamma * np.max(np.where(info["action_mask"], q[int(obs)], -np.inf))
            q[s, a] += alpha * (target - q[s, a])
            done = term or trunc
        obs, info = env.reset()
    total = 0.0
    for _ in range(20):
        obs, info = env.reset()
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(act(int(obs), info["action_mask"], False))
            total += float(r)
            done = term or trunc
    return total / 20


def random_policy_score(env: gym.Env, episodes: int, seed: int, rng: np.random.Generator) -> float:
    obs, info = env.reset(seed=seed)
    total = 0.0
    for _ in range(episodes):
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(int(rng.choice(np.flatnonzero(info["action_mask"]))))
            total += float(r)
            done = term or trunc
        obs, info = env.reset()
    return total / episodes


def test_plain_python_q_learning_learns_v3() -> None:
    """20 seeds of 150 episodes: the learnt greedy policy's mean return beats the random
    policy's by more than 600 (a win is +500, a loss -500; the random policy mostly loses)."""
    learnt, chance = [], []
    for seed in range(20):
        env = gym.make("indoor/PacManV3-v0")
        rng = np.random.default_rng(seed)
        learnt.append(q_learning_scores(env, 150, seed, rng))
        chance.append(random_policy_score(env, 20, seed + 1000, rng))
    margin = np.mean(learnt) - np.mean(chance)
    assert margin > 600, f"Q-learning {np.mean(learnt):.1f} vs random {np.mean(chance):.1f}"
