"""Config validation shared by the terrain generators.

Every check raises ``ValueError`` naming the field (``StairsConfig.step_rise``), its valid range
and the value it got, so a bad override fails at the boundary with the fix in the message.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

#: Relative tolerance for "a whole number of cells / steps" (absorbs 10.0 / 0.05 rounding).
_WHOLE_TOL = 1e-6


def check_number(owner: str, name: str, value: Any, lo: float, hi: float, unit: str = "") -> float:
    """``value`` as a finite float in ``[lo, hi]``, else ``ValueError``."""
    suffix = f" {unit}" if unit else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{owner}.{name} must be a number in [{lo}, {hi}]{suffix}, got {value!r}"
        ) from None
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{owner}.{name} must be in [{lo}, {hi}]{suffix}, got {value!r}")
    return v


def check_positive(owner: str, name: str, value: Any, unit: str = "") -> float:
    """``value`` as a finite float > 0, else ``ValueError``."""
    suffix = f" {unit}" if unit else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{owner}.{name} must be a positive number{suffix}, got {value!r}")
    return v


def check_int(owner: str, name: str, value: Any, lo: int, hi: int) -> int:
    """``value`` as an int in ``[lo, hi]`` (bools refused), else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{owner}.{name} must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{owner}.{name} must be in [{lo}, {hi}], got {value!r}")
    return int(value)


def check_range(
    owner: str, name: str, value: Any, lo: float, hi: float, unit: str = ""
) -> tuple[float, float]:
    """``value`` as a ``(low, high)`` pair with ``lo <= low <= high <= hi``, else ``ValueError``."""
    suffix = f" {unit}" if unit else ""
    rule = f"a (low, high) pair with {lo} <= low <= high <= {hi}{suffix}"
    if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 2:
        raise ValueError(f"{owner}.{name} must be {rule}, got {value!r}")
    try:
        a, b = float(value[0]), float(value[1])
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be {rule}, got {value!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)) or not lo <= a <= b <= hi:
        raise ValueError(f"{owner}.{name} must be {rule}, got {value!r}")
    return a, b


def whole_count(owner: str, length_name: str, length: float, unit_name: str, unit: float) -> int:
    """``length / unit`` as an int when it is whole (within 1e-6 relative), else ``ValueError``."""
    n = round(length / unit)
    if n < 1 or abs(n * unit - length) > _WHOLE_TOL * max(length, unit):
        raise ValueError(
            f"{owner}.{length_name} ({length} m) must be a whole, positive number of "
            f"{unit_name} ({unit} m); got {length / unit:.6g} of them. Adjust one of the two."
        )
    return int(n)


def check_difficulty(difficulty: float) -> float:
    """``difficulty`` as a float in [0, 1], else ``ValueError``."""
    try:
        d = float("nan") if isinstance(difficulty, str | bool) else float(difficulty)
    except (TypeError, ValueError):
        d = float("nan")
    if not 0.0 <= d <= 1.0:
        raise ValueError(f"difficulty must be a number in [0, 1], got {difficulty!r}")
    return d


def grid_shape(owner: str, size_x: float, size_y: float, cell_size: float) -> tuple[int, int]:
    """(rows, cols) of a ``size_x x size_y`` m grid of ``cell_size`` m cells (whole counts only)."""
    check_positive(owner, "cell_size", cell_size, "m")
    check_positive(owner, "size_x", size_x, "m")
    check_positive(owner, "size_y", size_y, "m")
    cols = whole_count(owner, "size_x", size_x, "cell_size", cell_size)
    rows = whole_count(owner, "size_y", size_y, "cell_size", cell_size)
    if rows < 2 or cols < 2:
        raise ValueError(
            f"{owner}: the grid must be at least 2 x 2 cells, got {rows} x {cols}; "
            "use a smaller cell_size or a larger size_x / size_y."
        )
    return rows, cols


def check_override_type(owner: str, name: str, value: Any, default: Any) -> None:
    """``ValueError`` unless ``value`` suits a number field whose default is ``default`` (a
    number for a float field, a whole number for an int field; bools and strings never are), so
    that a bad override fails here and not as a ``TypeError`` deep inside a generator. Other
    fields (ranges, names) are checked by their generator."""
    if isinstance(default, bool) or not isinstance(default, int | float):
        return
    if isinstance(default, int):
        ok, want = isinstance(value, numbers.Integral), "an integer"
    else:
        ok, want = isinstance(value, numbers.Real), "a number"
    if isinstance(value, bool) or not ok:
        raise ValueError(f"{owner}.{name} must be {want}, got {value!r}")
