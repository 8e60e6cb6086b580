"""Gymnasium vector environments over sef's grid worlds, stepped in Rust
(``sef._sef.VectorWorld``): many copies of a map's tasks in one call, into numpy arrays."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Optional, SupportsIndex, Union

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from typing_extensions import TypeGuard

from sef._sef import ACTIONS, VectorWorld, _seed
from sef.errors import InvalidInputError, InvalidTypeError

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from sef.types import EnvSettings, Index, MapArg

Cells = npt.NDArray[np.int64]


def _is_whole(value: object) -> TypeGuard[SupportsIndex]:
    """A whole number as sef takes one: ``__index__`` (numpy's integers too), not a bool and
    not an array of one or more dimensions (numpy's arrays have ``__index__``)."""
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iu"
    return isinstance(value, SupportsIndex) and not isinstance(value, (bool, np.bool_))


def _given(value: object) -> str:
    """What a refused argument was, as the engine says it: its type and repr."""
    return "None" if value is None else f"{type(value).__name__} {value!r}"


class VectorGridWorld(gymnasium.vector.VectorEnv[Cells, npt.NDArray[np.integer[Any]], npt.NDArray[Any]]):
    """``copies`` copies of every task of a map (a shipped map's name, a path or a
    ``sef.Map``), as one Gymnasium vector environment: sub-environment ``i`` is task
    ``i % n_tasks`` of copy ``i // n_tasks`` and steps exactly as ``GridWorld(map,
    task=i % n_tasks, ...)`` would, with the same settings (``config``, ``max_steps``,
    ``step_reward``, ``goal_reward``, ``starts``, ``rollouts``).

    - ``reset(seed=s)`` seeds copy c's tasks with ``s + c``: within a copy every task's
      episode e starts from the same cell, as in a training run of that seed. A list
      seeds each sub-environment. The first reset without a seed draws one per copy.
    - ``reset(options={"start": [...]})``: one start per sub-environment (a cell, an
      (x, y), or None for training's next start).
    - An episode that ends is restarted by that sub-environment's next step, whose action
      is ignored (reward 0, not ended): Gymnasium's next-step autoreset.
    - ``info`` holds ``position`` [n, 2] and ``distance`` [n], as ``GridWorld``'s does.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        map: Optional[MapArg] = None,
        copies: Index = 1,
        **settings: Unpack[EnvSettings],
    ) -> None:
        self._world = VectorWorld(map, copies, **settings)
        self.map = self._world.map
        self.copies = self._world.copies
        self.num_envs = self._world.num_envs
        self.max_steps = self._world.max_steps
        #: The task of every sub-environment.
        self.tasks = self._world.tasks
        self.single_observation_space = spaces.Discrete(self.map.n_cells)
        self.single_action_space = spaces.Discrete(len(ACTIONS))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._seeded = False

    def _seeds(self, seed: object) -> Optional[list[Any]]:
        """One seed per sub-environment, or None; the engine checks each (a whole number
        in 0..2**64)."""
        n_tasks = self.map.n_tasks
        if seed is None:
            if self._seeded:
                return None
            # As GridWorld: the first reset without a seed draws one, here per copy.
            drawn = self.np_random.integers(2**63, size=self.copies)
            return [int(drawn[i // n_tasks]) for i in range(self.num_envs)]
        if isinstance(seed, np.ndarray) and seed.ndim == 1 or isinstance(seed, (list, tuple)):
            return list(seed)
        if _is_whole(seed):
            return [_seed(seed) + i // n_tasks for i in range(self.num_envs)]
        raise InvalidTypeError(
            f"seed: expected None, a whole number or one per environment (a list or a 1-D array), got "
            f"{_given(seed)}"
        )

    def reset(
        self,
        *,
        seed: Union[Index, Sequence[Index], npt.NDArray[np.integer[Any]], None] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[Cells, dict[str, Any]]:
        starts = self._starts(options)
        seeds = self._seeds(seed)
        obs, info = self._world.reset(seeds, starts)
        if _is_whole(seed):
            # As a gymnasium.Env's reset(seed=s): the generator restarts from s.
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(_seed(seed))
        self._seeded = True
        return obs, self._info(*info)

    def _starts(self, options: object) -> Optional[list[object]]:
        if options is None:
            return None
        if not isinstance(options, dict) or set(options) - {"start"}:
            raise InvalidInputError(
                f"options: expected None or {{'start': [one start per environment]}}, got {options!r}"
            )
        starts = options.get("start")
        if starts is None:
            return None
        # A list or tuple of starts, or an array of cells [n] or of (x, y) rows [n, 2].
        array = isinstance(starts, np.ndarray) and starts.ndim in (1, 2)
        if not (array or isinstance(starts, (list, tuple))) or len(starts) != self.num_envs:
            raise InvalidInputError(
                f"options['start']: expected {self.num_envs} starts (one per environment: a list, or an int array "
                f"[{self.num_envs}] of cells or [{self.num_envs}, 2] of (x, y)), got {_given(starts)}"
            )
        return list(starts)

    def step(
        self, actions: npt.NDArray[np.integer[Any]]
    ) -> tuple[Cells, npt.NDArray[np.float32], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]]:
        # The common case, an int64 array of the right shape (any strides), goes straight to
        # the engine (which checks the range): at a few environments the checks are the
        # step's cost.
        fast = type(actions) is np.ndarray and actions.dtype == np.int64 and actions.shape == (self.num_envs,)
        checked: npt.NDArray[np.int64] = actions if fast else self._actions(actions)  # type: ignore[assignment]
        obs, rewards, terminated, truncated, position, distance = self._world.step(checked)
        return obs, rewards, terminated, truncated, self._info(position, distance)

    def _actions(self, actions: object) -> npt.NDArray[np.int64]:
        """Actions in another form than an int64 array, as one, or refused."""
        given = np.asarray(actions)
        if given.shape != (self.num_envs,) or given.dtype.kind not in "iu":
            raise InvalidInputError(
                f"actions: expected {self.num_envs} whole numbers in 0..7, got an array of shape {given.shape} "
                f"and dtype {given.dtype}"
            )
        # Checked before the cast, which would wrap a large unsigned action round.
        bad = given[(given < 0) | (given >= len(ACTIONS))]
        if bad.size:
            raise InvalidInputError(f"actions: expected 0..{len(ACTIONS) - 1}, got {bad[0]}")
        return given.astype(np.int64)

    def _info(self, position: npt.NDArray[np.int64], distance: npt.NDArray[np.int64]) -> dict[str, Any]:
        # Every sub-environment has both keys (Gymnasium's `_key` masks).
        every = np.ones(self.num_envs, dtype=np.bool_)
        return {"position": position, "_position": every, "distance": distance, "_distance": every}

    def __copy__(self) -> VectorGridWorld:
        # A shallow copy would share the engine's state.
        return copy.deepcopy(self)


class MultiTaskGridWorld(VectorGridWorld):
    """Every task of a map once, as training runs them: ``VectorGridWorld(map, copies=1,
    ...)``, whose sub-environment k is task k; ``reset(seed=s)`` seeds every task with
    ``s``, so every task's episode e starts from the same cell."""

    def __init__(self, map: Optional[MapArg] = None, **settings: Unpack[EnvSettings]) -> None:
        super().__init__(map, 1, **settings)
