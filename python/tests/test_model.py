"""The explicit model against `indoor export` and `indoor mdp` of the same world."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import indoor


def read_export(cli: Any, tmp_path: Path, *args: str) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    out = tmp_path / "export"
    cli("export", *args, "--out", str(out))
    with open(out / "states.csv", newline="") as f:
        states = list(csv.DictReader(f))
    with open(out / "transitions.csv", newline="") as f:
        transitions = list(csv.DictReader(f))
    return states, transitions


@pytest.mark.parametrize(
    "layout,extra",
    [
        ("v3", []),
        ("b3", ["--sigma", "0.5", "--seed", "3"]),
        ("v2", ["--dynamics", "teleporting:0.5", "--fidelity", "teleport-noop"]),
        ("p1", ["--fidelity", "physics"]),
        ("b3", ["--sigma", "0.5", "--seed", "2", "--fidelity", "signed-noise"]),
    ],
)
def test_model_equals_indoor_export(cli: Any, tmp_path: Path, layout: str, extra: list[str]) -> None:
    states, transitions = read_export(cli, tmp_path, layout, *extra)
    kw: dict[str, Any] = {}
    it = iter(extra)
    for flag, value in zip(it, it):
        key = {"--sigma": "sigma", "--seed": "noise_seed", "--dynamics": "dynamics", "--fidelity": "fidelity"}[flag]
        kw[key] = float(value) if key == "sigma" else int(value) if key == "noise_seed" else value
    m = indoor.mdp(layout, **kw)
    assert m.num_states == len(states)
    assert m.states == [s["contents"] for s in states]
    assert m.kinds == [s["kind"] for s in states]
    assert list(m.items) == [int(s["items"]) for s in states]
    # The table, row by row in the export's order (state, then action in action order).
    a_n = m.num_actions
    rows = np.repeat(np.arange(len(m.indptr) - 1), np.diff(m.indptr))
    mine = [
        (int(r // a_n), m.action_names[r % a_n], int(j), float(p), float(w))
        for r, j, p, w in zip(rows, m.next_state, m.probability, m.reward)
    ]
    theirs = [
        (int(t["state"]), t["action"], int(t["next_state"]), float(t["probability"]), float(t["reward"]))
        for t in transitions
    ]
    assert mine == theirs


def test_scipy_and_toy_text_forms() -> None:
    m = indoor.mdp("v3", sigma=0.1, noise_seed=0)
    t = m.transition_matrix()
    assert t.shape == (m.num_states * m.num_actions, m.num_states)
    sums = np.asarray(t.sum(axis=1)).ravel().reshape(m.num_states, m.num_actions)
    np.testing.assert_allclose(sums[m.legal & ~m.terminal[:, None]], 1.0, atol=1e-12)
    assert np.all(sums[~m.legal] == 0)
    s, a = 5, int(np.flatnonzero(m.legal[5])[0])
    np.testing.assert_array_equal(t[s * m.num_actions + a].toarray().ravel(), m.row(s, a))
    p = m.P[s][a]
    assert sum(x[0] for x in p) == pytest.approx(1.0)
    assert all(r == m.rewards_from(s)[j] for _, j, r, _ in p)
    np.testing.assert_array_equal(m.dense()[s, a], m.row(s, a))


def test_dense_table_above_the_limit_is_an_error_naming_its_size() -> None:
    m = indoor.mdp("v2", sigma=0.5, max_entries=1000)
    with pytest.raises(ValueError, match=r"2874 rows x 982 states = 2822268 entries"):
        _ = m.indptr
    # Rows stay readable at any size.
    assert m.row(0, 1).shape == (982,)


def test_optimal_values_equal_indoor_mdp(cli: Any) -> None:
    for args, kw in [(["v3"], {}), (["v3", "--sigma", "0.5", "--seed", "1"], {"sigma": 0.5, "noise_seed": 1})]:
        ref = cli("mdp", *args, "--json")
        ov = indoor.mdp("v3", **kw).optimal_values()
        assert ov.v[0] == ref["v_star_discounted"]
        assert ov.r_star == ref["return_star"]


def test_optimal_values_satisfy_bellman() -> None:
    m = indoor.mdp("b3")
    ov = m.optimal_values(gamma=0.9)
    t, r = m.transition_matrix(), m.reward_matrix()
    expected = np.asarray(t.multiply(r).sum(axis=1)).ravel() + 0.9 * (t @ ov.v)
    q = expected.reshape(m.num_states, m.num_actions)
    live = ~m.terminal
    np.testing.assert_allclose(np.where(m.legal, q, -np.inf).max(axis=1)[live], ov.v[live], atol=1e-6)


def test_noise_per_episode_has_no_single_table() -> None:
    with pytest.raises(ValueError, match="noise-per-episode"):
        indoor.mdp("v3", sigma=0.5, fidelity="noise-per-episode")
    # Noise-free, the variant does nothing: the table is there.
    with pytest.warns(UserWarning, match="no effect"):
        assert indoor.mdp("v3", fidelity="noise-per-episode").num_states == 466
