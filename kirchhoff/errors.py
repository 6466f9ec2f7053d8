"""The one base class of every error kirchhoff-bem raises for a user.

Depends on: nothing.

Every error the project raises because of its input (a mesh, an option, a
scenario, a store, a tensor) derives from :class:`KbemError`, and also from
the built-in class that says its kind (``ValueError`` for bad input,
``RuntimeError`` for a computation that could not finish), so that
``except ValueError`` keeps working. The command line reports a
:class:`KbemError` as one ``kbem: error:`` line; anything else is a bug.
"""

from __future__ import annotations

__all__ = ["KbemError", "InputError"]


class KbemError(Exception):
    """Base of every error raised for a user of kirchhoff-bem: the message says what is wrong and the fix."""


class InputError(KbemError, ValueError):
    """An argument, option or value that is not valid, where no more specific error of the project applies."""
