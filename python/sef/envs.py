"""Gymnasium environments over sef's grid worlds. The Rust engine steps them
(``sef._sef.TaskWorld``, which calls ``sef::env::grid::step``): the same dynamics,
rewards, action limit and start cells as training."""

import functools

import gymnasium
from gymnasium import spaces

from sef._sef import ACTIONS, Map, TaskWorld
from sef.errors import InvalidInputError


class GridWorld(gymnasium.Env):
    """Task ``task`` of a map (a path or a ``sef.Map``; None: the config's map), as
    training sees it.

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

    The settings default to ``config``'s (a TOML path or a dict of its keys; else sef's
    defaults: 50 actions, -0.01 per step, +1 at the goal, seeded starts, 8 rollouts).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        map=None,
        task=0,
        *,
        config=None,
        max_steps=None,
        step_reward=None,
        goal_reward=None,
        starts=None,
        rollouts=None,
        render_mode=None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidInputError(f"render_mode: expected None or 'ansi', got {render_mode!r}")
        self._world = TaskWorld(map, task, config, max_steps, step_reward, goal_reward, starts, rollouts)
        self.map = self._world.map
        self.task = self._world.task
        self.max_steps = self._world.max_steps
        self.observation_space = spaces.Discrete(self.map.n_cells)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.render_mode = render_mode
        self._cell = None
        self._seeded = False

    def _info(self, cell):
        return {"position": self._world.position(cell), "distance": self._world.distance(cell)}

    def _start(self, start):
        """A start option: a free cell's index or its (x, y)."""
        if isinstance(start, (tuple, list)):
            x, y = start
            index = self.map.cell_index
            if not (0 <= y < index.shape[0] and 0 <= x < index.shape[1]) or index[y, x] < 0:
                raise InvalidInputError(f"start: {(x, y)} is not a free cell of map {self.map.name}")
            return int(index[y, x])
        return start

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # Gymnasium seeded the generator from the OS: the schedule's seed comes from it.
            seed = int(self.np_random.integers(2**63))
        start = self._start(options["start"]) if options and "start" in options else None
        self._cell = self._world.reset(seed, start)
        self._seeded = True
        return self._cell, self._info(self._cell)

    def step(self, action):
        self._cell, reward, terminated, truncated = self._world.step(action)
        return self._cell, reward, terminated, truncated, self._info(self._cell)

    def render(self):
        """The grid as text, the agent at ``A`` (``render_mode="ansi"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: make the environment with render_mode='ansi'")
            return None
        grid = self.map.grid.copy()
        if self._cell is not None:
            x, y = self._world.position(self._cell)
            grid[y, x] = "A"
        return "\n".join("".join(row) for row in grid) + "\n"


class MultiTaskGridWorld(gymnasium.vector.SyncVectorEnv):
    """Every task of a map at once, as training runs them: a vector environment whose
    sub-environment k is ``GridWorld(map, task=k, ...)``. Observations, rewards and the
    end flags are arrays over the tasks; every task's episode e starts from the same cell
    (``reset(seed=s)`` seeds each task with ``s``, not ``s + k``); each task's episode ends
    on its own and restarts at the next step (Gymnasium's next-step autoreset)."""

    def __init__(self, map=None, **kwargs):
        config = kwargs.get("config")
        if map is None:
            n_tasks = GridWorld(None, 0, config=config).map.n_tasks
        else:
            map = map if isinstance(map, Map) else Map(map)
            n_tasks = map.n_tasks
        super().__init__([functools.partial(GridWorld, map, task=k, **kwargs) for k in range(n_tasks)])

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, int):
            seed = [seed] * self.num_envs
        return super().reset(seed=seed, options=options)
