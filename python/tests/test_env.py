"""The gymnasium environments: gymnasium's own checker on every id, the episode rules, seeding,
and the empirical transition frequencies of `step` against the model's probabilities."""

from __future__ import annotations

import warnings
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import indoor


def test_every_builtin_layout_has_an_id() -> None:
    assert sorted(indoor.IDS.values()) == sorted(indoor.builtin_layouts())
    # gymnasium's form, Name-vN, one environment per name: no id reads as an older version of
    # another (the ids of 0.5.0, "PacMan-v2" .. "PacMan-v4", did).
    names = [gym.envs.registration.parse_env_id(f"indoor/{i}") for i in indoor.IDS]
    assert all(version == 0 for _, _, version in names)
    assert len({name for _, name, _ in names}) == len(names)


@pytest.mark.parametrize("old", sorted(indoor.RENAMED))
# gymnasium's own warning for the old PacMan ids ("out of date"), which the package filters
# at import and pytest lets through again: the test is about the package's.
@pytest.mark.filterwarnings("ignore:.*is out of date")
def test_an_id_of_0_5_0_makes_its_new_environment_and_says_so(old: str) -> None:
    new = indoor.RENAMED[old]
    with pytest.warns(DeprecationWarning, match=f"indoor/{new}"):
        env = gym.make(f"indoor/{old}", sigma=0.5, noise_seed=1)
    fresh = gym.make(f"indoor/{new}", sigma=0.5, noise_seed=1)
    # The same world: the same states, and the same episode for the same seed and actions.
    assert env.unwrapped.model.name == fresh.unwrapped.model.name
    assert env.unwrapped.model.states == fresh.unwrapped.model.states
    (a, info_a), (b, info_b) = env.reset(seed=3), fresh.reset(seed=3)
    for _ in range(30):
        assert np.array_equal(a, b) and info_a["state"] == info_b["state"]
        assert np.array_equal(info_a["action_mask"], info_b["action_mask"])
        action = int(np.flatnonzero(info_a["action_mask"])[0])
        a, r_a, end_a, cut_a, info_a = env.step(action)
        b, r_b, end_b, cut_b, info_b = fresh.step(action)
        assert (r_a, end_a, cut_a) == (r_b, end_b, cut_b)
        if end_a or cut_a:
            (a, info_a), (b, info_b) = env.reset(), fresh.reset()
    env.close()
    fresh.close()
    with pytest.warns(DeprecationWarning, match=f"indoor/{new}"):
        vec = gym.make_vec(f"indoor/{old}", num_envs=2, vectorization_mode="vector_entry_point")
    vec.close()


