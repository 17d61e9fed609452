"""The gymnasium ids of the built-in layouts (configs/layouts/): one per layout."""

from __future__ import annotations

#: gymnasium id (without the ``indoor/`` namespace) -> built-in layout name.
IDS: dict[str, str] = {
    "PacMan-v2": "v2",
    "PacMan-v3": "v3",
    "PacMan-v4": "v4",
    "Pong-p1": "p1",
    "Pong-p2": "p2",
    "Breakout-b1": "b1",
    "Breakout-b2": "b2",
    "Breakout-b3": "b3",
}
