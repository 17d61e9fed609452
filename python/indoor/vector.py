"""N sub-environments of one world stepped by the engine in one call (NumPy in and out,
without the GIL), with gymnasium 1.x's default autoreset (``NEXT_STEP``)."""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._native import NativeVecEnv
from .env import check_obs, make_world, native_seed
from .model import Model

#: How the sub-environments' δ draws are chosen.
NOISE_MODES = ("shared", "per-env")


class IndoorVectorEnv(VectorEnv[Any, npt.NDArray[np.int64], npt.NDArray[np.int64]]):
    """``num_envs`` sub-environments of one world (the arguments of :class:`indoor.IndoorEnv`).

    Each sub-environment has its own episode stream: ``reset(seed=k)`` seeds sub-environment
    i as ``IndoorEnv.reset(seed=k + i)`` does, so its episodes are those of a
    ``SyncVectorEnv`` of single environments. ``noise="shared"`` (default) gives every
    sub-environment the δ draw of ``noise_seed``; ``noise="per-env"`` gives sub-environment i
    the draw of ``noise_seed + i``. ``infos["action_mask"]`` is an (N, A) int8 array and
    ``infos["state"]`` the states' texts, stacked as ``SyncVectorEnv`` stacks them.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        layout: str = "v2",
        dynamics: str | None = None,
        sigma: float = 0.0,
        noise_seed: int = 0,
        fidelity: str = "exact",
        obs: str = "state",
        max_steps: int | None = None,
        noise: str = "shared",
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError("the native vector environment does not render; render a single IndoorEnv")
        self.obs_mode = check_obs(obs)
        if noise not in NOISE_MODES:
            raise ValueError(f"unknown noise mode {noise!r}: expected one of {', '.join(NOISE_MODES)}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.world = make_world(layout, dynamics, sigma, noise_seed, fidelity, max_steps)
        seeds = None
        if noise == "per-env" and self.world.sigma > 0:
            seeds = [int(noise_seed) + i for i in range(self.num_envs)]
        self._env = NativeVecEnv(self.world, self.num_envs, seeds)
        self._seeded = False
        w = self.world
        self._texts = np.array(w.state_texts(), dtype=object)
        self._all = np.ones(self.num_envs, dtype=bool)
        self.single_action_space = spaces.Discrete(w.num_actions)
        if self.obs_mode == "state":
            self.single_observation_space: spaces.Space[Any] = spaces.Discrete(w.num_states)
            self._grids: npt.NDArray[np.uint8] | None = None
        else:
            self._grids = w.grid_observations()
            self.single_observation_space = spaces.Box(0, 1, shape=self._grids.shape[1:], dtype=np.uint8)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

    @cached_property
    def model(self) -> Model:
        """The world's explicit model (of the shared δ draw)."""
        return Model(self.world)

    def _obs(self, states: npt.NDArray[np.int64]) -> Any:
        return states if self._grids is None else self._grids[states]

    def _infos(self, states: npt.NDArray[np.int64], masks: npt.NDArray[np.int8]) -> dict[str, Any]:
        return {
            "action_mask": masks,
            "_action_mask": self._all,
            "state": self._texts[states],
            "_state": self._all,
        }

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None or not self._seeded:
            super().reset(seed=seed if isinstance(seed, int) else None)
            if isinstance(seed, int):
                seeds: list[int | None] = [seed + i for i in range(self.num_envs)]
            elif seed is None:
                seeds = [None] * self.num_envs
            else:
                if len(seed) != self.num_envs:
                    raise ValueError(f"{len(seed)} seeds for {self.num_envs} sub-environments")
                seeds = list(seed)
            self._env.seed(
                [native_seed(seeding.np_random(k)[0]) if k is not None else native_seed(self.np_random) for k in seeds]
            )
            self._seeded = True
        states, masks = self._env.reset()
        return self._obs(states), self._infos(states, masks)

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[Any, npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]]:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be {self.num_envs} integers, got an array of shape {a.shape} and dtype {a.dtype}")
        states, rewards, terminated, truncated, masks = self._env.step(a.astype(np.int64, copy=False))
        return self._obs(states), rewards, terminated, truncated, self._infos(states, masks)
