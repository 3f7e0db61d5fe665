"""A generic wave function collapse solver over a 2-D grid of tiles (no terrain knowledge).

The problem: a ``(rows, cols)`` grid; every grid cell takes one of ``T`` tiles. Adjacency rules
are ``compat[d, a, b]``: tile ``b`` may sit next to tile ``a`` in direction ``d`` of it, with
directions ``0 = +x`` (column + 1), ``1 = +y`` (row + 1), ``2 = -x``, ``3 = -y``. ``border[d, a]``
says whether tile ``a`` may have the grid border on its side ``d``.

The algorithm (Gumin's WFC with a complete fallback):

1. every cell's *domain* (boolean, ``(T,)``) starts with every tile its border sides allow;
2. arc consistency (AC-3, a queue of cells whose domain shrank) removes every tile that has no
   compatible tile left in some neighbour's domain;
3. the undecided cell of lowest entropy (fewest tiles left; ties broken by ``rng``) is
   *collapsed* to one tile drawn from its domain with probability proportional to ``weights``;
   constraints propagate again (2.); repeat until every cell holds one tile;
4. a *contradiction* (an empty domain) undoes the last collapse: its domains are restored and the
   tile that failed is removed from that cell (chronological backtracking). After
   ``max_backtracks`` undos the attempt is abandoned and the solver *restarts* from step 1 with
   the same ``rng`` stream, at most ``max_restarts`` times.

Everything random comes from ``rng``, so a seed gives one solution.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Grid offsets (d_row, d_col) of the four directions +x, +y, -x, -y.
OFFSETS: tuple[tuple[int, int], ...] = ((0, 1), (1, 0), (0, -1), (-1, 0))


def opposite(d: int) -> int:
    """The direction pointing back: +x <-> -x, +y <-> -y."""
    return (d + 2) % 4


@dataclass(frozen=True)
class WfcStats:
    """What one solve took."""

    collapses: int
    """Cells collapsed (by choice, not by propagation), over all attempts."""
    backtracks: int
    """Collapses undone after a contradiction, over all attempts."""
    restarts: int
    """Attempts abandoned (too many backtracks) and started again from scratch."""


class WfcContradiction(RuntimeError):
    """No solution found within ``max_restarts`` restarts of ``max_backtracks`` backtracks."""


def check_rules(compat: NDArray[np.bool_], border: NDArray[np.bool_]) -> None:
    """``compat`` (4, T, T) and ``border`` (4, T) must be boolean and mutually consistent.

    ``compat[d, a, b]`` must equal ``compat[opposite(d), b, a]`` (a rule seen from either side).
    """
    t = compat.shape[-1]
    if compat.shape != (4, t, t) or compat.dtype != np.bool_:
        raise ValueError(
            f"compat must be a (4, T, T) bool array, got {compat.shape} {compat.dtype}"
        )
    if border.shape != (4, t) or border.dtype != np.bool_:
        raise ValueError(f"border must be a (4, {t}) bool array, got {border.shape} {border.dtype}")
    for d in range(4):
        if not np.array_equal(compat[d], compat[opposite(d)].T):
            raise ValueError(
                f"compat[{d}] is not the transpose of compat[{opposite(d)}]: a rule must hold "
                "from both sides (b may sit at d of a iff a may sit at opposite(d) of b)"
            )


def initial_domains(shape: tuple[int, int], border: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(rows, cols, T) bool: every tile, minus those whose sides may not face the grid border."""
    rows, cols = shape
    dom = np.ones((rows, cols, border.shape[1]), dtype=np.bool_)
    dom[:, -1] &= border[0]
    dom[-1, :] &= border[1]
    dom[:, 0] &= border[2]
    dom[0, :] &= border[3]
    return dom


def propagate(
    domains: NDArray[np.bool_], compat: NDArray[np.bool_], changed: list[tuple[int, int]]
) -> bool:
    """Arc consistency (AC-3) in place: shrink ``domains`` until every tile has support.

    domains: (rows, cols, T) bool, modified in place. ``changed``: the cells whose domains shrank
    since the grid was last consistent. A tile stays in a cell only if, in each of the four
    directions, some tile of the neighbour's domain is compatible with it. Returns False on a
    contradiction (some domain became empty; ``domains`` is then partly updated), else True.
    """
    rows, cols, _ = domains.shape
    queue = deque(changed)
    queued = set(changed)
    while queue:
        r, c = queue.popleft()
        queued.discard((r, c))
        dom = domains[r, c]
        for d, (dr, dc) in enumerate(OFFSETS):
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols):
                continue
            # Tiles allowed at direction d of (r, c) given everything (r, c) may still be.
            allowed = compat[d][dom].any(axis=0)
            old = domains[nr, nc]
            new = old & allowed
            if not np.array_equal(new, old):
                if not new.any():
                    return False
                domains[nr, nc] = new
                if (nr, nc) not in queued:
                    queue.append((nr, nc))
                    queued.add((nr, nc))
    return True


