"""Dense affordance maps: every cell centre of a map, for each heading, in one batched pass.

At a fixed heading every cell-centre query reads its S crop samples at the *same* offsets (in
cells) from itself, so the crops of a block of queries are S shifted copies of the map, and the
first layer over all of them is one matrix product ``(hidden, 2 S) @ (2 S, queries)``: the
MLP's ~7.5 GMAC of a 160 x 160 x 8 map run as ~100 float32 products. Per heading
(:class:`_Heading`, its offsets built once) and strip of the map (:func:`_strip`) the operand
is built by few, large operations, the bilinear reads made separable:

1. the strip read at each distinct *column* offset of the samples (at the 8 bins at most 48
   for the 252 samples; off the bins every sample has its own): one ``lerp`` of two
   column-shifted views of the map each;
2. per block of ~4,096 queries, each sample's rows of its column-read map (a contiguous run of
   memory) gathered at once (``index_select`` of a strided window view) and read between its
   two rows (one ``lerp`` with each sample's row fraction): the operand as the first layer
   takes it, ``Bh`` then ``Bm``.

``rel = (Bh - z0 Bm) / scale`` and ``known = Bm`` (``_crop``) then take one fused pass
(:func:`_scores`). A block whose crops read no unknown cell (most of a map without NaN: strips
and blocks are cut where the crop starts reaching past the map's edge, and a summed-area table
of the unknown cells tells) skips the ``Bm`` half (:func:`_scores_known`): every ``Bm`` is 1,
so the ``known`` half of the first layer is a constant, ``rel = Bh - z0`` a rank-one
correction after the product, and the gate 1; half the gather, half the product.

Headings (and bands of rows) run on ``torch.get_num_threads()`` worker threads, each on one
torch thread (a 2-thread product of this size only waits for its second thread on a busy
machine). The result equals :meth:`AffordanceModel.score` at the cell centres to float32
rounding (tested within 2e-6): the same arithmetic in another order, the map's heights taken
relative to their mean first (``rel`` does not change; float32 keeps more of its digits on a
map far above 0).
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from vamos_sim.affordance._crop import CropConfig, check_map, prepare_map, world_offsets

if TYPE_CHECKING:
    from vamos_sim.affordance._model import AffordanceModel

HEADING_BINS: NDArray[np.float64] = np.arange(8, dtype=np.float64) * np.float64(math.pi / 4)
"""The 8 training heading bins, radians: bin b is b * 45 deg (0 = +x, counter-clockwise)."""

BLOCK_QUERIES = 4096
"""Queries per first-layer product (whole rows of a strip, at least one): its (2 S, queries)
float32 operand is 8 MiB for the default crop, and its ~25 operations cost little beside it
(measured on 2 cores: 2,048 to 8,192 within 10% of each other, 512 2x slower)."""

BAND_BYTES = 64 << 20
"""Most bytes of column-read maps (step 1 of the module doc) a worker holds at once: a map
whose reads would take more is cut into bands of rows, each read with its crop's margin."""

_SAME_CELLS = 9
"""Decimals of a cell at which two samples' offsets count as one (1e-9 cells apart)."""


@dataclass(frozen=True)
class _Heading:
    """The crop's bilinear reads at one heading: the same offsets for every cell (module doc).

    Offsets are in cells from the query's cell, along the grid's rows (y) and columns (x);
    samples in :func:`_sample_order`.
    """

    col_shift: list[int]
    """(C,) the distinct column offsets' integer parts (floor)."""
    col_frac: list[float]
    """(C,) their fractions, in [0, 1)."""
    sample_col: NDArray[np.intp]
    """(S,) which of the C column offsets each sample reads."""
    row_shift: NDArray[np.intp]
    """(S,) each sample's row offset, integer part (floor)."""
    row_frac: torch.Tensor
    """(2 S, 1) float32: each sample's row fraction, once per channel (``Bh``, then ``Bm``)."""


def _sample_order(cfg: CropConfig) -> NDArray[np.intp]:
    """(S,) the crop's samples in the dense pass's order: the footprint's first (so that the
    gate and the fallback ground are sums of the operand's first rows), then the others."""
    order: NDArray[np.intp] = np.argsort(~cfg.footprint(), kind="stable")
    return order


