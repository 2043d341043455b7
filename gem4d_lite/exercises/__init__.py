"""Checks for the notebooks' exercises, one module per notebook (``exercises.nb01`` ... ``exercises.nb04``).

Each exercise in a notebook is a stub function that raises ``NotImplementedError``; the learner
fills it in and runs the check cell, which calls :func:`attempt` with a check from here. A check
computes the reference with the package (never from the learner's code), raises ``AssertionError``
with a hint on a wrong answer and returns a sentence on a right one. The model answers are in
``gem4d_lite.solutions`` (same module names); the tests run every check on the solution and on a
deliberately wrong answer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["NotSolved", "attempt", "call"]


class NotSolved(Exception):
    """The learner's function has not been written yet (it raised NotImplementedError or returned None)."""


def call(answer: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``answer(*args, **kwargs)``, with a stub's NotImplementedError or a None result turned into NotSolved."""
    try:
        value = answer(*args, **kwargs)
    except NotImplementedError as err:
        raise NotSolved(getattr(answer, "__name__", "the answer")) from err
    if value is None:
        raise NotSolved(getattr(answer, "__name__", "the answer"))
    return value


def attempt(check: Callable[..., str], *answers: Any, **context: Any) -> str:
    """Run ``check(*answers, **context)`` in a notebook and print its verdict; never raises on a wrong answer.

    Returns "solved", "not solved yet" (a stub) or "wrong" (the check's AssertionError, printed
    with its hint), so that a notebook runs from top to bottom before any exercise is done.
    """
    try:
        message = check(*answers, **context)
    except NotSolved as err:
        print(f"not solved yet: fill in {err} above and re-run this cell")
        return "not solved yet"
    except AssertionError as err:
        print(f"not right yet: {err}")
        return "wrong"
    print(f"correct: {message}")
    return "solved"