def _pick_cell(domains: NDArray[np.bool_], rng: np.random.Generator) -> tuple[int, int] | None:
    """The undecided cell with the fewest tiles left (ties broken by ``rng``); None when done."""
    counts = domains.sum(axis=2)
    open_ = counts > 1
    if not open_.any():
        return None
    least = counts[open_].min()
    candidates = np.argwhere(counts == least)
    r, c = candidates[rng.integers(len(candidates))]
    return int(r), int(c)


def _pick_tile(
    dom: NDArray[np.bool_], weights: NDArray[np.float64], rng: np.random.Generator
) -> int:
    """One tile of ``dom`` drawn with probability proportional to ``weights``."""
    options = np.flatnonzero(dom)
    w = weights[options]
    total = w.sum()
    if total <= 0.0:  # only zero-weight tiles left: they are still valid, pick uniformly
        return int(options[rng.integers(len(options))])
    cum = np.cumsum(w)
    return int(
        options[
            min(int(np.searchsorted(cum, rng.random() * total, side="right")), len(options) - 1)
        ]
    )


def _attempt(
    start: NDArray[np.bool_],
    compat: NDArray[np.bool_],
    weights: NDArray[np.float64],
    rng: np.random.Generator,
    max_backtracks: int,
) -> tuple[NDArray[np.int64] | None, int, int]:
    """One attempt from the consistent ``start`` domains: (tiles or None, collapses, backtracks)."""
    domains = start.copy()
    trail: list[tuple[NDArray[np.bool_], tuple[int, int], int]] = []
    collapses = backtracks = 0
    while True:
        cell = _pick_cell(domains, rng)
        if cell is None:
            return domains.argmax(axis=2).astype(np.int64), collapses, backtracks
        tile = _pick_tile(domains[cell], weights, rng)
        collapses += 1
        trail.append((domains.copy(), cell, tile))
        domains[cell] = False
        domains[(*cell, tile)] = True
        ok = propagate(domains, compat, [cell])
        while not ok:
            # Undo the latest collapse and forbid the tile it chose there.
            if not trail or backtracks >= max_backtracks:
                return None, collapses, backtracks
            backtracks += 1
            saved, cell, tile = trail.pop()
            domains = saved
            domains[(*cell, tile)] = False
            ok = bool(domains[cell].any()) and propagate(domains, compat, [cell])


def solve(
    shape: tuple[int, int],
    compat: NDArray[np.bool_],
    border: NDArray[np.bool_],
    weights: NDArray[np.float64],
    rng: np.random.Generator,
    *,
    max_backtracks: int = 100,
    max_restarts: int = 20,
    allowed: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.int64], WfcStats]:
    """Fill a ``shape = (rows, cols)`` grid with tiles obeying ``compat`` and ``border``.

    compat: (4, T, T) bool, border: (4, T) bool (see the module docstring), weights: (T,) >= 0,
    the relative frequency of each tile when a cell is collapsed. allowed: optional
    (rows, cols, T) bool, extra per-cell constraints ANDed into the starting domains (e.g. "this
    cell must hold a stair or ramp tile"); they propagate like any other. Returns
    ``(tiles, stats)``, ``tiles`` (rows, cols) int64 tile indices. Raises
    :class:`WfcContradiction` when no attempt succeeds within the bounds (or the rules admit no
    tiling at all).
    """
    check_rules(compat, border)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (compat.shape[1],) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be ({compat.shape[1]},) finite and >= 0, got {w!r}")
    start = initial_domains(shape, border)
    if allowed is not None:
        if allowed.shape != start.shape or allowed.dtype != np.bool_:
            raise ValueError(
                f"allowed must be a {start.shape} bool array, got {allowed.shape} {allowed.dtype}"
            )
        start &= allowed
    rows, cols = shape
    all_cells = [(r, c) for r in range(rows) for c in range(cols)]
    if not start.any(axis=2).all():
        raise WfcContradiction("some grid cell admits no tile at all (check border rules)")
    if not propagate(start, compat, all_cells):
        raise WfcContradiction("the rules admit no tiling of this grid (arc consistency fails)")
    collapses = backtracks = 0
    for restart in range(max_restarts + 1):
        tiles, n_col, n_back = _attempt(start, compat, w, rng, max_backtracks)
        collapses += n_col
        backtracks += n_back
        if tiles is not None:
            return tiles, WfcStats(collapses=collapses, backtracks=backtracks, restarts=restart)
    raise WfcContradiction(
        f"no tiling found in {max_restarts + 1} attempts of at most {max_backtracks} backtracks "
        "each; raise max_backtracks / max_restarts or relax the rules"
    )
