"""The paper's maps and their start tables, shipped in the package, by name: ``"map1"``
(environment 1, the gated grid), ``"map1_v323"`` (its older 323-cell variant), ``"map2"``
(environment 2, five rooms), ``"map4_nowall"`` (environment 3, open). The files are the
repository's ``configs/maps/`` and ``configs/starts/``, copied in when the package is built.

Wherever sef takes a map (``sef.GridWorld``, ``sef.train``, ``sef.Map``, ``sef.replay``), one
of these names stands for its file."""

from __future__ import annotations

from pathlib import Path

from sef._sef import Map
from sef.errors import InvalidInputError, InvalidTypeError

ROOT = Path(__file__).parent / "_paper"
_MAPS = ROOT / "configs" / "maps"
_STARTS = ROOT / "configs" / "starts"

#: The shipped maps' names.
NAMES: tuple[str, ...] = tuple(sorted(p.stem for p in _MAPS.glob("*.toml")))

#: The map of each paper environment, as the registered Gymnasium ids name them.
ENVIRONMENTS: dict[str, str] = {
    "sef/GatedGrid-v0": "map1",
    "sef/FiveRooms-v0": "map2",
    "sef/OpenGrid-v0": "map4_nowall",
}

#: The map a run or an environment uses when given none (the config's default,
#: ``configs/maps/map1.toml``, when that file is not in the working folder).
DEFAULT = "map1"


def _known(name: object, what: str, names: tuple[str, ...]) -> str:
    if not isinstance(name, str):
        got = "None" if name is None else f"{type(name).__name__} {name!r}"
        raise InvalidTypeError(f"{what}: expected a str, one of {', '.join(names)}, got {got}")
    if name not in names:
        raise InvalidInputError(f"{what}: expected one of {', '.join(names)}, got {name!r}")
    return name


def path(name: str) -> Path:
    """The file of shipped map ``name``."""
    return _MAPS / f"{_known(name, 'map name', NAMES)}.toml"


def start_table(name: str) -> Path:
    """The start table of shipped map ``name`` (the authors' fixed start cells)."""
    return _STARTS / f"{_known(name, 'map name', NAMES)}.txt"


def get(name: str) -> Map:
    """Shipped map ``name`` as a ``sef.Map`` (also ``sef.Map.paper(name)``)."""
    return Map(path(name))


def resolve(map: object) -> object:
    """A map argument with a shipped map's name replaced by its file; anything else as
    given (a path, a ``sef.Map``, None)."""
    return path(map) if isinstance(map, str) and map in NAMES else map

