"""The model's view of a map: a local crop turned into the query's heading frame.

Frames. The map is a ``(rows, cols)`` height grid in metres with the :class:`Terrain` convention:
row = y, column = x, origin at the outer corner of cell (0, 0), cell ``(r, c)`` holds the height at
its centre ``((c + 0.5) h, (r + 0.5) h)``. A query is a point ``p`` (metres, map frame) and a
heading ``a`` (radians, 0 = +x, counter-clockwise). The crop is a grid of ``F x L`` samples in the
*heading frame* of the query: sample ``(i, j)`` lies ``f_i = forward_min + i * res`` metres
ahead of ``p`` and ``l_j = -lateral_half + j * lateral_res`` metres to its left, i.e. at
``p + f_i (cos a, sin a) + l_j (-sin a, cos a)``. Turning the crop with the heading is this
model's treatment of the heading ``a``: any angle is exact, the same scene
turned with its query scores the same (up to resampling), and (x, y, a) of ``F(M, x, y, a)`` are
fixed by construction, the query sitting at the known position ``crop_config.query_xy`` of ``M``.

Resampling. Every sample is a bilinear read of the map at its position, whatever the map's cell
size (point sampling, the same in training and at deployment). ``box_filter`` optionally
averages the map over ``res`` first (a separable box, :func:`box_kernel`; linear, so the dense
path and the deployment graph apply it too); it is off by default (measured worse).

Unknown cells. ``NaN`` cells and everything outside the map are *unknown*. With ``h0`` the map
with unknown cells set to 0 and ``m`` its known mask (1 known, 0 unknown), a sample reads
``Bh = bilinear(h0)`` and ``Bm = bilinear(m)`` (the known fraction there, in [0, 1]); unknown
corners take the query's ground height ``z0``. So the model sees, per sample,

- ``rel = (Bh - z0 * Bm) / height_scale`` (heights relative to the ground at the query);
- ``known = Bm``;

both linear in the map given ``z0``, which is what lets a dense map share the first layer between
queries (``_dense.py``). ``z0`` is the bilinear height at ``p`` over its known corners
(``Bh / Bm`` there); if all four are unknown, the mean over the footprint samples' known part;
if those are unknown too, 0. The model is trained with random unknown regions (``_train.py``), so
it has learned what it does not know; on top of that a *gate* scales its output by
``clip((k - known_min) / (known_full - known_min), 0, 1)``, where ``k`` is the mean ``known`` of
the footprint samples (within ``footprint_radius`` of ``p``): a query whose neighbourhood is mostly
unknown (``k <= known_min``, 0.5) always scores 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import ArrayLike, NDArray

from vamos_sim.errors import check_field


@dataclass(frozen=True)
class CropConfig:
    """Geometry of the crop the model sees and its unknown-cell treatment (see module doc)."""

    resolution_m: float = 0.125
    """Spacing of the crop's samples along the heading, metres (maps of any cell size are
    resampled to it). Not a divisor of the paper's 0.4 m stair run: at 0.2 m (two samples a
    run) a staircase whose risers fall on the samples reads as a perfectly even ramp (every
    sample half-way up a riser), and the model cannot tell 0.12 m stairs from a 0.3 ramp; at
    0.125 m at most one riser in five falls on a sample."""
    lateral_resolution_m: float = 0.25
    """Spacing of the samples across the heading, metres."""
    forward_min_m: float = -0.625
    """Forward offset of the first sample row, metres (negative: behind the query)."""
    forward_max_m: float = 3.75
    """Forward offset of the last sample row, metres: a 3 s rollout at 1 m/s travels 3 m."""
    lateral_half_m: float = 0.75
    """Samples run from -lateral_half to +lateral_half metres to the query's left."""
    footprint_radius_m: float = 0.5
    """Samples within this distance of the query make up its footprint (the gate's neighbourhood
    and the fallback ground height), metres."""
    known_min: float = 0.5
    """Known fraction of the footprint at or below which the score is 0."""
    known_full: float = 0.9
    """Known fraction of the footprint from which the gate is 1 (linear in between)."""
    height_scale_m: float = 0.25
    """Relative heights are divided by this before the network (metres per unit input)."""
    box_filter: bool = False
    """Average the map over ``resolution_m`` before sampling (module doc). Off by default: on
    Hound's labels it lowered held-out ROC-AUC (irregular stairs 0.79 -> 0.66 at 0.2 m)."""

    def __post_init__(self) -> None:
        finite = math.isfinite
        rules = (  # (field, valid, the valid range)
            ("resolution_m", finite(self.resolution_m) and self.resolution_m > 0,
             "a number of metres > 0"),
            ("lateral_resolution_m", finite(self.lateral_resolution_m)
             and self.lateral_resolution_m > 0, "a number of metres > 0"),
            ("forward_max_m", self.forward_max_m > self.forward_min_m,
             f"> forward_min_m ({self.forward_min_m})", "forward_min_m"),
            ("lateral_half_m", self.lateral_half_m >= 0, "a number of metres >= 0"),
            ("footprint_radius_m", self.footprint_radius_m >= 0, "a number of metres >= 0"),
            ("known_min", 0 <= self.known_min < self.known_full,
             f"a share in [0, known_full ({self.known_full}))", "known_full"),
            ("known_full", self.known_full <= 1, "a share in (known_min, 1]", "known_min"),
            ("height_scale_m", self.height_scale_m > 0, "a number of metres > 0"),
        )  # fmt: skip
        for name, ok, rule, *others in rules:  # others: the fields the rule names
            check_field(ok, name, rule, getattr(self, name), *others)

    @property
    def n_forward(self) -> int:
        """F, the number of sample rows along the heading."""
        return round((self.forward_max_m - self.forward_min_m) / self.resolution_m) + 1

    @property
    def n_lateral(self) -> int:
        """L, the number of samples across the heading."""
        return round(2 * self.lateral_half_m / self.lateral_resolution_m) + 1

    @property
    def n_samples(self) -> int:
        """S = F * L; the network's input has 2 S values (rel, then known)."""
        return self.n_forward * self.n_lateral

    @property
    def query_xy(self) -> tuple[float, float]:
        """The query's normalised position (x across, y along the heading) in the crop, [0, 1]^2."""
        return (0.5, -self.forward_min_m / (self.forward_max_m - self.forward_min_m))

    def offsets(self) -> NDArray[np.float64]:
        """(S, 2) metres, heading frame: (forward, left) of each sample, forward-major order."""
        f = self.forward_min_m + self.resolution_m * np.arange(self.n_forward)
        lat = -self.lateral_half_m + self.lateral_resolution_m * np.arange(self.n_lateral)
        ff, ll = np.meshgrid(f, lat, indexing="ij")
        return np.column_stack([ff.ravel(), ll.ravel()])

    def footprint(self) -> NDArray[np.bool_]:
        """(S,) the samples within ``footprint_radius_m`` of the query."""
        o = self.offsets()
        near = np.hypot(o[:, 0], o[:, 1]) <= self.footprint_radius_m + 1e-9
        if not near.any():
            near[np.argmin(np.hypot(o[:, 0], o[:, 1]))] = True
        return near

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return asdict(self)


