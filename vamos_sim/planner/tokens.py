"""Goals and paths as PaliGemma location tokens (the paper's appendix "Dataset Preparation").

PaliGemma has 1024 location tokens ``<loc0000>`` .. ``<loc1023>``: binned normalised image
coordinates. ``x`` is the column fraction (0 = left edge, 1 = right edge) and ``y`` the row
fraction (0 = top edge, 1 = bottom edge) of the image.

Binning convention (one convention for goals and paths, both directions):

- encode: ``bin = floor(v * 1024)`` clipped to ``[0, 1023]`` (so ``v = 1.0`` is bin 1023). This
  is the released VAMOS ``goal_2d_to_text`` (``int(x / width * 1024)``) with the clip added.
- decode: the bin *centre*, ``v = (bin + 0.5) / 1024``. The released decoder returns the lower
  edge ``bin / 1024`` instead, which biases every point by half a bin towards the top-left; the
  centre makes ``encode -> parse`` exact to within half a bin, ``|v' - v| <= 1/2048``.

Path text: ``k`` points (the paper's ``k = 5``), x then y for each point, no separators:
``<loc0512><loc0900><loc0520><loc0800>...`` (the order the released VAMOS decoder reads).

Several paths in one string, and what :func:`parse_paths` does with model output:

- a *run* is a maximal sequence of location tokens with only spaces or tabs between them; any
  other text ends a run: a newline, ``;`` (PaliGemma's own multi-object separator), words,
  punctuation. So ``"<p1> ; <p2>"`` and ``"<p1>\\n<p2>"`` are two paths.
- a run longer than ``k`` points is split into consecutive paths of ``k`` points (a model that
  emits two paths back to back with no separator); a shorter remainder is treated as a short
  path.
- within a run, tokens pair up as (x, y). An odd trailing token is dropped (``odd_token_count``).
  A token whose number is above 1023 (``<loc1500>``) drops its point (``out_of_range``), as does
  a ``<loc...>`` whose body is not exactly four digits (``malformed_token``); both keep their
  slot, so the pairing of the other tokens is unchanged.
- a path left with fewer than ``min_points`` points is dropped (``too_few_points``, with the
  tokens of its remaining good points; each token is reported once); a path with
  fewer than ``k`` points is kept as it is, or padded to ``k`` by repeating its last point when
  ``pad=True`` (the released decoder's behaviour).
- text other than whitespace and ``;`` is reported as ``stray_text`` (this includes the prompt if
  the caller passes the whole decoded sequence; pass only the generated continuation).

:func:`parse_paths` never raises on a ``str``: malformed model output is data, not an error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

N_BINS = 1024
"""Number of PaliGemma location tokens, ``<loc0000>`` .. ``<loc1023>``."""

HALF_BIN = 0.5 / N_BINS
"""Worst-case ``encode -> parse`` error of one coordinate, normalised units (1/2048)."""

DropReason = Literal[
    "stray_text", "odd_token_count", "out_of_range", "malformed_token", "too_few_points"
]
"""Why :func:`parse_paths` dropped a fragment of the text."""

# ``<loc`` + a body without angle brackets + ``>``. The body is checked afterwards, so that
# ``<loc1500>`` and ``<loc12>`` still occupy a token slot instead of vanishing.
_TOKEN_RE = re.compile(r"<loc([^<>]{0,16})>")
_FOUR_DIGITS = re.compile(r"[0-9]{4}")
_RUN_GAP = re.compile(r"[ \t]*")
_SEPARATOR_ONLY = re.compile(r"[\s;]*")


def to_bin(v: ArrayLike) -> NDArray[np.int64]:
    """Normalised coordinates -> location-token numbers.

    v: (...) normalised image coordinates, nominally in [0, 1]. Returns (...) int64 in
    [0, 1023]: ``floor(v * 1024)`` clipped (values outside [0, 1] land in the edge bins).
    Raises ValueError on NaN or inf.
    """
    a = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(
            f"to_bin needs finite coordinates, got {a.ravel()[~np.isfinite(a.ravel())][:3]}; "
            "drop or fill non-finite points first."
        )
    return np.clip(np.floor(a * N_BINS), 0, N_BINS - 1).astype(np.int64)


def from_bin(b: ArrayLike) -> NDArray[np.float64]:
    """Location-token numbers -> normalised coordinates at the bin centre, ``(b + 0.5) / 1024``.

    b: (...) integers in [0, 1023]. Returns (...) float64 in (0, 1). Raises ValueError on numbers
    outside [0, 1023].
    """
    a = np.asarray(b)
    if a.size and (np.min(a) < 0 or np.max(a) > N_BINS - 1):
        raise ValueError(
            f"from_bin needs bins in [0, {N_BINS - 1}], got range [{np.min(a)}, {np.max(a)}]."
        )
    return (a.astype(np.float64) + 0.5) / N_BINS


def loc_token(b: int) -> str:
    """One bin number in [0, 1023] -> ``"<locNNNN>"``."""
    if not 0 <= int(b) < N_BINS:
        raise ValueError(f"location bin must be in [0, {N_BINS - 1}], got {b!r}.")
    return f"<loc{int(b):04d}>"


def _check_unit(name: str, values: NDArray[np.float64]) -> None:
    bad = ~np.isfinite(values) | (values < 0.0) | (values > 1.0)
    if np.any(bad):
        first = values.ravel()[np.flatnonzero(bad.ravel())[0]]
        raise ValueError(
            f"{name} must be normalised image coordinates in [0, 1], got {first!r}; divide pixels "
            "by the image width/height and drop (or clip) points outside the image."
        )


def goal_prompt(x: float, y: float, preference: str | None = None) -> str:
    """The planner prompt for a goal at normalised image coordinates (x, y).

    ``Navigate to x=<locXXXX>, y=<locYYYY>``; a preference is appended after a full stop with no
    space, exactly as the paper prints it:
    ``Navigate to x=<loc0512>, y=<loc0300>.Stay on the right of the people.``
    ``preference=None`` or a blank string gives the bare prompt.
    """
    xy = np.array([x, y], dtype=np.float64)
    _check_unit("goal (x, y)", xy)
    bx, by = (int(b) for b in to_bin(xy))
    base = f"Navigate to x={loc_token(bx)}, y={loc_token(by)}"
    if preference is None or not preference.strip():
        return base
    return f"{base}.{preference.strip()}"


def encode_path(points: ArrayLike) -> str:
    """(k, 2) normalised image points, (x, y) each, in [0, 1] -> the token string, x then y."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise ValueError(f"encode_path expects points of shape (k, 2) with k >= 1, got {p.shape}.")
    _check_unit("path points", p)
    return "".join(loc_token(int(b)) for b in to_bin(p).ravel())


