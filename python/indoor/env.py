"""A world of the engine as a gymnasium 1.x environment, one step at a time."""

from __future__ import annotations

from functools import cached_property
from typing import Any, Callable, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from ._native import NativeEnv, NativeWorld
from .model import Model

#: Observation modes: the state index of ``indoor export``, or the grid of channels.
OBS_MODES = ("state", "grid")

#: The characters of ``render_mode="ansi"`` per channel (channel 0, the walls, first; a later
#: channel draws over an earlier one).
_CHARS: dict[str, str] = {
    "wall": "%",
    "food": ".",
    "pacman": "P",
    "ghost": "G",
    "agent_paddle": "|",
    "computer_paddle": "!",
    "ball": "o",
    "brick": "B",
    "paddle": "=",
}

#: The colours of ``render_mode="rgb_array"`` per channel.
_COLOURS: dict[str, tuple[int, int, int]] = {
    "wall": (40, 40, 160),
    "food": (240, 240, 240),
    "pacman": (250, 220, 0),
    "ghost": (230, 40, 40),
    "agent_paddle": (250, 220, 0),
    "computer_paddle": (230, 40, 40),
    "ball": (240, 240, 240),
    "brick": (230, 120, 40),
    "paddle": (250, 220, 0),
}

#: Pixels per cell in ``rgb_array`` pictures.
CELL_PIXELS = 8


class LegalActions(spaces.Discrete):
    """``Discrete(A)`` whose ``sample()`` without a mask draws a legal action (stepping an
    illegal action is an error): one of the current state's, or, for the first sample after
    the space is seeded, one of the start state's. Seeding a space starts its samples over,
    as for a new episode: gymnasium's checker seeds the space, samples, then resets the
    environment and steps that action. With a ``mask`` or a ``probability`` it is
    ``Discrete``'s sample."""

    def __init__(
        self, n: int, legal: Callable[[bool], npt.NDArray[np.int8]], seed: int | None = None
    ) -> None:
        self._legal = legal
        self._fresh = False
        super().__init__(n, seed=seed)

    def seed(self, seed: int | None = None) -> int:  # type: ignore[override]
        self._fresh = True
        return super().seed(seed)

    def sample(  # type: ignore[override]
        self, mask: npt.NDArray[np.int8] | None = None, probability: npt.NDArray[np.float64] | None = None
    ) -> np.int64:
        if mask is None and probability is None:
            mask = self._legal(self._fresh)
            self._fresh = False
        return super().sample(mask=mask, probability=probability)


def check_obs(obs: str) -> str:
    if obs not in OBS_MODES:
        raise ValueError(f"unknown observation mode {obs!r}: expected one of {', '.join(OBS_MODES)}")
    return obs


def native_seed(rng: np.random.Generator) -> int:
    """The seed of the engine's episode stream drawn from a gymnasium ``np_random``."""
    return int(rng.integers(0, 2**63))


class IndoorEnv(gym.Env[Any, np.int64]):
    """One world of the engine: PacMan, Pong or Breakout on a layout, with its dynamics, its
    δ noise (σ and the draw ``noise_seed`` names), its fidelity variants and its step cap.

    ``obs="state"``: ``Discrete(num_states)``, the state index of ``indoor export``.
    ``obs="grid"``: a uint8 ``Box`` of channels × height × width.
    ``info["action_mask"]`` holds the legal actions (int8, 1 = legal) and ``info["state"]``
    the state's text as in states.csv. Rewards, ``terminated`` and ``truncated`` (the step
    cap) are the engine's.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        layout: str = "v2",
        dynamics: str | None = None,
        sigma: float = 0.0,
        noise_seed: int = 0,
        fidelity: str = "exact",
        obs: str = "state",
        max_steps: int | None = None,
        render_mode: str | None = None,
        world: NativeWorld | None = None,
    ) -> None:
        self.obs_mode = check_obs(obs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}: expected one of {', '.join(self.metadata['render_modes'])}"
            )
        self.render_mode = render_mode
        self.world = world if world is not None else make_world(layout, dynamics, sigma, noise_seed, fidelity, max_steps)
        self._env = NativeEnv(self.world)
        self._seeded = False
        w = self.world
        self._masks = w.legal_mask().astype(np.int8)
        masks, native = self._masks, self._env
        self.action_space = LegalActions(w.num_actions, lambda fresh: masks[0 if fresh else native.state])
        self._texts = w.state_texts()
        self._channels = w.channels
        if self.obs_mode == "state":
            self.observation_space: spaces.Space[Any] = spaces.Discrete(w.num_states)
        else:
            shape = (len(self._channels), w.height, w.width)
            self.observation_space = spaces.Box(0, 1, shape=shape, dtype=np.uint8)

    @cached_property
    def model(self) -> Model:
        """The world's explicit model (its δ-environment if σ > 0)."""
        return Model(self.world)

    @cached_property
    def _grids(self) -> npt.NDArray[np.uint8]:
        return self.world.grid_observations()

    def _obs(self, s: int) -> Any:
        if self.obs_mode == "state":
            return np.int64(s)
        return self._grids[s].copy()

    def _info(self, s: int) -> dict[str, Any]:
        return {"action_mask": self._masks[s].copy(), "state": self._texts[s]}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self._env.seed(native_seed(self.np_random))
            self._seeded = True
        s = self._env.reset()
        return self._obs(s), self._info(s)

    def step(self, action: np.int64 | int) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        s, r, terminated, truncated = self._env.step(int(action))
        return self._obs(s), r, terminated, truncated, self._info(s)

    def render(self) -> str | npt.NDArray[np.uint8] | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the environment with render_mode='ansi' or 'rgb_array'")
            return None
        grid = self._grids[self._env.state]
        if self.render_mode == "ansi":
            return render_ansi(grid, self._channels)
        return render_rgb(grid, self._channels)


def make_world(
    layout: str,
    dynamics: str | None = None,
    sigma: float = 0.0,
    noise_seed: int = 0,
    fidelity: str = "exact",
    max_steps: int | None = None,
) -> NativeWorld:
    """The engine's world; variants that do not act on it are named in a warning."""
    import warnings

    try:
        sigma = float(sigma)
    except (TypeError, ValueError):
        raise ValueError(f"sigma must be a number, got {sigma!r}") from None
    if isinstance(noise_seed, bool) or not isinstance(noise_seed, (int, np.integer)) or noise_seed < 0:
        raise ValueError(f"noise_seed must be an integer >= 0, got {noise_seed!r}")
    world = NativeWorld(str(layout), dynamics, sigma, int(noise_seed), fidelity, max_steps)
    inert = world.inert_variants
    if inert:
        warnings.warn(
            f"fidelity {fidelity}: no effect on the world {world.name} at sigma {world.sigma}: {', '.join(inert)}",
            stacklevel=3,
        )
    return world


def render_ansi(grid: npt.NDArray[np.uint8], channels: list[str]) -> str:
    _, h, w = grid.shape
    rows = [[" "] * w for _ in range(h)]
    for c, name in enumerate(channels):
        for r, col in zip(*np.nonzero(grid[c])):
            rows[r][col] = _CHARS[name]
    return "\n".join("".join(r) for r in rows) + "\n"


def render_rgb(grid: npt.NDArray[np.uint8], channels: list[str]) -> npt.NDArray[np.uint8]:
    _, h, w = grid.shape
    picture = np.zeros((h, w, 3), dtype=np.uint8)
    for c, name in enumerate(channels):
        picture[grid[c].astype(bool)] = _COLOURS[name]
    return np.kron(picture, np.ones((CELL_PIXELS, CELL_PIXELS, 1), dtype=np.uint8))
