"""Type stubs of the native module (python/src/*.rs)."""

from os import PathLike
from typing import Any, Callable

import numpy as np
import numpy.typing as npt

VERSION: str

class StoreError(Exception): ...

def sweep_noise_seed(sweep_seed: int, k: int) -> int: ...
def builtin_layouts() -> list[str]: ...
def _panic_inside(message: str) -> None: ...

_Csr = tuple[
    npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]
]

class NativeWorld:
    name: str
    layout: str
    layout_text: str
    game: str
    dynamics: str
    fidelity: str
    inert_variants: list[str]
    sigma: float
    noise_seed: int
    max_steps: int
    identity: str
    width: int
    height: int
    num_states: int
    num_actions: int
    action_names: list[str]
    channels: list[str]
    model_problem: str | None
    def __init__(
        self,
        layout: str,
        dynamics: str | None = None,
        sigma: float = 0.0,
        noise_seed: int = 0,
        fidelity: str = "exact",
        max_steps: int | None = None,
    ) -> None: ...
    def state_texts(self) -> list[str]: ...
    def state_kinds(self) -> list[str]: ...
    def items(self) -> npt.NDArray[np.uint32]: ...
    def legal_mask(self) -> npt.NDArray[np.bool_]: ...
    def grid_observations(self) -> npt.NDArray[np.uint8]: ...
    def standard_table(self) -> _Csr: ...
    def noisy_table(self, max_entries: int) -> _Csr: ...
    def row(self, state: int, action: int) -> npt.NDArray[np.float64]: ...
    def rewards_from(self, state: int) -> npt.NDArray[np.float64]: ...
    def optimal_values(
        self, gamma: float = 0.9, horizon: int | None = None
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...

class NativeEnv:
    state: int
    steps: int
    def __init__(self, world: NativeWorld) -> None: ...
    def seed(self, seed: int) -> None: ...
    def reset(self) -> int: ...
    def step(self, action: int) -> tuple[int, float, bool, bool]: ...

class NativeVecEnv:
    num_envs: int
    def __init__(self, world: NativeWorld, num_envs: int, noise_seeds: list[int] | None = None) -> None: ...
    def seed(self, seeds: list[int]) -> None: ...
    def reset(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int8]]: ...
    def step(
        self, actions: npt.NDArray[np.int64]
    ) -> tuple[
        npt.NDArray[np.int64],
        npt.NDArray[np.float64],
        npt.NDArray[np.bool_],
        npt.NDArray[np.bool_],
        npt.NDArray[np.int8],
    ]: ...

class NativeStore:
    path: str
    schema_version: int
    def __init__(self, path: str | PathLike[str]) -> None: ...
    def info(self) -> dict[str, Any]: ...
    def run_columns(self) -> dict[str, Any]: ...
    def curve_columns(self) -> dict[str, Any]: ...
    # summary.csv as text: one row per cell, the columns of docs/report.md (the t-tests and
    # verdict, the rank statistics: Mann-Whitney, P(G > L), IQMs, win shares, ...).
    def summary_csv(self) -> str: ...
    def claims_csv(self) -> str: ...

def train(
    layout: str,
    agent: str,
    dynamics: str | None = None,
    sigma: float = 0.0,
    seeds: int = 20,
    test_on: list[tuple[str, float]] = ...,
    fidelity: str = "exact",
    blocks: int = 100,
    block_size: int = 10,
    test_episodes: int = 10,
    max_steps: int = 1000,
    sweep_seed: int = 1,
    hyper: list[tuple[str, float]] = ...,
    progress: Callable[[int, int], None] | None = None,
    dqn: list[str] = ...,
) -> dict[str, Any]: ...
