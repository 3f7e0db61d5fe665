"""The one exception type for bad user input, and the rule the command line applies to it.

Raise :class:`UserError` (or a ``ValueError``) with a one-line message that names the bad value
and the fix, e.g. ``--out 'runs/x' is a file, not a directory; give a directory``. The
dispatcher (``vamos_sim/cli.py``) turns every error in :data:`USER_ERRORS` into
``vamos-sim <command>: error: <message>`` on one line and exit status 2, for every command,
present and future, with no code in the command itself; ``VAMOS_SIM_DEBUG=1`` shows the
traceback instead.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input from the user: the message is one line that names the value and the fix.

    A ``ValueError``, so library callers that catch ``ValueError`` for bad arguments keep working.
    """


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
