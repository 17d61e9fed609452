"""The gymnasium ids of the built-in layouts (configs/layouts/): one per layout."""

from __future__ import annotations

#: gymnasium id (without the ``indoor/`` namespace) -> built-in layout name. Each id is
#: gymnasium's ``Name-vN``: the layout in the name, the environment's version after it.
IDS: dict[str, str] = {
    "PacManV2-v0": "v2",
    "PacManV3-v0": "v3",
    "PacManV4-v0": "v4",
    "PongP1-v0": "p1",
    "PongP2-v0": "p2",
    "BreakoutB1-v0": "b1",
    "BreakoutB2-v0": "b2",
    "BreakoutB3-v0": "b3",
}

#: The ids of 0.2.0 to 0.5.0 -> the id that replaced them (0.5.1). gymnasium read
#: "PacMan-v2" .. "PacMan-v4" as three versions of one environment and warned that the
#: first two were out of date; they are three layouts, none newer than another.
RENAMED: dict[str, str] = {
    "PacMan-v2": "PacManV2-v0",
    "PacMan-v3": "PacManV3-v0",
    "PacMan-v4": "PacManV4-v0",
    "Pong-p1": "PongP1-v0",
    "Pong-p2": "PongP2-v0",
    "Breakout-b1": "BreakoutB1-v0",
    "Breakout-b2": "BreakoutB2-v0",
    "Breakout-b3": "BreakoutB3-v0",
}