def _heading(cfg: CropConfig, heading: float, cell_size: float) -> _Heading:
    off = world_offsets(cfg, np.array([heading]))[0][_sample_order(cfg)] / cell_size
    off = np.round(off, _SAME_CELLS)
    cols, sample_col = np.unique(off[:, 0], return_inverse=True)
    col0 = np.floor(cols)
    row0 = np.floor(off[:, 1])
    row_frac = np.tile(off[:, 1] - row0, 2).astype(np.float32)
    return _Heading(
        col_shift=[int(c) for c in col0],
        col_frac=[float(f) for f in cols - col0],
        sample_col=sample_col.astype(np.intp),
        row_shift=row0.astype(np.intp),
        row_frac=torch.from_numpy(row_frac)[:, None],
    )


@dataclass(frozen=True)
class _Net:
    """The MLP's arrays as the dense pass uses them (``AffordanceModel.layers``: detached and
    calibrated; queries along columns)."""

    w_first: torch.Tensor
    """(hidden, 2 S): ``[w_rel / height_scale | w_known]``, the first layer on ``(Bh - z0 Bm,
    Bm)``, samples in :func:`_sample_order`."""
    b_first: torch.Tensor
    """(hidden, 1)."""
    w_rel: torch.Tensor
    """(hidden, S): ``w_first``'s ``rel`` half (a crop without unknown cells)."""
    rel_sum: torch.Tensor
    """(hidden,): its row sums, what a ground height ``z0`` takes off every ``rel``."""
    b_known: torch.Tensor
    """(hidden, 1): ``b_first`` plus the ``known`` half's row sums (every ``Bm`` 1)."""
    rest: list[tuple[torch.Tensor, torch.Tensor]]
    """The later layers' (weight (out, in), bias (out, 1)), the last one's out = 1."""
    n_footprint: int
    """The footprint's samples, the first of :func:`_sample_order`."""

    @classmethod
    def of(cls, model: AffordanceModel) -> _Net:
        cfg = model.crop
        order = torch.from_numpy(_sample_order(cfg))
        layers = model.layers()  # calibrated: the last layer's output is the calibrated logit
        w = layers[0][0]
        w_rel, w_known = w[:, : cfg.n_samples] / cfg.height_scale_m, w[:, cfg.n_samples :]
        w_rel, w_known = w_rel[:, order].contiguous(), w_known[:, order].contiguous()
        b_first = layers[0][1][:, None]
        return cls(
            w_first=torch.cat([w_rel, w_known], 1).contiguous(),
            b_first=b_first,
            w_rel=w_rel,
            rel_sum=w_rel.sum(1),
            b_known=b_first + w_known.sum(1, keepdim=True),
            rest=[(w.contiguous(), b[:, None]) for w, b in layers[1:]],
            n_footprint=int(cfg.footprint().sum()),
        )


