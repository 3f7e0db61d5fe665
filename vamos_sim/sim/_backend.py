"""What the two physics backends (``_native.py``, ``_mjx.py``) share: the batch limit, and no
step after ``close()``."""

from __future__ import annotations

from vamos_sim._closing import Closing


class Backend(Closing):
    """Base of a ``PhysicsBackend``: batches of at most ``max_batch`` (>= 1) environments, closed
    by ``close()`` (a subclass's close sets ``_closed``)."""

    name: str
    """Registry name (one of ``engine.BACKENDS``)."""

    def __init__(self, *, max_batch: int) -> None:
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}.")
        self.max_batch = int(max_batch)
        self._closed = False

    def _check_batch(self, n: int) -> None:
        """Refuse a step after ``close()`` or of more than ``max_batch`` environments."""
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}.step called after close().")
        if n > self.max_batch:
            raise ValueError(f"batch of {n} exceeds max_batch={self.max_batch}.")
