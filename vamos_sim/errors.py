"""The one exception type for bad user input, and the rule the command line applies to it.

Raise :class:`UserError` (or a ``ValueError``) with a one-line message that names the bad value
and the fix, e.g. ``--out 'runs/x' is a file, not a directory; give a directory``. The
dispatcher (``vamos_sim/cli.py``) turns every error in :data:`USER_ERRORS` into
``vamos-sim <command>: error: <message>`` on one line and exit status 2, for every command,
present and future, with no code in the command itself; ``VAMOS_SIM_DEBUG=1`` shows the
traceback instead. A config dataclass's own checks raise :class:`ConfigError`, naming the
field; the command line names the option instead.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input from the user: the message is one line that names the value and the fix.

    A ``ValueError``, so library callers that catch ``ValueError`` for bad arguments keep working.
    """


class ConfigError(UserError):
    """A bad value in a config dataclass, e.g. ``max_epochs must be a whole number >= 1, got 0``.

    The message names each field by its name and states the valid range; ``fields`` lists those
    names, so the command line can write the option that sets each one instead (the one the
    user typed, ``--max-epochs``). Raise it from ``__post_init__``: the dataclass itself need
    not know which command, or which option, fills it.
    """

    def __init__(self, message: str, *fields: str) -> None:
        super().__init__(message)
        self.fields = fields


def check_field(ok: bool, name: str, rule: str, value: object, *others: str) -> None:
    """Raise ``ConfigError("NAME must be RULE, got VALUE", NAME, *others)`` unless ``ok``
    (``check_field(n >= 1, "max_epochs", "an integer >= 1", n)``); others: the other fields
    that ``rule`` names."""
    if not ok:
        raise ConfigError(f"{name} must be {rule}, got {value!r}", name, *others)


#: What the command line reports as a user error (one line, exit status 2). Anything else is a
#: bug, reported in one line as an internal error with exit status 1.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ValueError,  # UserError and every config validation
    IndexError,  # an index out of range
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
)
