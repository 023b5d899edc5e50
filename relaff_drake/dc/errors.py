"""Errors of the DC language. All are UserErrors: the CLI prints the one line and exits 2."""

from relaff_drake.errors import UserError


class DCError(UserError):
    """A bad program, query or evidence: the message names file:line (and column) and the reason."""


class DCSyntaxError(DCError):
    """The text does not parse; the message names file:line:column and what was expected."""


class UndefinedPredicate(DCError):
    """A goal calls a predicate that no clause, fact or built-in defines.

    ``predicate`` is its name/arity ("object/1"), so that callers can tell a missing scene fact
    from a broken program without reading the message."""

    def __init__(self, message: str, predicate: str):
        super().__init__(message)
        self.predicate = predicate


class VectorizeError(DCError):
    """A program (or query) that the vectorised engine cannot run; the message says why.

    Never caught silently: the Python API raises it, the CLI says so and falls back to the
    reference engine with a warning."""