def world_offsets(cfg: CropConfig, headings: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,) radians -> (N, S, 2) metres, map frame: each sample's offset from its query."""
    o = cfg.offsets()
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    dx = o[None, :, 0] * c - o[None, :, 1] * s
    dy = o[None, :, 0] * s + o[None, :, 1] * c
    return np.stack([dx, dy], axis=-1)


def box_kernel(cell_size: float, resolution_m: float) -> NDArray[np.float64]:
    """(2 K + 1,) weights summing to 1: a box ``resolution_m`` wide on ``cell_size`` cells (the
    overlap of each cell with the box; ``[1.0]`` when the box is at most one cell wide)."""
    w = resolution_m / cell_size
    if w <= 1.0 + 1e-9:
        return np.ones(1)
    k = math.ceil((w - 1.0) / 2.0 - 1e-9)
    off = np.arange(-k, k + 1, dtype=np.float64)
    overlap = np.clip(np.minimum(off + 0.5, w / 2) - np.maximum(off - 0.5, -w / 2), 0.0, 1.0)
    out: NDArray[np.float64] = overlap / overlap.sum()
    return out


@dataclass(frozen=True, eq=False)
class MapArrays:
    """A map ready for sampling: ``(h0, m)`` box-filtered, with a border of unknown cells."""

    arr: NDArray[np.float32]
    """(rows + 2 P, cols + 2 P, 2) float32: filtered ``h0`` and ``m`` (module doc)."""
    pad: int
    """P, cells of border on each side (the filter's radius plus one)."""

    def tensor(self) -> torch.Tensor:
        """(1, 2, rows + 2 P, cols + 2 P) float64, for ``grid_sample`` (made once, cached)."""
        t = self.__dict__.get("_tensor")
        if t is None:
            t = torch.from_numpy(np.ascontiguousarray(self.arr.transpose(2, 0, 1)))[None].double()
            object.__setattr__(self, "_tensor", t)
        out: torch.Tensor = t
        return out


