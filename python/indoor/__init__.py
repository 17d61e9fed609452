"""The Indoor-Training Effect engine for Python.

Gymnasium environments of every world of the engine (``gymnasium.make("indoor/PacManV2-v0",
sigma=0.1)``, registered when this package is imported), their explicit model as NumPy
arrays (``env.unwrapped.model``, :func:`mdp`), a native vector environment
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``), in-process training
(:func:`train`) and sweep stores as DataFrames (:func:`open_store`).
"""

from __future__ import annotations

import warnings as _warnings
from collections.abc import Callable

import gymnasium as _gym

from . import _native
from ._layouts import IDS, RENAMED
from ._native import StoreError, sweep_noise_seed
from .env import IndoorEnv, make_world
from .model import DEFAULT_MAX_ENTRIES, Model, OptimalValues
from .store import Store, open_store
from .train import TargetCurves, TrainResult, train
from .vector import IndoorVectorEnv

__version__: str = _native.VERSION

__all__ = [
    "IDS",
    "IndoorEnv",
    "IndoorVectorEnv",
    "Model",
    "OptimalValues",
    "RENAMED",
    "Store",
    "StoreError",
    "TargetCurves",
    "TrainResult",
    "builtin_layouts",
    "make",
    "make_vec",
    "mdp",
    "open_store",
    "sweep_noise_seed",
    "train",
]


def builtin_layouts() -> list[str]:
    """The built-in layouts' names (those of configs/layouts/)."""
    return list(_native.builtin_layouts())


def make(
    layout: str,
    dynamics: str | None = None,
    sigma: float = 0.0,
    noise_seed: int = 0,
    fidelity: str = "exact",
    obs: str = "state",
    max_steps: int | None = None,
    render_mode: str | None = None,
) -> IndoorEnv:
    """The environment of a built-in layout or a layout file of one's own (a .lay path)."""
    return IndoorEnv(layout, dynamics, sigma, noise_seed, fidelity, obs, max_steps, render_mode)


def make_vec(layout: str, num_envs: int, **kwargs: object) -> IndoorVectorEnv:
    """The native vector environment of a built-in layout or a layout file."""
    return IndoorVectorEnv(num_envs, layout, **kwargs)  # type: ignore[arg-type]


def mdp(
    layout: str,
    dynamics: str | None = None,
    sigma: float = 0.0,
    noise_seed: int = 0,
    fidelity: str = "exact",
    max_steps: int | None = None,
    max_entries: int = DEFAULT_MAX_ENTRIES,
) -> Model:
    """The explicit model of a world, as ``indoor export`` writes it."""
    return Model(make_world(layout, dynamics, sigma, noise_seed, fidelity, max_steps), max_entries)


def _renamed(old: str, new: str, vector: bool) -> Callable[..., object]:
    """The entry point of an id of 0.5.0 and before: the environment of its new id, with a
    DeprecationWarning that names it."""

    def entry_point(*args: object, **kwargs: object) -> object:
        _warnings.warn(
            f"indoor/{old} is indoor/{new} since indoor 0.5.1; the old id goes in a later version",
            DeprecationWarning,
            stacklevel=3,
        )
        if vector:
            return IndoorVectorEnv(*args, **kwargs)  # type: ignore[arg-type]
        return IndoorEnv(*args, **kwargs)  # type: ignore[arg-type]

    return entry_point


def _register() -> None:
    # gymnasium reads the old "PacMan-v2" .. "PacMan-v4" as versions of one environment and
    # calls the first two out of date, which they are not: their own warning says what to use.
    _warnings.filterwarnings("ignore", message=r".*The environment indoor/PacMan-v\d is out of date")
    for env_id, layout in IDS.items():
        full = f"indoor/{env_id}"
        if full in _gym.registry:
            continue
        _gym.register(
            id=full,
            entry_point="indoor.env:IndoorEnv",
            vector_entry_point="indoor.vector:IndoorVectorEnv",
            kwargs={"layout": layout},
        )
    for old, new in RENAMED.items():
        if f"indoor/{old}" in _gym.registry:
            continue
        _gym.register(
            id=f"indoor/{old}",
            entry_point=_renamed(old, new, vector=False),
            vector_entry_point=_renamed(old, new, vector=True),
            kwargs={"layout": IDS[new]},
        )


_register()