@dataclass(frozen=True)
class ParseResult:
    """What :func:`parse_paths` found in one string."""

    paths: list[NDArray[np.float64]] = field(default_factory=list)
    """Each (k_i, 2) float64, normalised image coordinates (x, y) at bin centres, in (0, 1)."""
    dropped: list[tuple[DropReason, str]] = field(default_factory=list)
    """(reason, fragment of the input) for everything that did not become (part of) a path."""


def _split_into_runs(text: str) -> tuple[list[list[re.Match[str]]], list[str]]:
    """Token runs (lists of token matches) and the stray-text fragments between them."""
    runs: list[list[re.Match[str]]] = []
    stray: list[str] = []
    current: list[re.Match[str]] = []
    pos = 0
    for m in _TOKEN_RE.finditer(text):
        gap = text[pos : m.start()]
        if current and not _RUN_GAP.fullmatch(gap):
            runs.append(current)
            current = []
        if not _SEPARATOR_ONLY.fullmatch(gap):
            stray.append(gap.strip())
        current.append(m)
        pos = m.end()
    if current:
        runs.append(current)
    tail = text[pos:]
    if not _SEPARATOR_ONLY.fullmatch(tail):
        stray.append(tail.strip())
    return runs, stray


def _token_value(m: re.Match[str]) -> int | Literal["malformed"] | None:
    """The bin number, None when above 1023, ``"malformed"`` when not four digits."""
    body = m.group(1)
    if not _FOUR_DIGITS.fullmatch(body):
        return "malformed"
    v = int(body)
    return v if v < N_BINS else None


