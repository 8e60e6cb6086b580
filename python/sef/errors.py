"""sef's exceptions. Each derives from ``SefError`` and from the built-in exception a
Python caller expects, so ``except ValueError`` and ``except sef.SefError`` both work.
Their messages are those the ``sef`` command prints after ``error:``."""


class SefError(Exception):
    """Base class of every error sef raises (a Ctrl-C is a ``KeyboardInterrupt``)."""


class InvalidInputError(SefError, ValueError):
    """Bad input: a map, config, start table or argument, named with what was expected."""


class InvalidTypeError(InvalidInputError, TypeError):
    """An argument of the wrong type (a str where a number is expected, a bool where a
    count is): an ``InvalidInputError`` that is also the ``TypeError`` Python raises for
    wrong types, so ``except TypeError`` and ``except ValueError`` both catch it."""


class MissingFileError(SefError, FileNotFoundError):
    """A file or folder sef was asked to read does not exist."""


class FileError(SefError, OSError):
    """Any other operating-system error while reading or writing a file."""


class BusyError(SefError):
    """Another sef process (or another run in this one) holds the run folder."""


class NumericalError(SefError, ArithmeticError):
    """A NaN or infinity appeared during training."""


class InternalError(SefError):
    """A bug in sef, caught at the boundary instead of ending the interpreter."""
