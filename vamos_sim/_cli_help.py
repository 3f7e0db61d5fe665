"""Help text as the user reads it: the docstrings' reST markup dropped.

The configs' docstrings are written for Sphinx and the source (````--out````, ``:class:`~x.Y```),
and tyro shows them verbatim, so every ``vamos-sim CMD --help`` would show the backticks.
:func:`install` (called by the dispatcher before it parses a command) makes tyro read every
field's and config's docstring through :func:`plain`. It wraps two functions of tyro's private
``_docstrings`` module; where they are not there (another tyro), the help keeps its markup and
nothing else changes.
"""

from __future__ import annotations

import re
from typing import Any

_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`(~?)([^`]+)`", re.DOTALL)
_LITERAL = re.compile(r"``(.+?)``", re.DOTALL)
_installed = False


def plain(text: str) -> str:
    """``text`` without reST inline markup: ````x```` -> ``x``, ``:func:`a.b``` -> ``a.b``,
    ``:class:`~a.B``` -> ``B``."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    return _LITERAL.sub(r"\1", text)


def install() -> None:
    """Make tyro's help read docstrings through :func:`plain` (idempotent)."""
    global _installed
    if _installed:
        return
    _installed = True
    try:
        from tyro import _docstrings as docstrings
    except ImportError:
        return
    field = getattr(docstrings, "get_field_docstring", None)
    described = getattr(docstrings, "get_callable_description", None)
    if not (callable(field) and callable(described)):
        return

    def get_field_docstring(*args: Any, **kwargs: Any) -> str | None:
        text = field(*args, **kwargs)
        return plain(text) if isinstance(text, str) else text

    def get_callable_description(*args: Any, **kwargs: Any) -> str:
        text = described(*args, **kwargs)
        return plain(text) if isinstance(text, str) else text

    docstrings.get_field_docstring = get_field_docstring
    docstrings.get_callable_description = get_callable_description
