"""Training in-process: the engine's tabular agents on every core, without the GIL, the same
numbers as ``indoor train --json`` for the same arguments."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import numpy.typing as npt

from . import _native

#: The protocol's keys and defaults (those of ``indoor train``: 100 blocks of 10 episodes,
#: 10 test episodes per target after each block, a cap of 1000 steps).
PROTOCOL_DEFAULTS: dict[str, int] = {"blocks": 100, "block_size": 10, "test_episodes": 10, "max_steps": 1000}

#: Calls this long or longer (in runs × episodes × targets) show a progress bar.
PROGRESS_WORK = 20_000


@dataclass(frozen=True)
class TargetCurves:
    """The test curves of every seed on one target."""

    target: str
    #: (seeds, blocks): the mean test return after each block.
    scores: npt.NDArray[np.float64]
    #: Test episodes cut by the step cap, per seed.
    truncated: npt.NDArray[np.int64]
    #: Per block, the mean over seeds and its SEM, as the engine computes them.
    curve_mean: npt.NDArray[np.float64]
    curve_sem: npt.NDArray[np.float64]

    @property
    def final(self) -> npt.NDArray[np.float64]:
        """Each seed's score after the last block."""
        return self.scores[:, -1]


@dataclass(frozen=True)
class TrainResult:
    layout: str
    train: str
    agent: str
    fidelity: str
    seeds: int
    #: Target name (``layout/dynamics/sigma``) -> its curves, in the order asked for.
    targets: dict[str, TargetCurves]
    #: (seeds, episodes): the return of every training episode.
    train_returns: npt.NDArray[np.float64]
    train_truncated: npt.NDArray[np.int64]
    steps: int
    seconds: float
    extra: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, target: str) -> TargetCurves:
        return self.targets[target]


def _targets(test_on: Iterable[str | tuple[str, float]] | None, layout: str) -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    for t in test_on or []:
        if isinstance(t, str):
            parts = t.split("/")
            if len(parts) == 1:
                out.append((parts[0], 0.0))
            elif len(parts) == 2:
                try:
                    out.append((parts[0], float(parts[1])))
                except ValueError:
                    raise ValueError(f"test_on {t!r}: sigma {parts[1]!r} is not a number") from None
            elif len(parts) == 3 and parts[0] == layout:
                out.append((parts[1], float(parts[2])))
            else:
                raise ValueError(f"test_on {t!r}: write DYNAMICS/SIGMA, e.g. random/0.5")
        else:
            d, s = t
            out.append((str(d), float(s)))
    return out


def _toml_value(v: bool | int | float) -> str:
    """A DQN hyper-parameter as the sweep file's ``[dqn]`` table writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    raise ValueError(f"hyper value {v!r}: expected a number or a bool")


def train(
    layout: str,
    agent: str = "qlearning-boltzmann",
    dynamics: str | None = None,
    sigma: float = 0.0,
    seeds: int = 20,
    test_on: Iterable[str | tuple[str, float]] | None = None,
    fidelity: str = "exact",
    protocol: Mapping[str, int] | None = None,
    hyper: Mapping[str, float | int | bool] | None = None,
    sweep_seed: int = 1,
    progress: bool | Callable[[int, int], None] | None = None,
) -> TrainResult:
    """Trains ``seeds`` agents of type ``agent`` on (layout, dynamics, sigma) and tests each on
    every target of ``test_on`` (``"DYNAMICS/SIGMA"`` strings or (dynamics, sigma) pairs;
    default: the training world) after every block of the protocol.

    ``protocol`` keys: blocks, block_size, test_episodes, max_steps. ``hyper``: alpha, gamma,
    temperature (Boltzmann) or epsilon_first, epsilon_later (ε-greedy); for ``dqn-egreedy``
    the keys of a sweep file's ``[dqn]`` table (learning_rate, batch_size, learning_starts,
    authors_rewards, ...: docs/sweeps.md), its seeds trained together, batched. ``progress``: a bar
    (tqdm, where installed) on long calls by default, True or False to force, or a callable
    ``(runs_done, runs)``.
    """
    is_dqn = agent == "dqn-egreedy"
    p = dict(PROTOCOL_DEFAULTS)
    for k, v in (protocol or {}).items():
        if k not in p:
            raise ValueError(f"protocol key {k!r}: expected one of {', '.join(p)}")
        p[k] = int(v)
    targets = _targets(test_on, layout)
    callback: Callable[[int, int], None] | None = None
    bar = None
    if callable(progress):
        callback = progress
    else:
        work = seeds * p["blocks"] * (p["block_size"] + p["test_episodes"] * max(1, len(targets)))
        if progress or (progress is None and work >= PROGRESS_WORK):
            try:
                from tqdm.auto import tqdm

                bar = tqdm(total=seeds, desc=f"{agent} on {layout}", unit="seed")

                def callback(done: int, total: int) -> None:
                    bar.update(done - bar.n)

            except ImportError:
                callback = None
    try:
        raw = _native.train(
            str(layout),
            agent,
            dynamics,
            float(sigma),
            int(seeds),
            targets,
            fidelity,
            p["blocks"],
            p["block_size"],
            p["test_episodes"],
            p["max_steps"],
            int(sweep_seed),
            [] if is_dqn else [(str(k), float(v)) for k, v in (hyper or {}).items()],
            callback,
            [f"{k}={_toml_value(v)}" for k, v in (hyper or {}).items()] if is_dqn else [],
        )
    finally:
        if bar is not None:
            bar.close()
    curves = {
        t["target"]: TargetCurves(
            target=t["target"],
            scores=t["scores"],
            truncated=t["truncated"],
            curve_mean=t["curve_mean"],
            curve_sem=t["curve_sem"],
        )
        for t in raw["targets"]
    }
    return TrainResult(
        layout=raw["layout"],
        train=raw["train"],
        agent=raw["agent"],
        fidelity=raw["fidelity"],
        seeds=raw["seeds"],
        targets=curves,
        train_returns=raw["train_returns"],
        train_truncated=raw["train_truncated"],
        steps=raw["steps"],
        seconds=raw["seconds"],
    )
