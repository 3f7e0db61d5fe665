"""The command line's error boundary: every user error is one line and exit status 2.

``vamos_sim/cli.py`` runs every command through :func:`parse` and :func:`guarded`, so a command
(present or future) only raises: :class:`vamos_sim.errors.UserError` or any error in
:data:`vamos_sim.errors.USER_ERRORS` becomes ``vamos-sim CMD: error: MESSAGE`` (exit 2); tyro's
boxed parse errors are condensed to the same one line; anything else is a bug and prints one
``internal error`` line (exit 1). A :class:`vamos_sim.errors.ConfigError` (a config's own check,
while tyro builds the config or later) names the option instead of the field: the one the user
typed (``--max-epochs``). ``VAMOS_SIM_DEBUG=1`` lets every exception through with its traceback.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from vamos_sim.errors import USER_ERRORS, ConfigError

T = TypeVar("T")

DEBUG_ENV = "VAMOS_SIM_DEBUG"
"""Set to 1 to see the traceback of any error instead of its one-line message."""

#: User errors, and a missing optional dependency (its message carries the install hint).
_USER_ERRORS: tuple[type[BaseException], ...] = (*USER_ERRORS, ModuleNotFoundError)
_BOX = "│╭╮╰╯"
_NO_MATCH = re.compile(r"^(\S+): no type matching (.+) could be instantiated from \[(.*)\]$")
_RULE = re.compile(r"^[─\-\s]+$")


class CommandFailed(Exception):
    """A command stopped with a message already worded for the user, and an exit status."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def debug() -> bool:
    """Whether ``VAMOS_SIM_DEBUG`` asks for tracebacks."""
    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def one_line(text: str) -> str:
    """``text`` on one line: whitespace runs (newlines included) become one space."""
    return " ".join(str(text).split())


def condense_tyro(text: str, prog: str) -> str:
    """One line from a tyro error box (UTF-8 or ASCII drawing): its first paragraph (for missing
    options, their names), then where the options are listed."""
    lines = [ln.rstrip().strip(_BOX).rstrip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln.strip()]
    title = lines[0].strip("─- ") if lines else ""
    rows: list[str] = []
    for ln in lines[1:]:
        if _RULE.match(ln):
            if rows:
                break  # the rest is help text
            continue  # the rule under an ASCII title
        rows.append(ln)
    if title == "Required options" and rows:
        # "Missing from PROG:" then option invocations (4 columns in) and their help (8 in).
        indent = min(len(r) - len(r.lstrip()) for r in rows)
        names = [r.strip() for r in rows if len(r) - len(r.lstrip()) == indent + 4]
        msg = f"missing {', '.join(names)}" if names else one_line(" ".join(rows))
    else:
        head = itertools.takewhile(lambda r: r.strip() != "Got errors:", rows)
        msg = one_line(" ".join(head)).removeprefix("Error parsing ").rstrip(".")
        msg = re.sub(r"^[A-Z]\w*(Config|Args): ", "", msg)  # a config class's name is internal
        m = _NO_MATCH.match(msg)
        if m:  # "--count: no type matching {None}|INT could be instantiated from ['abc']"
            types = " or ".join(t.strip("{}") for t in m.group(2).split("|"))
            msg = f"{m.group(1)} got {m.group(3)}, expected {types}"
        msg = msg[:1].lower() + msg[1:]
    if not msg:
        msg = one_line(" ".join(ln for ln in lines if not _RULE.match(ln)))
    return f"{msg} (`{prog} --help` lists the options)"


def parse(cfg_type: type[T], args: list[str], *, prog: str, description: str) -> T:
    """``tyro.cli(cfg_type, args)``; a parse error raises :class:`CommandFailed` (status 2) with
    one line, ``--help`` raises it with status 0 (the help is printed already)."""
    import tyro

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            cfg: Any = tyro.cli(cfg_type, args=args, prog=prog, description=description)
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        text = err.getvalue()
        if code == 0:
            sys.stderr.write(text)
            raise CommandFailed("", 0) from None
        bad = _config_error(e)  # tyro catches a config's ValueError and exits from its handler
        if bad is not None:
            raise CommandFailed(with_options(bad, args), 2) from e
        raise CommandFailed(condense_tyro(text, prog) if text.strip() else "bad options", 2) from e
    sys.stderr.write(err.getvalue())  # tyro's warnings, if any
    return cfg


def with_options(e: ConfigError, args: Sequence[str]) -> str:
    """The message of ``e`` with each of its fields written as the option that sets it: the
    option as the user typed it in ``args`` (``--max-epochs``, ``--train.max_epochs``), else
    ``--`` and the field's name with dashes."""
    message = str(e)
    typed = [a.split("=", 1)[0] for a in args if a.startswith("--")]
    for name in e.fields:
        dashed = name.replace("_", "-")
        match = [
            a for a in typed if a[2:] in (name, dashed) or a.endswith((f".{name}", f".{dashed}"))
        ]
        option = match[0] if match else f"--{dashed}"
        message = re.sub(rf"(?<![\w.-]){re.escape(name)}(?![\w-])", option, message)
    return message


def _config_error(e: BaseException) -> ConfigError | None:
    """The :class:`ConfigError` that ``e`` was raised while handling, if any."""
    seen: BaseException | None = e
    while seen is not None:
        if isinstance(seen, ConfigError):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


def guarded(prog: str, fn: Callable[[], Any], *, args: Sequence[str] = ()) -> int:
    """Run ``fn()`` (a command) and return its exit status, with the error rule applied:
    a user error prints ``PROG: error: MESSAGE`` (one line) and gives 2, an interrupt 130,
    any other exception one ``internal error`` line and 1 (``VAMOS_SIM_DEBUG=1``: re-raised).
    args: the command's options, to name the option of a :class:`ConfigError`'s field."""
    try:
        result = fn()
    except CommandFailed as e:
        if str(e):
            print(f"{prog}: error: {one_line(str(e))}", file=sys.stderr)
        return e.status
    except KeyboardInterrupt:
        if debug():
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`vamos-sim data stats DIR | head`): not an error of ours.
        # Point stdout at devnull so the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except _USER_ERRORS as e:
        if debug():
            raise
        message = with_options(e, args) if isinstance(e, ConfigError) else _message(e)
        print(f"{prog}: error: {one_line(message)}", file=sys.stderr)
        return 2
    except Exception as e:
        if debug():
            raise
        print(
            f"{prog}: internal error: {type(e).__name__}: {one_line(str(e))} (a bug; "
            f"{DEBUG_ENV}=1 shows the traceback; please report it)",
            file=sys.stderr,
        )
        return 1
    return int(result) if isinstance(result, int) and not isinstance(result, bool) else 0


def _message(e: BaseException) -> str:
    """The user-facing text of ``e``: OS errors name the path, a missing module the extra."""
    if isinstance(e, ModuleNotFoundError):
        return f"{e}; install the extra this command needs (see README.md: pip install -e '.[...]')"
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.filename!s}: {e.strerror.lower()}"
    return str(e) or type(e).__name__
