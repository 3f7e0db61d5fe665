"""Dense affordance maps: every cell centre of a map, for each heading, with the first layer shared.

Querying every cell of a 160 x 160 map for 8 headings one crop at a time costs 204,800 crops
of S bilinear samples each. But at a fixed heading every cell-centre query reads its samples at
the *same* offsets (in cells) from itself, so each sample's bilinear read over all queries is one
shifted, weighted sum of four slices of the map: the S reads become S whole-map arrays
``B_s = (Bh_s, Bm_s)`` (cost ~ S x 4 slices), and the first layer, linear in them
(``_crop``: ``rel = (Bh - z0 Bm) / scale``, ``known = Bm``), becomes one matrix product over all
cells at once. The rest of the MLP runs on the first layer's output as usual. The result equals
:meth:`AffordanceModel.score` at the cell centres up to float32 rounding (tested), because it is
the same arithmetic in another order.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from vamos_sim.affordance._crop import check_map, prepare_map, world_offsets

if TYPE_CHECKING:
    from vamos_sim.affordance._model import AffordanceModel

HEADING_BINS: NDArray[np.float64] = np.arange(8, dtype=np.float64) * np.float64(math.pi / 4)
"""The 8 training heading bins, radians: bin b is b * 45 deg (0 = +x, counter-clockwise)."""

_BLOCK_ELEMENTS = 1 << 23
"""Elements of the shifted-sample stack held at once (32 MiB of float32): rows are blocked."""


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _shifts(offsets_cells: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float32]]:
    """(S, 2) offsets in cells (du, dv) -> integer corners (S, 2) and fractions (S, 2)."""
    base = np.floor(offsets_cells)
    return base.astype(np.intp), (offsets_cells - base).astype(np.float32)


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
    s_n = cfg.n_samples
    fp = torch.from_numpy(cfg.footprint().astype(np.float32))
    radius = float(np.abs(cfg.offsets()).sum(axis=1).max())
    prep = prepare_map(cfg, h, cs)  # box-filtered (h0, m) with a border of prep.pad cells
    pad = max(math.ceil(radius / cs) + 2, prep.pad)
    extra = pad - prep.pad
    grid = torch.from_numpy(np.ascontiguousarray(prep.arr.transpose(2, 0, 1)))
    grid = torch.nn.functional.pad(grid, [extra] * 4)  # (2, rows + 2 pad, cols + 2 pad)

    lin = model.net.linears()
    w1 = lin[0].weight.detach()
    # [w_rel / scale | w_known]: the first layer applied to the stacked (rel, known) samples.
    w_first = torch.cat([w1[:, :s_n] / cfg.height_scale_m, w1[:, s_n:]], dim=1).contiguous()
    b1 = lin[0].bias.detach()
    here = grid[:, pad:-pad, pad:-pad].reshape(2, -1)  # (Bh, Bm) at each query itself
    block = max(1, _BLOCK_ELEMENTS // (2 * s_n * cols))
    out = np.empty((len(a), rows, cols), dtype=np.float32)
    with torch.no_grad():
        for k, heading in enumerate(a):
            base, frac = _shifts(world_offsets(cfg, np.array([heading]))[0] / cs)
            for r0 in range(0, rows, block):
                r1 = min(rows, r0 + block)
                with _one_thread():  # ~2,000 small memory-bound ops: threads only add hand-offs
                    samples = _shifted_samples(grid, base, frac, pad, r0, r1, cols)
                q = slice(r0 * cols, r1 * cols)
                out[k, r0:r1] = (
                    _head(model, samples, here[:, q], fp, w_first, b1, lin[1:])
                    .reshape(r1 - r0, cols)
                    .numpy()
                )
    return out


def _shifted_samples(
    grid: torch.Tensor,
    base: NDArray[np.intp],
    frac: NDArray[np.float32],
    pad: int,
    r0: int,
    r1: int,
    cols: int,
) -> torch.Tensor:
    """(2, S, (r1 - r0) * cols): sample s's bilinear ``Bh`` (channel 0) and ``Bm`` (1) for the
    queries of rows r0..r1, each channel contiguous (the first layer's operand as it is)."""
    n = len(base)
    out = torch.empty((2, n, r1 - r0, cols), dtype=torch.float32)
    for s in range(n):
        du, dv = int(base[s, 0]), int(base[s, 1])
        fu, fv = float(frac[s, 0]), float(frac[s, 1])
        y0, x0 = pad + r0 + dv, pad + du
        dst = out[:, s]
        first = True
        for dy, wy in ((0, 1.0 - fv), (1, fv)):
            for dx, wx in ((0, 1.0 - fu), (1, fu)):
                w = wy * wx
                if w == 0.0:
                    continue
                src = grid[:, y0 + dy : y0 + dy + r1 - r0, x0 + dx : x0 + dx + cols]
                if first:
                    torch.mul(src, w, out=dst)
                    first = False
                else:
                    dst.add_(src, alpha=w)
        if first:
            dst.zero_()
    return out.reshape(2, n, -1)


def _head(
    model: AffordanceModel,
    samples: torch.Tensor,
    here: torch.Tensor,
    fp: torch.Tensor,
    w_first: torch.Tensor,
    b1: torch.Tensor,
    rest: list[Any],
) -> torch.Tensor:
    """First layer from the shifted samples (consumed: overwritten in place), then the rest of
    the MLP and the gate: (P,). fp: (S,) float footprint indicator."""
    bh, bm = samples[0], samples[1]  # (S, P) each, contiguous
    fh, fm = fp @ bh, fp @ bm
    k = fm / fp.sum()
    z_fp = torch.where(fm > 1e-6, fh / fm.clamp_min(1e-6), torch.zeros_like(fh))
    z0 = torch.where(here[1] > 1e-6, here[0] / here[1].clamp_min(1e-6), z_fp)
    bh.addcmul_(z0[None].expand_as(bm), bm, value=-1.0)  # rel (the scale is in w_first)
    x = torch.addmm(b1[:, None], w_first, samples.reshape(-1, samples.shape[-1])).relu_()
    for i, lin in enumerate(rest):
        x = torch.addmm(lin.bias.detach()[:, None], lin.weight.detach(), x)
        if i < len(rest) - 1:
            x.relu_()
    cfg = model.crop
    g = ((k - cfg.known_min) / (cfg.known_full - cfg.known_min)).clamp(0.0, 1.0)
    out: torch.Tensor = torch.sigmoid(x[0]) * g
    return out
