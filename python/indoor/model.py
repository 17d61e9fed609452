"""The explicit model of a world as NumPy arrays.

Rows of the transition table are ``state * num_actions + action`` (CSR: ``indptr``,
``next_state``, ``probability``, ``reward``); a row is empty where the action is illegal or
the state terminal. Noise-free, the table is the sparse standard one of ``indoor export``;
noisy (σ > 0), it is the whole δ-environment, which is dense (every live row reaches every
state), so it is built only up to ``max_entries`` entries: past that, read rows one at a time
with :meth:`Model.row`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ._native import NativeWorld

if TYPE_CHECKING:
    import scipy.sparse

#: The largest noisy (dense) table built whole, in entries (rows × states), as `indoor export`.
DEFAULT_MAX_ENTRIES = 5_000_000


@dataclass(frozen=True)
class OptimalValues:
    """Optimal values by the engine's dynamic programming."""

    #: V*(s), discounted at ``gamma`` (0 on terminal states).
    v: npt.NDArray[np.float64]
    #: Q*(s, a), discounted; NaN where the action is illegal.
    q: npt.NDArray[np.float64]
    #: The optimal expected undiscounted return from each state within ``horizon`` steps.
    returns: npt.NDArray[np.float64]
    gamma: float
    horizon: int

    @property
    def r_star(self) -> float:
        """R*: the optimal expected undiscounted return from the start state."""
        return float(self.returns[0])


class Model:
    """The explicit MDP of a world (its δ-environment if σ > 0)."""

    def __init__(self, world: NativeWorld, max_entries: int = DEFAULT_MAX_ENTRIES) -> None:
        problem = world.model_problem
        if problem is not None:
            raise ValueError(problem)
        self.world = world
        self.max_entries = max_entries
        self.name: str = world.name
        self.num_states: int = world.num_states
        self.num_actions: int = world.num_actions
        self.action_names: list[str] = world.action_names
        self.sigma: float = world.sigma
        self.noise_seed: int = world.noise_seed

    def __repr__(self) -> str:
        noise = f", sigma {self.sigma}, noise_seed {self.noise_seed}" if self.sigma > 0 else ""
        return f"Model({self.name}: {self.num_states} states, {self.num_actions} actions{noise})"

    @cached_property
    def states(self) -> list[str]:
        """Each state's text, as in states.csv."""
        return self.world.state_texts()

    @cached_property
    def kinds(self) -> list[str]:
        """Each state's kind: ``live``, ``win`` or ``lose``."""
        return self.world.state_kinds()

    @cached_property
    def items(self) -> npt.NDArray[np.uint32]:
        """Food or bricks left in each state."""
        return self.world.items()

    @cached_property
    def terminal(self) -> npt.NDArray[np.bool_]:
        return np.array([k != "live" for k in self.kinds], dtype=bool)

    @cached_property
    def legal(self) -> npt.NDArray[np.bool_]:
        """(num_states, num_actions): the legal actions of each state."""
        return self.world.legal_mask()

    @cached_property
    def start(self) -> npt.NDArray[np.float64]:
        """The start distribution: every episode starts in state 0."""
        d = np.zeros(self.num_states)
        d[0] = 1.0
        return d

    @cached_property
    def _table(
        self,
    ) -> tuple[
        npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]
    ]:
        return self.world.noisy_table(self.max_entries)

    @property
    def indptr(self) -> npt.NDArray[np.int64]:
        return self._table[0]

    @property
    def next_state(self) -> npt.NDArray[np.int64]:
        return self._table[1]

    @property
    def probability(self) -> npt.NDArray[np.float64]:
        return self._table[2]

    @property
    def reward(self) -> npt.NDArray[np.float64]:
        return self._table[3]

    def transition_matrix(self) -> scipy.sparse.csr_matrix:
        """T as a scipy.sparse matrix of shape (num_states * num_actions, num_states)."""
        import scipy.sparse

        return scipy.sparse.csr_matrix(
            (self.probability, self.next_state, self.indptr),
            shape=(self.num_states * self.num_actions, self.num_states),
        )

    def reward_matrix(self) -> scipy.sparse.csr_matrix:
        """r(s, a, s') on the same pattern as :meth:`transition_matrix`."""
        import scipy.sparse

        return scipy.sparse.csr_matrix(
            (self.reward, self.next_state, self.indptr),
            shape=(self.num_states * self.num_actions, self.num_states),
        )

    @cached_property
    def P(self) -> list[dict[int, list[tuple[float, int, float, bool]]]]:
        """toy_text's form: ``P[s][a] = [(p, s', r, terminated), ...]``; an illegal action's
        list, and every action's of a terminal state, is empty (see :attr:`legal`)."""
        indptr, nxt, prob, rew = self._table
        terminal = self.terminal
        out: list[dict[int, list[tuple[float, int, float, bool]]]] = []
        a_n = self.num_actions
        for s in range(self.num_states):
            row: dict[int, list[tuple[float, int, float, bool]]] = {}
            for a in range(a_n):
                lo, hi = indptr[s * a_n + a], indptr[s * a_n + a + 1]
                row[a] = [
                    (float(prob[e]), int(nxt[e]), float(rew[e]), bool(terminal[nxt[e]]))
                    for e in range(lo, hi)
                ]
            out.append(row)
        return out

    def row(self, state: int, action: int) -> npt.NDArray[np.float64]:
        """T(. | state, action) as a dense vector over the states (any size of world)."""
        return self.world.row(int(state), int(action))

    def rewards_from(self, state: int) -> npt.NDArray[np.float64]:
        """r(state, s') for every s' (the reward does not depend on the action)."""
        return self.world.rewards_from(int(state))

    def dense(self) -> npt.NDArray[np.float64]:
        """T as a dense (num_states, num_actions, num_states) array (zero rows for illegal
        actions and terminal states); refused, naming the size, above ``max_entries``."""
        entries = self.num_states * self.num_actions * self.num_states
        if entries > self.max_entries:
            raise ValueError(
                f"the dense matrix of {self.name} has {self.num_states} x {self.num_actions} x "
                f"{self.num_states} = {entries} entries, more than max_entries {self.max_entries}: "
                "raise max_entries, or read rows with model.row(s, a)"
            )
        out = np.zeros((self.num_states * self.num_actions, self.num_states))
        indptr, nxt, prob, _ = self._table
        rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
        np.add.at(out, (rows, nxt), prob)
        return out.reshape(self.num_states, self.num_actions, self.num_states)

    def optimal_values(self, gamma: float = 0.9, horizon: int | None = None) -> OptimalValues:
        """V* and Q* discounted at ``gamma`` (the agents' 0.9), and the optimal undiscounted
        returns within ``horizon`` steps (default: the world's step cap), whose start value
        is R*."""
        h = self.world.max_steps if horizon is None else int(horizon)
        v, q, r = self.world.optimal_values(gamma, h)
        return OptimalValues(v=v, q=q, returns=r, gamma=gamma, horizon=h)

    def as_dict(self) -> dict[str, Any]:
        """Everything as plain arrays and lists (for saving with ``np.savez``)."""
        return {
            "states": self.states,
            "kinds": self.kinds,
            "action_names": self.action_names,
            "indptr": self.indptr,
            "next_state": self.next_state,
            "probability": self.probability,
            "reward": self.reward,
        }