@pytest.mark.parametrize("env_id", sorted(f"indoor/{i}" for i in indoor.IDS))
@pytest.mark.parametrize("obs", ["state", "grid"])
@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_gymnasium_checker_passes(env_id: str, obs: str, sigma: float) -> None:
    env = gym.make(env_id, sigma=sigma, obs=obs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_defaults_are_each_games_base_world() -> None:
    assert indoor.make("v2").world.name == "v2/random"
    assert indoor.make("p1").world.name == "p1/random"
    assert indoor.make("b1").world.name == "b1/deterministic"
    w = indoor.make("v2").world
    assert (w.sigma, w.fidelity, w.max_steps) == (0.0, "exact", 1000)


def random_legal(rng: np.random.Generator, mask: np.ndarray) -> int:
    return int(rng.choice(np.flatnonzero(mask)))


def test_reset_seed_fixes_the_episodes_and_not_the_draw() -> None:
    def episode(env: gym.Env, seed: int) -> list[int]:
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        states = [int(obs)]
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(random_legal(rng, info["action_mask"]))
            states.append(int(obs))
            done = term or trunc
        return states

    a = gym.make("indoor/PacManV3-v0", sigma=0.5, noise_seed=3)
    b = gym.make("indoor/PacManV3-v0", sigma=0.5, noise_seed=3)
    assert episode(a, 7) == episode(b, 7)
    assert episode(a, 7) != episode(a, 8) or episode(a, 7) != episode(a, 9)
    # The δ draw is noise_seed's, whatever the episodes' seed.
    np.testing.assert_array_equal(a.unwrapped.model.row(0, 2), b.unwrapped.model.row(0, 2))
    c = gym.make("indoor/PacManV3-v0", sigma=0.5, noise_seed=4)
    assert not np.array_equal(a.unwrapped.model.row(0, 2), c.unwrapped.model.row(0, 2))


def test_step_cap_truncates() -> None:
    env = indoor.make("p1", max_steps=5)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(1)
    for i in range(5):
        obs, r, term, trunc, info = env.step(random_legal(rng, info["action_mask"]))
        if term:
            break
    assert term or trunc
    if not term:
        assert trunc and i == 4
    with pytest.raises(ValueError, match="call reset"):
        env.step(random_legal(rng, info["action_mask"]))


def test_info_and_render() -> None:
    env = indoor.make("v2", render_mode="ansi")
    obs, info = env.reset(seed=0)
    model = env.model
    assert info["state"] == model.states[int(obs)]
    np.testing.assert_array_equal(info["action_mask"], model.legal[int(obs)].astype(np.int8))
    text = env.render()
    assert text.splitlines()[0] == "%%%%%%%" and "P" in text and "G" in text
    pic = indoor.make("v2", render_mode="rgb_array")
    pic.reset(seed=0)
    frame = pic.render()
    assert frame.shape == (7 * 8, 7 * 8, 3) and frame.dtype == np.uint8


def test_grid_is_the_dqn_channels() -> None:
    env = indoor.make("v2", obs="grid")
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 7, 7)
    # "pacman=5,1 ghost=1,2 food=5,2;1,5": col,row.
    assert obs[2, 1, 5] == 1 and obs[2].sum() == 1
    assert obs[3, 2, 1] == 1 and obs[3].sum() == 1
    assert obs[1, 2, 5] == 1 and obs[1, 5, 1] == 1 and obs[1].sum() == 2
    assert obs[0, 0].all() and obs[0, 1, 1:6].sum() == 0


def chi_square_against_model(env: gym.Env, steps: int, seed: int) -> tuple[float, int]:
    """Plays random legal actions; returns the p-value of the observed successor counts of
    every (state, action) row against the model (cells with expected count < 5 pooled per
    row) and the number of rows tested."""
    u = env.unwrapped
    model = u.model
    rng = np.random.default_rng(seed)
    counts: dict[tuple[int, int], Counter[int]] = {}
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        s = int(obs)
        a = random_legal(rng, info["action_mask"])
        obs, _, term, trunc, info = env.step(a)
        counts.setdefault((s, a), Counter())[int(obs)] += 1
        if term or trunc:
            obs, info = env.reset()
    statistic, dof, rows = 0.0, 0, 0
    for (s, a), c in counts.items():
        n = sum(c.values())
        if n < 20:
            continue
        p = model.row(s, a)
        observed = np.zeros(len(p))
        for j, k in c.items():
            observed[j] = k
        expected = n * p
        big = expected >= 5
        if big.sum() < 1:
            continue
        o = list(observed[big]) + [observed[~big].sum()]
        e = list(expected[big]) + [expected[~big].sum()]
        if e[-1] < 1e-12:
            assert o[-1] == 0, f"row {(s, a)}: successors the model gives no probability"
            o, e = o[:-1], e[:-1]
        if len(e) < 2:
            continue
        o_arr, e_arr = np.array(o), np.array(e)
        statistic += float(((o_arr - e_arr) ** 2 / e_arr).sum())
        dof += len(e) - 1
        rows += 1
    return float(stats.chi2.sf(statistic, dof)), rows


@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_step_frequencies_match_the_model(sigma: float) -> None:
    env = gym.make("indoor/PacManV3-v0", sigma=sigma, noise_seed=0)
    p, rows = chi_square_against_model(env, 100_000, seed=12345)
    assert rows > 100
    assert p > 1e-3, f"chi-square p = {p} over {rows} rows"


def test_chi_square_catches_a_wrong_model() -> None:
    # The same test against another draw's model fails: the check has power.
    env = gym.make("indoor/PacManV3-v0", sigma=0.5, noise_seed=0)
    env.unwrapped.__dict__["model"] = indoor.mdp("v3", sigma=0.5, noise_seed=1)
    p, _ = chi_square_against_model(env, 100_000, seed=12345)
    assert p < 1e-6