def dense_map(
    model: AffordanceModel,
    heights: ArrayLike,
    cell_size: float,
    headings: ArrayLike | None = None,
) -> NDArray[np.float32]:
    """Affordance at every cell centre of ``heights`` for each heading.

    heights: (rows, cols) float metres (NaN = unknown), cell_size metres, as for ``score``.
    headings: (H,) radians (default :data:`HEADING_BINS`). Returns (H, rows, cols) float32 in
    [0, 1]: ``out[k, r, c]`` scores the query at ``((c + 0.5) h, (r + 0.5) h)`` heading
    ``headings[k]``.
    """
    h, cs = check_map(heights, cell_size)
    a = HEADING_BINS if headings is None else np.asarray(headings, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"headings must be finite radians, got {a.tolist()}.")
    cfg = model.crop
    rows, cols = h.shape
    if len(a) == 0:
        return np.zeros((0, rows, cols), dtype=np.float32)
    known = np.isfinite(h)
    level = float(h[known].mean(dtype=np.float64)) if known.any() else 0.0
    prep = prepare_map(cfg, np.asarray(h, dtype=np.float64) - level, cs)  # (h0, m), padded
    radius = float(np.hypot(*cfg.offsets().T).max())
    pad = max(math.ceil(radius / cs) + 2, prep.pad)  # every sample's 2 x 2 cells lie inside
    grid = torch.from_numpy(np.ascontiguousarray(prep.arr.transpose(2, 0, 1)))
    grid = torch.nn.functional.pad(grid, [pad - prep.pad] * 4).contiguous()  # (2, rows+2p, cols+2p)
    unknown = _summed_area(grid)

    plans = [_heading(cfg, float(x), cs) for x in a]
    workers = torch.get_num_threads()
    # Bands of rows: their column-read maps (a band and its crop's margin of 2 pad rows) within
    # BAND_BYTES, but at least 2 pad rows (the margin read at most twice over); and at least one
    # band per worker when there are fewer headings than workers.
    row_bytes = 2 * max(len(p.col_shift) for p in plans) * cols * 4
    band_rows = max(2 * pad, BAND_BYTES // row_bytes - 2 * pad)
    n_bands = max(math.ceil(rows / band_rows), -(-workers // len(a)))
    edges = np.linspace(0, rows, min(rows, n_bands) + 1).round().astype(int)
    tasks = [(k, int(r0), int(r1)) for k in range(len(a)) for r0, r1 in itertools.pairwise(edges)]
    net = _Net.of(model)
    out = np.empty((len(a), rows, cols), dtype=np.float32)

    def run(task: tuple[int, int, int]) -> None:
        k, r0, r1 = task
        out[k, r0:r1] = _band(cfg, net, grid, unknown, pad, plans[k], r0, r1)

    workers = min(workers, len(tasks))
    with torch.no_grad(), _torch_threads(1):
        if workers == 1:
            for t in tasks:
                run(t)
        else:  # each worker's torch thread count is its own: set it there too
            with ThreadPoolExecutor(
                workers, initializer=torch.set_num_threads, initargs=(1,)
            ) as ex:
                list(ex.map(run, tasks))
    return out


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _band(
    cfg: CropConfig,
    net: _Net,
    grid: torch.Tensor,
    unknown: NDArray[np.int64],
    pad: int,
    plan: _Heading,
    r0: int,
    r1: int,
) -> NDArray[np.float32]:
    """Scores of the map rows r0..r1 at one heading: (r1 - r0, cols) float32.

    grid: (2, rows + 2 pad, cols + 2 pad) float32, ``(h0, m)`` of :func:`prepare_map` with a
    border of ``pad`` unknown cells; unknown: its cells with ``m < 1`` summed over rectangles
    (:func:`_summed_area`). The band is cut into column strips where, on a map without unknown
    cells, the crop starts or stops reaching past the map's edge, and rows where it does so
    across them, so that most blocks' crops are all known (:func:`_all_known`).
    """
    rows, cols = grid.shape[1] - 2 * pad, grid.shape[2] - 2 * pad
    r_min, r_max = int(plan.row_shift.min()), int(plan.row_shift.max())
    c_min, c_max = min(plan.col_shift), max(plan.col_shift)
    row_cuts = sorted({r0, r1, *np.clip([-r_min, rows - 1 - r_max], r0, r1).tolist()})
    col_cuts = sorted({0, cols, *np.clip([-c_min, cols - 1 - c_max], 0, cols).tolist()})
    out = np.empty((r1 - r0, cols), dtype=np.float32)
    for c0, c1 in itertools.pairwise(col_cuts):
        out[:, c0:c1] = _strip(cfg, net, grid, unknown, pad, plan, row_cuts, c0, c1)
    return out


def _strip(
    cfg: CropConfig,
    net: _Net,
    grid: torch.Tensor,
    unknown: NDArray[np.int64],
    pad: int,
    plan: _Heading,
    row_cuts: list[int],
    c0: int,
    c1: int,
) -> NDArray[np.float32]:
    """Scores of the map rows ``row_cuts[0]..row_cuts[-1]``, columns c0..c1 at one heading."""
    s_n, width = len(plan.row_shift), c1 - c0
    r0, r1 = row_cuts[0], row_cuts[-1]
    lo, hi = r0 + int(plan.row_shift.min()), r1 + int(plan.row_shift.max())  # rows read
    # Step 1: (2, C, hi - lo + 1, width), the strip's rows read at each column offset.
    src = grid[:, pad + lo : pad + hi + 1]
    read = torch.empty((2, len(plan.col_shift), hi - lo + 1, width))
    for c, (x0, fx) in enumerate(zip(plan.col_shift, plan.col_frac, strict=True)):
        left = src[:, :, pad + c0 + x0 : pad + c1 + x0]
        torch.lerp(left, src[:, :, pad + c0 + x0 + 1 : pad + c1 + x0 + 1], fx, out=read[:, c])
    n_read, band_rows = read.shape[1], read.shape[2]
    flat = read.view(-1)
    # Where in `flat` sample s's Bh (channel 0) and Bm (1) start for the query (r0, c0).
    chan = np.repeat([0, 1], s_n)
    first = ((chan * n_read + np.tile(plan.sample_col, 2)) * band_rows
             + np.tile(plan.row_shift, 2) + r0 - lo) * width  # fmt: skip
    first_t = torch.from_numpy(first.astype(np.int64))

    step = max(1, BLOCK_QUERIES // width)
    gathered = torch.empty(2 * s_n * (step + 1) * width)
    samples = torch.empty(2 * s_n * step * width)
    out = np.empty((r1 - r0, width), dtype=np.float32)
    for a, b in itertools.pairwise(row_cuts):
        for q0 in range(a, b, step):
            q1 = min(b, q0 + step)
            n = (q1 - q0) * width
            known = _all_known(unknown, plan, pad, q0, q1, c0, c1)
            k = s_n if known else 2 * s_n  # a known crop's Bm is 1: only Bh is read
            span = n + width  # a sample's rows q0..q1 and the row below: its two bilinear rows
            win = flat.as_strided((flat.numel() - span + 1, span), (1, 1))
            g = gathered[: k * span].view(k, span)
            torch.index_select(win, 0, first_t[:k] + (q0 - r0) * width, out=g)
            x = samples[: k * n].view(k, n)
            torch.lerp(g[:, :n], g[:, width:], plan.row_frac[:k], out=x)
            here = grid[:, pad + q0 : pad + q1, pad + c0 : pad + c1].reshape(2, n)
            z = _scores_known(net, x, here[0]) if known else _scores(cfg, net, x, here)
            out[q0 - r0 : q1 - r0] = z.view(q1 - q0, width).numpy()
    return out


def _summed_area(grid: torch.Tensor) -> NDArray[np.int64]:
    """(rows + 2 pad + 1, cols + 2 pad + 1): ``[i, j]`` counts the cells with ``m < 1`` in
    ``grid``'s first i rows and j columns."""
    out = np.zeros((grid.shape[1] + 1, grid.shape[2] + 1), dtype=np.int64)
    out[1:, 1:] = (grid[1].numpy() < 1.0).cumsum(0).cumsum(1)
    return out


def _all_known(
    unknown: NDArray[np.int64], plan: _Heading, pad: int, q0: int, q1: int, c0: int, c1: int
) -> bool:
    """Whether every cell that the block's queries and their crops' bilinear reads touch is
    known (``m = 1``), from the bounding box of those cells."""
    y0 = pad + q0 + min(0, int(plan.row_shift.min()))
    y1 = pad + q1 + max(0, int(plan.row_shift.max()) + 1)  # exclusive
    x0 = pad + c0 + min(0, min(plan.col_shift))
    x1 = pad + c1 + max(0, max(plan.col_shift) + 1)
    return bool(unknown[y1, x1] - unknown[y0, x1] - unknown[y1, x0] + unknown[y0, x0] == 0)


def _scores(cfg: CropConfig, net: _Net, x: torch.Tensor, here: torch.Tensor) -> torch.Tensor:
    """x: (2 S, P) the samples' ``Bh`` then ``Bm`` (:func:`_sample_order`; overwritten: ``Bh``
    becomes ``Bh - z0 Bm``); here: (2, P) ``(Bh, Bm)`` at each query itself. Returns (P,) gated
    probabilities."""
    s_n = x.shape[0] // 2
    bh, bm = x[:s_n], x[s_n:]
    fp_h, fp_m = bh[: net.n_footprint].sum(0), bm[: net.n_footprint].sum(0)
    z_fp = torch.where(fp_m > 1e-6, fp_h / fp_m.clamp_min(1e-6), torch.zeros_like(fp_h))
    z0 = torch.where(here[1] > 1e-6, here[0] / here[1].clamp_min(1e-6), z_fp)
    bh.addcmul_(z0.expand_as(bm), bm, value=-1.0)  # rel (the height scale is in w_first)
    z = torch.addmm(net.b_first, net.w_first, x)
    k = fp_m / net.n_footprint
    g = ((k - cfg.known_min) / (cfg.known_full - cfg.known_min)).clamp(0.0, 1.0)
    return _rest(net, z) * g


def _scores_known(net: _Net, bh: torch.Tensor, z0: torch.Tensor) -> torch.Tensor:
    """:func:`_scores` of queries whose crops are all known: every ``Bm`` 1, so ``rel = Bh -
    z0`` with z0 the height at the query itself, the known half of the first layer a constant
    and the gate 1. bh: (S, P); z0: (P,)."""
    z = torch.addmm(net.b_known, net.w_rel, bh)
    z.addr_(net.rel_sum, z0, alpha=-1.0)
    return _rest(net, z)


def _rest(net: _Net, z: torch.Tensor) -> torch.Tensor:
    """(hidden, P) first layer's pre-activations -> (P,) probabilities."""
    z.relu_()
    for i, (w, b) in enumerate(net.rest):
        z = torch.addmm(b, w, z)
        if i < len(net.rest) - 1:
            z.relu_()
    out: torch.Tensor = torch.sigmoid(z[0])
    return out