def parse_paths(
    text: str, *, k: int | None = 5, min_points: int = 2, pad: bool = False
) -> ParseResult:
    """Every path in ``text`` (model output), with what was dropped and why.

    text: the generated continuation (any ``str``; anything else gives an empty result with a
    ``stray_text`` entry). k: expected points per path (paper: 5); runs longer than ``k`` are
    split into paths of ``k``; ``None`` keeps each run whole. min_points: shorter paths are
    dropped. pad: repeat the last point of a short path up to ``k`` points.
    The rules are in the module docstring. Never raises on a ``str``; raises ValueError only for
    bad keyword options (``k < 1`` or ``min_points < 1``).
    """
    if k is not None and k < 1:
        raise ValueError(f"k must be a positive number of points or None, got {k!r}.")
    if min_points < 1:
        raise ValueError(f"min_points must be >= 1, got {min_points!r}.")
    if not isinstance(text, str):
        return ParseResult(dropped=[("stray_text", repr(text)[:200])])
    runs, stray = _split_into_runs(text)
    dropped: list[tuple[DropReason, str]] = [("stray_text", s) for s in stray]
    paths: list[NDArray[np.float64]] = []
    for run in runs:
        if len(run) % 2:
            dropped.append(("odd_token_count", run[-1].group(0)))
            run = run[:-1]
        pairs = [(run[i], run[i + 1]) for i in range(0, len(run), 2)]
        size = k if k is not None else max(len(pairs), 1)
        for start in range(0, len(pairs), size):
            chunk = pairs[start : start + size]
            points: list[tuple[int, int]] = []
            kept_text: list[str] = []
            for mx, my in chunk:
                vx, vy = _token_value(mx), _token_value(my)
                if vx == "malformed" or vy == "malformed":
                    dropped.append(("malformed_token", mx.group(0) + my.group(0)))
                elif vx is None or vy is None:
                    dropped.append(("out_of_range", mx.group(0) + my.group(0)))
                else:
                    points.append((vx, vy))
                    kept_text.append(mx.group(0) + my.group(0))
            if len(points) < min_points:
                if points:  # the good points left; the bad ones are reported above
                    dropped.append(("too_few_points", "".join(kept_text)))
                continue
            if pad and k is not None and len(points) < k:
                points += [points[-1]] * (k - len(points))
            paths.append(from_bin(np.array(points, dtype=np.int64)))
    return ParseResult(paths=paths, dropped=dropped)


def _check_size(width: float, height: float) -> NDArray[np.float64]:
    if not (math.isfinite(width) and math.isfinite(height) and width > 0 and height > 0):
        raise ValueError(f"image size must be positive and finite, got {width!r} x {height!r}.")
    return np.array([width, height], dtype=np.float64)


def to_pixels(points: ArrayLike, width: float, height: float) -> NDArray[np.float64]:
    """(..., 2) normalised (x, y) -> (..., 2) pixels ``(u, v) = (x * width, y * height)``.

    Pixel coordinates are continuous, (0, 0) at the top-left corner of the top-left pixel, u to
    the right, v down (the convention of :mod:`vamos_sim.planner.camera`).
    """
    return np.asarray(points, dtype=np.float64) * _check_size(width, height)


def to_normalised(pixels: ArrayLike, width: float, height: float) -> NDArray[np.float64]:
    """(..., 2) pixels (u, v) -> (..., 2) normalised ``(u / width, v / height)``."""
    return np.asarray(pixels, dtype=np.float64) / _check_size(width, height)
