"""``Closing``: what makes an object with a ``close()`` a context manager (``with X(...) as x:``
gives ``x`` and closes it on the way out, error or not). Imports no layer."""

from __future__ import annotations

from typing import Self


class Closing:
    """Base of a class whose ``close()`` releases what it holds (threads, files, a viewer)."""

    def close(self) -> None:
        """Release what the object holds; a subclass defines it."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
