"""The progress display of ``sef.train`` and ``sef.resume``: a tqdm bar when tqdm is
installed (``tqdm.auto``: a widget in a notebook), else a line on stderr every few
seconds; ``progress=False`` shows nothing, and a callable gets each iteration's figures
instead."""

from __future__ import annotations

import importlib
import inspect
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Optional

from sef.errors import InvalidInputError

Figures = dict[str, Any]
Callback = Callable[[Figures], object]

#: Seconds between two lines of the display without tqdm.
EVERY = 5.0


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def _summary(f: Figures) -> str:
    return f"redundant steps {_mean(f['redundant_steps']):.2f}, success {_mean(f['success_rate']):.0%}"


class _Bar:
    """tqdm's bar, made at the first iteration (a resumed run starts part-way)."""

    def __init__(self, what: str) -> None:
        self._what = what
        self._bar: Any = None

    def __call__(self, f: Figures) -> None:
        if self._bar is None:
            # Imported by name: tqdm is optional, and typed only through types-tqdm.
            tqdm = importlib.import_module("tqdm.auto").tqdm
            self._bar = tqdm(total=f["iterations"], initial=f["iteration"] - 1, desc=self._what, unit="it")
        self._bar.update(1)
        self._bar.set_postfix_str(f"{f['env_steps']:,} env steps, {_summary(f)}", refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class _Lines:
    """A line on stderr at most every ``EVERY`` seconds, and at the last iteration."""

    def __init__(self, what: str) -> None:
        self._what = what
        self._last = time.monotonic()

    def __call__(self, f: Figures) -> None:
        now = time.monotonic()
        if now - self._last >= EVERY or f["iteration"] == f["iterations"]:
            self._last = now
            print(
                f"{self._what}: iteration {f['iteration']}/{f['iterations']}, {f['env_steps']:,} env steps, "
                f"{_summary(f)}",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        pass


def _callback(progress: Callable[..., object]) -> Callback:
    """A callable ``progress``, checked before any work starts: it is called with one
    positional argument, each iteration's dict, so its signature (where Python can read
    it) must take one. A class whose signature cannot be read (``int``) is refused too: a
    built-in class is no callback."""
    try:
        signature = inspect.signature(progress)
    except (ValueError, TypeError):
        if isinstance(progress, type):
            raise InvalidInputError(
                f"progress: expected a callable taking each iteration's dict, got the class {progress.__name__}"
            ) from None
        return progress
    try:
        signature.bind(object())
    except TypeError:
        name = getattr(progress, "__name__", type(progress).__name__)
        raise InvalidInputError(
            f"progress: expected a callable taking one positional argument (each iteration's dict), got {name} "
            f"with signature {signature}"
        ) from None
    return progress


@contextmanager
def display(progress: object, what: str) -> Iterator[Optional[Callback]]:
    """The callback for a ``progress`` argument: None or True, the display; False, none; a
    callable, itself. Anything else is refused before any work starts."""
    if type(progress).__name__ == "bool" and type(progress).__module__ == "numpy":
        # numpy's bools are flags too.
        progress = bool(progress)
    if progress is False:
        yield None
        return
    if callable(progress):
        yield _callback(progress)
        return
    if progress is not None and progress is not True:
        raise InvalidInputError(
            f"progress: expected None or True (a progress display), False (none) or a callable taking each "
            f"iteration's dict, got {progress!r}"
        )
    try:
        importlib.import_module("tqdm.auto")
        shown: Any = _Bar(what)
    except ImportError:
        shown = _Lines(what)
    try:
        yield shown
    finally:
        shown.close()
