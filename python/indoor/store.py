"""A sweep's store, read-only, as DataFrames: its runs, its curves (long form), the report's
summary and claims tables, and final scores in rliable's input form."""

from __future__ import annotations

import io
from os import PathLike
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from ._native import NativeStore

BACKENDS = ("pandas", "polars")


class Store:
    """A store opened read-only (store versions 1 to today's). Checksums are verified when it
    is opened; damage, a file that is not an indoor store, or a newer version raise
    :class:`indoor.StoreError` with the engine's message."""

    def __init__(self, path: str | PathLike[str], backend: str = "pandas") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        self.backend = backend
        self._store = NativeStore(str(path))
        self.path = self._store.path
        self.schema_version: int = self._store.schema_version

    def __repr__(self) -> str:
        return f"Store({str(self.path)!r}, schema version {self.schema_version})"

    def info(self) -> dict[str, Any]:
        return dict(self._store.info())

    def _frame(self, data: dict[str, Any] | pd.DataFrame) -> Any:
        frame = data if isinstance(data, pd.DataFrame) else pd.DataFrame(data)
        if self.backend == "polars":
            import polars as pl

            return pl.from_pandas(frame)
        return frame

    def runs(self) -> Any:
        """One row per run: run, job, run_index, train, layout, dynamics, sigma, agent,
        fidelity, hyper, seed, identity, steps, train_truncated, states_visited. ``hyper`` is
        the hyper-parameter set the run is stored under (None when the sweep names no sets;
        a set that trains an agent as an earlier set does shares that set's runs, see
        :meth:`hyper_sets`)."""
        return self._frame(self._store.run_columns())

    def hyper_sets(self) -> Any:
        """The sweep's hyper-parameter sets, one row each (none without sets): name, alpha,
        gamma, temperature, epsilon_first, epsilon_later, blocks, and reference (the set the
        report shows in full: the sweep's own values, else the first)."""
        sets = self._store.hyper_sets()
        columns = ["name", "alpha", "gamma", "temperature", "epsilon_first", "epsilon_later", "blocks", "reference"]
        frame = pd.DataFrame([{k: s[k] for k in columns} for s in sets], columns=columns)
        return self._frame(frame.astype({"blocks": "int64", "reference": "bool"}))

    def _runs_of_set(self, runs: pd.DataFrame, hyper: str | None) -> pd.DataFrame:
        """The runs that train as set ``hyper`` does (every run without sets)."""
        sets = {s["name"]: s["runs_stored_under"] for s in self._store.hyper_sets()}
        if not sets:
            if hyper is not None:
                raise ValueError(f"hyper={hyper!r}: the sweep names no hyper-parameter sets")
            return runs
        if hyper is None:
            raise ValueError(
                f"the sweep runs {len(sets)} hyper-parameter sets: name one with hyper=... (Store.hyper_sets() lists them)"
            )
        if hyper not in sets:
            raise ValueError(f"no hyper-parameter set {hyper!r} in the sweep (Store.hyper_sets() lists its {len(sets)})")
        under = sets[hyper]
        return runs[[under.get(a) == h for a, h in zip(runs.agent, runs.hyper)]]

    def curves(self) -> Any:
        """Long form: run, side (L if the run trained on the target, else G), target, block
        (from 1), score."""
        return self._frame(self._store.curve_columns())

    def summary(self) -> Any:
        """The report's summary table (summary.csv), one row per cell and variant set (and
        hyper-parameter set: column ``hyper``, when the sweep names sets)."""
        return self._frame(pd.read_csv(io.StringIO(self._store.summary_csv())))

    def claims(self) -> Any:
        """The report's claims table (claims.csv), one row per claim and variant set."""
        return self._frame(pd.read_csv(io.StringIO(self._store.claims_csv())))

    def scores(
        self, block: int = -1, side: str | None = None, hyper: str | None = None
    ) -> dict[str, npt.NDArray[np.float64]]:
        """rliable's input: ``{agent: ndarray[runs, tasks]}``, the score after ``block``
        (default: the last) of each run (seed) on each task (target), agents named
        ``AGENT/L`` and ``AGENT/G`` (or only one side); rows are seeds, columns the targets in
        sorted order. A seed missing on a task is NaN; several runs of one seed, agent and side
        on one task (G agents trained in different worlds) are averaged. A sweep with
        hyper-parameter sets needs ``hyper``, the set whose runs to take (runs of different
        sets are never pooled)."""
        runs = self._runs_of_set(pd.DataFrame(self._store.run_columns()), hyper)
        curves = pd.DataFrame(self._store.curve_columns())
        if side is not None:
            if side not in ("L", "G"):
                raise ValueError(f"side must be 'L' or 'G', got {side!r}")
            curves = curves[curves.side == side]
        blocks = curves.groupby(["run", "target"]).block.transform("max")
        pick = blocks if block == -1 else block
        if block != -1 and block < 1:
            raise ValueError(f"block counts from 1 (or -1 for the last), got {block}")
        chosen = curves[curves.block == pick].merge(runs[["run", "agent", "seed"]], on="run")
        out: dict[str, npt.NDArray[np.float64]] = {}
        for (agent, s), part in chosen.groupby(["agent", "side"]):
            table = part.pivot_table(index="seed", columns="target", values="score", aggfunc="mean")
            out[f"{agent}/{s}"] = table.sort_index(axis=0).sort_index(axis=1).to_numpy(dtype=float)
        return out


def open_store(path: str | PathLike[str], backend: str = "pandas") -> Store:
    """Opens a sweep's store read-only (see :class:`Store`)."""
    return Store(path, backend=backend)
