"""Exceptions of the continuum stage.

``CaseError`` is bad input (a ValueError with a one-line message naming the
field, the value and what is allowed); ``NumericalFailure`` is a run that went
wrong, and says where (cell, x) and when (time, step) it did.
"""


class CaseError(ValueError):
    """A case, closure or option that cannot be run as declared."""


class NumericalFailure(RuntimeError):
    """The discrete solution left the admissible set (non-finite, negative depth, ...)."""