def prepare_map(cfg: CropConfig, heights: NDArray[np.floating[Any]], cell_size: float) -> MapArrays:
    """(rows, cols) metres with NaN -> the :class:`MapArrays` that :func:`crop_inputs` reads."""
    from scipy.ndimage import correlate1d

    h = np.asarray(heights, dtype=np.float32)
    known = np.isfinite(h)
    kern = box_kernel(cell_size, cfg.resolution_m) if cfg.box_filter else np.ones(1)
    pad = len(kern) // 2 + 1
    out = np.zeros((h.shape[0] + 2 * pad, h.shape[1] + 2 * pad, 2), dtype=np.float32)
    out[pad:-pad, pad:-pad, 0] = np.where(known, h, 0.0)
    out[pad:-pad, pad:-pad, 1] = known
    if len(kern) > 1:
        for axis in (0, 1):
            out = correlate1d(out, kern.astype(np.float32), axis=axis, mode="constant", cval=0.0)
    return MapArrays(arr=np.ascontiguousarray(out, dtype=np.float32), pad=pad)


def bilinear(m: MapArrays, cell_size: float, xy: NDArray[np.float64]) -> NDArray[np.float32]:
    """Bilinear ``(Bh, Bm)`` of a prepared map at ``xy`` ((..., 2) metres, map frame).

    Returns (..., 2) float32. Outside the prepared array everything is unknown (both 0).
    """
    return _bilinear_uv(m, xy[..., 0] / cell_size, xy[..., 1] / cell_size)


def _bilinear_uv(
    m: MapArrays, u: NDArray[np.floating[Any]], v: NDArray[np.floating[Any]]
) -> NDArray[np.float32]:
    """:func:`bilinear` at positions given in cells (``x / h``, ``y / h``), any shape.

    One ``grid_sample`` call in float64 (exact to ~1e-12 cells; 5x faster than numpy gathers).
    Its normalised coordinates: pixel ``i`` of the prepared array (width W) is centred at
    ``2 (i + 0.5) / W - 1``, and map cell ``c`` is pixel ``c + pad``.
    """
    shape = np.shape(u)
    rows, cols = m.arr.shape[0], m.arr.shape[1]
    grid = np.empty((1, 1, int(np.prod(shape)), 2))  # (1, 1, n, 2), built in place
    grid[0, 0, :, 0] = (np.ravel(u) + m.pad) * (2.0 / cols) - 1.0
    grid[0, 0, :, 1] = (np.ravel(v) + m.pad) * (2.0 / rows) - 1.0
    out = F.grid_sample(
        m.tensor(),
        torch.from_numpy(grid),
        mode="bilinear",
        padding_mode="zeros",
        align_corners=False,
    )  # (1, 2, 1, n)
    res: NDArray[np.float32] = out[0, :, 0].numpy().T.astype(np.float32).reshape(*shape, 2)
    return res


def ground_height(
    at_query: NDArray[np.float32], samples: NDArray[np.float32], footprint: NDArray[np.bool_]
) -> NDArray[np.float32]:
    """z0 per query (module doc): at_query (N, 2) ``(Bh, Bm)`` at p; samples (N, S, 2)."""
    fh = samples[:, footprint, 0].sum(axis=1)
    fm = samples[:, footprint, 1].sum(axis=1)
    z_fp = np.where(fm > 1e-6, fh / np.maximum(fm, 1e-6), 0.0)
    bm = at_query[:, 1]
    z: NDArray[np.float32] = np.where(
        bm > 1e-6, at_query[:, 0] / np.maximum(bm, 1e-6), z_fp
    ).astype(np.float32)
    return z


