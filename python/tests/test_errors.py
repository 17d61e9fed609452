"""Bad input becomes a ValueError carrying the engine's message; a panic a RuntimeError."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import indoor
from indoor import _native


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"layout": "v9"}, r'unknown layout "v9": not a built-in layout \(v2, v3, v4, p1, p2, b1, b2, b3\)'),
        ({"layout": "v2", "dynamics": "sideways"}, r'unknown dynamics "sideways"'),
        ({"layout": "v2", "dynamics": "directional:2"}, r"probability must be a number in \[0, 1\]"),
        ({"layout": "b1", "dynamics": "random"}, r"does not fit breakout: breakout allows deterministic"),
        ({"layout": "v2", "fidelity": "fast"}, r"fidelity: .*fast"),
        ({"layout": "v2", "obs": "pixels"}, r"unknown observation mode 'pixels'"),
        ({"layout": "v2", "sigma": -0.1}, r"sigma must be a finite number >= 0 .* got -0.1"),
        ({"layout": "v2", "sigma": float("nan")}, r"sigma must be a finite number >= 0 .* got NaN"),
        ({"layout": "v2", "sigma": float("inf")}, r"sigma must be a finite number >= 0 .* got inf"),
        ({"layout": "v2", "noise_seed": -1}, r"noise_seed must be an integer >= 0"),
        ({"layout": "v2", "render_mode": "human"}, r"unknown render_mode 'human'"),
    ],
)
def test_bad_worlds(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        indoor.make(**kwargs)  # type: ignore[arg-type]


def test_a_layout_file_of_ones_own(tmp_path: Path) -> None:
    good = tmp_path / "mine.lay"
    good.write_text("%%%%%\n%P .%\n%  G%\n%%%%%\n")
    env = indoor.make(str(good))
    obs, info = env.reset(seed=0)
    assert info["state"].startswith("pacman=1,1")
    bad = tmp_path / "bad.lay"
    bad.write_text("%%%%%\n%P .%\n%  G%%\n%%%%%\n")
    with pytest.raises(ValueError, match=r"bad.lay:3:6: malformed layout: row has 6 cells but the first row has 5"):
        indoor.make(str(bad))


def test_illegal_and_out_of_space_actions_name_state_and_legal_actions() -> None:
    env = gym.make("indoor/PacManV2-v0")
    obs, info = env.reset(seed=0)
    illegal = int(np.flatnonzero(info["action_mask"] == 0)[0])
    with pytest.raises(
        ValueError,
        match=rf"action {illegal} \(\w+\) is not legal in state 0 \(pacman=5,1 ghost=1,2 food=5,2;1,5\); legal actions: 1 \(South\), 3 \(West\)",
    ):
        env.step(illegal)
    with pytest.raises(ValueError, match=r"action 7 \(not an action of pacman: 0 .. 3\)"):
        env.unwrapped.step(7)
    with pytest.raises(ValueError, match=r"action -1"):
        env.unwrapped.step(-1)


def test_a_panic_is_an_exception_not_a_crash() -> None:
    with pytest.raises(RuntimeError, match="internal error in the indoor engine.*boom"):
        _native._panic_inside("boom")
    # The interpreter and the engine go on.
    assert indoor.make("b3").reset(seed=0)[0] == 0
