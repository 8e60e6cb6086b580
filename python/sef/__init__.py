"""sef from Python: the Sharing Experience Framework (Vuong et al., IJCAI-19) for
multi-task reinforcement learning.

- ``sef.GridWorld(map, task=0, ...)``: one task of a map as a ``gymnasium.Env``, also
  ``gymnasium.make("sef/GridWorld-v0", map=..., task=...)``;
  ``sef.MultiTaskGridWorld(map, ...)``: every task of a map at once, as a vector env;
- ``sef.train(...)``, ``sef.resume(...)``: what ``sef train`` does, into the same folder;
- ``sef.load(path)``: a run or an exported model, its policies, values and Z on every cell,
  and ``sef eval``'s figures;
- ``sef.Map``, ``sef.house(side, tasks)``: map files and generated houses.

Every computation is the Rust library's (the extension ``sef._sef``). See docs/python.md.
"""

import gymnasium

from sef._sef import ACTIONS, Map, Run, house, load, replay, resume, train
from sef.envs import GridWorld, MultiTaskGridWorld
from sef.errors import (
    BusyError,
    FileError,
    InternalError,
    InvalidInputError,
    MissingFileError,
    NumericalError,
    SefError,
)

__all__ = [
    "ACTIONS",
    "BusyError",
    "FileError",
    "GridWorld",
    "InternalError",
    "InvalidInputError",
    "Map",
    "MissingFileError",
    "MultiTaskGridWorld",
    "NumericalError",
    "Run",
    "SefError",
    "house",
    "load",
    "replay",
    "resume",
    "train",
]

# Registered on import, once (a reload would only warn that it overrides itself).
if "sef/GridWorld-v0" not in gymnasium.registry:
    gymnasium.register(id="sef/GridWorld-v0", entry_point="sef.envs:GridWorld")