def gate(cfg: CropConfig, footprint_known: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """(N,) mean known fraction of the footprint -> (N,) factor in [0, 1] (module doc)."""
    g = (np.asarray(footprint_known) - cfg.known_min) / (cfg.known_full - cfg.known_min)
    out: NDArray[np.float32] = np.clip(g, 0.0, 1.0).astype(np.float32)
    return out


def crop_inputs(
    cfg: CropConfig,
    prepared: MapArrays,
    cell_size: float,
    points: NDArray[np.float64],
    headings: NDArray[np.float64],
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The network inputs and gates of N queries (inputs already validated).

    prepared: :func:`prepare_map` of the map. points: (N, 2) metres, map frame. headings: (N,)
    radians. Returns (x (N, 2 S) float32: ``rel`` then ``known``, forward-major; gate (N,)).
    """
    fp = cfg.footprint()
    # Positions in cells, (N, S + 1): every sample, then the query itself.
    o = cfg.offsets() / cell_size  # (S, 2) cells, heading frame
    c, s = np.cos(headings)[:, None], np.sin(headings)[:, None]
    p = points / cell_size
    u = np.concatenate([p[:, :1] + (o[None, :, 0] * c - o[None, :, 1] * s), p[:, :1]], axis=1)
    v = np.concatenate([p[:, 1:] + (o[None, :, 0] * s + o[None, :, 1] * c), p[:, 1:]], axis=1)
    both = _bilinear_uv(prepared, u, v)
    samples, at_q = both[:, :-1], both[:, -1]
    z0 = ground_height(at_q, samples, fp)
    rel = (samples[..., 0] - z0[:, None] * samples[..., 1]) / np.float32(cfg.height_scale_m)
    known = samples[..., 1]
    x = np.concatenate([rel, known], axis=1).astype(np.float32, copy=False)
    return x, gate(cfg, known[:, fp].mean(axis=1))


def check_map(heights: ArrayLike, cell_size: float) -> tuple[NDArray[np.floating[Any]], float]:
    """Validate an elevation map at the API boundary; returns (heights, cell_size)."""
    h = np.asarray(heights)
    if h.ndim != 2:
        raise ValueError(
            f"heights must be a 2-D (rows, cols) elevation map in metres, got shape {h.shape}; "
            "pass one map (row = y, column = x), e.g. terrain.heights."
        )
    if not np.issubdtype(h.dtype, np.floating):
        raise TypeError(
            f"heights must be a floating-point array (float32/float64 metres, NaN = unknown), "
            f"got dtype {h.dtype}; convert with heights.astype(np.float32)."
        )
    if h.shape[0] < 2 or h.shape[1] < 2:
        raise ValueError(f"heights must be at least 2 x 2 cells, got {h.shape}.")
    if np.isinf(h).any():
        raise ValueError("heights has infinite cells; mark unknown cells with NaN, not inf.")
    cs = float(cell_size)
    if not (math.isfinite(cs) and cs > 0):
        raise ValueError(f"cell_size must be a positive number of metres, got {cell_size!r}.")
    return h, cs


def check_queries(
    shape: tuple[int, int], cell_size: float, points: ArrayLike, headings: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate (N, 2) points inside the map and (N,) finite headings; returns them as float64."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be (N, 2) metres in the map frame, got shape {p.shape}.")
    a = np.asarray(headings, dtype=np.float64)
    if a.shape != (len(p),):
        raise ValueError(f"headings must be (N={len(p)},) radians, got shape {a.shape}.")
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"headings[{i}] = {a[i]} is not finite; give an angle in radians.")
    sx, sy = shape[1] * cell_size, shape[0] * cell_size
    inside = np.isfinite(p).all(axis=1) & (p[:, 0] >= 0) & (p[:, 0] <= sx)
    inside &= (p[:, 1] >= 0) & (p[:, 1] <= sy)
    if not inside.all():
        i = int(np.flatnonzero(~inside)[0])
        raise ValueError(
            f"points[{i}] = ({p[i, 0]:g}, {p[i, 1]:g}) m is outside the map: valid x in "
            f"[0, {sx:g}], y in [0, {sy:g}] m (map frame, origin at the corner of cell (0, 0))."
        )
    return p, a
