"""sef from Python: the Sharing Experience Framework (Vuong et al., IJCAI-19) for
multi-task reinforcement learning.

- ``sef.GridWorld(map, task=0, ...)``: one task of a map as a ``gymnasium.Env``; the paper's
  environments are registered as ``sef/GatedGrid-v0``, ``sef/FiveRooms-v0`` and
  ``sef/OpenGrid-v0``, any map as ``sef/GridWorld-v0``;
- ``sef.VectorGridWorld(map, copies, ...)``: many copies of every task of a map, stepped in
  Rust as one vector env; ``sef.MultiTaskGridWorld(map)``: every task once;
- ``sef.train(...)``, ``sef.resume(...)``: what ``sef train`` does, into the same folder;
- ``sef.load(path or name)``: a run or an exported model (``sef.models``), its policies,
  values and Z on every cell, and ``sef eval``'s figures;
- ``sef.Map``, ``sef.maps`` (the paper's maps by name), ``sef.house(side, tasks)``.

Every computation is the Rust library's (the extension ``sef._sef``). See docs/python.md.
"""

from __future__ import annotations

import functools
import inspect
from typing import TYPE_CHECKING

import gymnasium

from sef import _sef, maps, models
from sef._sef import ACTIONS, Map, Run, __version__, house, load, replay
from sef.envs import GridWorld
from sef.errors import (
    BusyError,
    FileError,
    InternalError,
    InvalidInputError,
    InvalidTypeError,
    MissingFileError,
    NumericalError,
    SefError,
)
from sef.progress import display
from sef.vector import MultiTaskGridWorld, VectorGridWorld

__all__ = [
    "ACTIONS",
    "BusyError",
    "FileError",
    "GridWorld",
    "InternalError",
    "InvalidInputError",
    "InvalidTypeError",
    "Map",
    "MissingFileError",
    "MultiTaskGridWorld",
    "NumericalError",
    "Run",
    "SefError",
    "VectorGridWorld",
    "__version__",
    "house",
    "load",
    "maps",
    "models",
    "replay",
    "resume",
    "train",
]


if TYPE_CHECKING:
    # The extension's signatures (sef/_sef.pyi); at run time the same functions, with
    # `progress` turned into the progress display (sef/progress.py) first.
    from sef._sef import resume, train
else:
    _TRAIN = inspect.signature(_sef.train)
    _RESUME = inspect.signature(_sef.resume)

    def _with_display(call, signature, what):
        @functools.wraps(call)
        def wrapped(*args, **kwargs):
            bound = signature.bind(*args, **kwargs)
            with display(bound.arguments.get("progress"), what) as callback:
                bound.arguments["progress"] = callback
                return call(*bound.args, **bound.kwargs)

        return wrapped

    train = _with_display(_sef.train, _TRAIN, "sef.train")
    resume = _with_display(_sef.resume, _RESUME, "sef.resume")


def _register() -> None:
    """The Gymnasium ids, registered on import once (a reload would only warn that it
    overrides itself): ``sef/GridWorld-v0`` for any map and settings, and one id per paper
    environment, whose ``max_episode_steps`` is the paper's action limit."""
    if "sef/GridWorld-v0" not in gymnasium.registry:
        gymnasium.register(id="sef/GridWorld-v0", entry_point="sef.envs:GridWorld")
    for id, name in maps.ENVIRONMENTS.items():
        if id not in gymnasium.registry:
            gymnasium.register(
                id=id, entry_point="sef.envs:paper", kwargs={"map": name}, max_episode_steps=_sef.DEFAULT_MAX_STEPS
            )


_register()
