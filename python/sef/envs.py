"""The single-task Gymnasium environment over sef's grid worlds. The Rust engine steps it
(``sef._sef.TaskWorld``, which calls ``sef::env::grid::step``): the same dynamics,
rewards, action limit and start cells as training."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any, Optional, SupportsIndex, Union

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from sef._sef import ACTIONS, DEFAULT_MAX_STEPS, TaskWorld, _seed
from sef.errors import InvalidInputError
from sef.picture import Picture

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from sef._sef import Map
    from sef.types import EnvSettings, Index, MapArg


class GridWorld(gymnasium.Env[Union[int, np.int64], SupportsIndex]):
    """Task ``task`` of a map (a shipped map's name such as ``"map2"``, a path or a
    ``sef.Map``; None: the config's map), as training sees it.

    - Observation: the agent's free cell, ``Discrete(map.n_cells)`` (cells in the map's
      row-major order, ``map.cells[c]`` its (x, y)); ``info`` holds ``position`` (x, y) and
      ``distance``, the shortest number of moves to the goal.
    - Actions: ``Discrete(8)``, ``sef.ACTIONS`` order (up, up-left, left, down-left, down,
      down-right, right, up-right); a move into a wall stays, corners may be cut.
    - Reward: ``step_reward`` per step, ``goal_reward`` on the step that reaches the
      task's goal (terminated); truncated after ``max_steps`` actions.
    - Starts: those of training. With seeded starts, ``reset(seed=s)`` restarts the
      schedule of a run of seed ``s``, whose episode e of iteration i starts where every
      task's did in that run (``rollouts`` episodes per iteration); the first reset
      without a seed draws one from the environment's generator. With
      ``starts="table"``, the map's start table, from its first iteration's list.
      ``reset(options={"start": cell or (x, y)})`` starts at a cell of your choice.
    - Rendering: ``"ansi"`` (the grid as text) or ``"rgb_array"`` (an image: walls dark,
      the task's goal green, the agent red), so ``gymnasium.wrappers.RecordVideo`` works.
    - Copies: ``copy.copy``, ``copy.deepcopy`` and pickling (cloudpickle too) give an
      independent environment that continues exactly as this one would.

    The settings (``config``, ``max_steps``, ``step_reward``, ``goal_reward``, ``starts``,
    ``rollouts``: ``sef.types.EnvSettings``) default to ``config``'s (a TOML path or a dict
    of its keys; else sef's defaults: 50 actions, -0.01 per step, +1 at the goal, seeded
    starts, 8 rollouts).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        map: Optional[MapArg] = None,
        task: Index = 0,
        *,
        render_mode: Optional[str] = None,
        **settings: Unpack[EnvSettings],
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidInputError(f"render_mode: expected None, 'ansi' or 'rgb_array', got {render_mode!r}")
        # The engine checks the settings, and refuses any other keyword by its name.
        self._world = TaskWorld(map, task, **settings)
        self.map = self._world.map
        self.task = self._world.task
        self.max_steps = self._world.max_steps
        self.observation_space = spaces.Discrete(self.map.n_cells)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.render_mode = render_mode
        self._cell: Optional[int] = None
        self._seeded = False
        self._picture: Optional[Picture] = None

    def _info(self, cell: int) -> dict[str, Any]:
        return {"position": self._world.position(cell), "distance": self._world.distance(cell)}

    def reset(
        self, *, seed: Optional[Index] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[int, dict[str, Any]]:
        # Both checked before anything changes: a whole number in 0..2**64 as every seed,
        # numpy's integers included (Gymnasium's own check takes Python ints only).
        start = start_option(options)
        if start is not None:
            start = self._world.start(start)
        checked = None if seed is None else _seed(seed)
        super().reset(seed=checked)
        if checked is None and not self._seeded:
            # Gymnasium seeded the generator from the OS: the schedule's seed comes from it.
            checked = int(self.np_random.integers(2**63))
        cell = self._world.reset(checked, start)
        self._cell, self._seeded = cell, True
        return cell, self._info(cell)

    def step(self, action: SupportsIndex) -> tuple[int, float, bool, bool, dict[str, Any]]:
        cell, reward, terminated, truncated = self._world.step(action)
        self._cell = cell
        return cell, reward, terminated, truncated, self._info(cell)

    def render(self) -> Union[str, npt.NDArray[np.uint8], None]:
        """The grid as text, the agent at ``A`` (``render_mode="ansi"``), or an image,
        uint8 [height, width, 3] (``"rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() without a render_mode: make the environment with render_mode='ansi' or 'rgb_array'"
            )
            return None
        agent = None if self._cell is None else self._world.position(self._cell)
        if self.render_mode == "rgb_array":
            if self._picture is None:
                self._picture = Picture(self.map, self.task)
            return self._picture.draw(agent)
        grid = self.map.grid.copy()
        if agent is not None:
            x, y = agent
            grid[y, x] = "A"
        return "\n".join("".join(row) for row in grid) + "\n"

    def __copy__(self) -> GridWorld:
        # A shallow copy would share the engine's state: one environment stepping would
        # move the other's agent.
        return copy.deepcopy(self)


def paper(map: str, **kwargs: Any) -> GridWorld:
    """The entry point of the registered paper environments (``sef/FiveRooms-v0``, ...):
    ``GridWorld(map, **kwargs)`` at the paper's action limit, which their spec's
    ``max_episode_steps`` (gymnasium.make's TimeLimit) repeats; another limit is refused
    rather than cut short by that TimeLimit."""
    env = GridWorld(map, **kwargs)
    if env.max_steps != DEFAULT_MAX_STEPS:
        raise InvalidInputError(
            f"max_steps: the registered paper environments end episodes after {DEFAULT_MAX_STEPS} actions, got "
            f"{env.max_steps}; for another limit use gymnasium.make('sef/GridWorld-v0', map={map!r}, "
            f"max_steps={env.max_steps})"
        )
    return env


def start_option(options: object) -> object:
    """The start that ``reset``'s ``options`` ask for (None: training's next start):
    ``{"start": cell or (x, y)}`` (the engine checks the start); any other key is refused."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise InvalidInputError(f"options: expected None or a dict such as {{'start': cell}}, got {options!r}")
    unknown = sorted(set(options) - {"start"}, key=str)
    if unknown:
        raise InvalidInputError(f"options: unknown key {unknown[0]!r}; the one key is 'start' (a cell or (x, y))")
    return options.get("start")
