"""`build`: cast every view sample of a geodesic level, brick by brick, and write the store.

The build is brick-major and out of core (docs/scale.md). The volume is cut into bricks of
`brick` cells (each with its far faces, a one-voxel ghost layer); a Dask task reads a brick's
own points from the source in its own dtype, another joins them with the first planes of the
next bricks (its far faces), normalises them and casts the part of every view's rays inside
the brick (`_core.cast_brick`), packed by view (`Part`). One task per view then joins its
bricks' parts tile by tile in depth order (`_core.merge_tile`), quantises each tile and writes
the view atomically. Views go in passes sized (by a probe of some bricks) to the memory the
workers have, so that the parts of one pass fit; each pass reads the volume once.

Work is sent as frozen, picklable requests (`BrickRequest`, `ViewWrite`). The default
scheduler is local threads on every core; `scheduler=` takes a `distributed.Client` (its
workers reopen the volume from its path or URL, so they need to reach the same files), or
any Dask scheduler name.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from dask.callbacks import Callback
from numcodecs import Blosc  # type: ignore[import-untyped]

from .. import _core
from . import quality
from .quality import DEFAULT_QUALITY_DB, view_epsilons
from ..errors import PixelrayError
from ..registry import BUILD, SAMPLINGS, SIMPLIFIERS
from ..store.format import Quantiser, knot_step_for, pair_antipodes
from ..store.verify import damaged_views, set_aside, set_aside_ortho3
from ..store.writer import StoreWriter, ortho3_codes
from ..tf import PRESETS, TransferFunction
from ..volume_io import Box, VolumeSource, open_volume
from ..volume_io.base import RangeStats, merge_range_stats, outlier_fences, range_stats
from ..volume_io.open import pick_source_level

#: Default brick edge in cells, and the most bricks a default build cuts a volume into: past
#: that the edge doubles (up to `MAX_AUTO_BRICK`). A pass's graph has a task per brick and view
#: it reaches, so a 4096³ volume in bricks of 128 (32768 bricks) would give 5.3 M tasks for 162
#: views; in bricks of 256, 0.66 M (`auto_brick`, docs/scale.md).
DEFAULT_BRICK = 128
AUTO_BRICKS = 4096
MAX_AUTO_BRICK = 256
#: Bins of the stored histogram of normalised scalars.
HISTOGRAM_BINS = 256


def base_epsilon_for(epsilon: float) -> float:
    """The default ε of the base layer for a store of `epsilon`: `BASE_EPSILON_FACTOR` times
    it, at least `BASE_EPSILON_MIN` (bench/RESULTS.md, "Bytes per view": its share of a view's
    bytes and its image's PSNR)."""
    return float(min(1.0, max(BASE_EPSILON_FACTOR * float(epsilon), BASE_EPSILON_MIN)))


#: The default base layer ε over the store's ε, and its least value (`base_epsilon_for`).
BASE_EPSILON_FACTOR = 4.0
BASE_EPSILON_MIN = 0.1


@dataclass(frozen=True)
class BuildRequest:
    """Everything that determines a store's contents (recorded in its root attributes)."""

    level: int
    image_px: int
    epsilon: float
    sampling: str
    step_vox: float
    simplifier: str
    tile_px: int
    base: str
    ortho3: bool = False
    peaks: bool = True
    exact_mm: bool = False
    brick: int = DEFAULT_BRICK
    #: Parts simplified in their bricks (ends kept), then joined; else joined, then simplified.
    presimplify: bool = True
    #: The emission–absorption PSNR target (dB) that chose `epsilon`, and the TFs it holds for;
    #: None where `epsilon` was given (precompute/quality.py).
    quality_db: float | None = None
    quality_tfs: tuple[str, ...] = ()
    #: One view of each antipodal pair is cast and stored; the other is derived from it
    #: (store format 3, `antipode_of`).
    antipodes: bool = True
    #: The ε of the LS-PRI's base layer (store format 4, docs/store-format.md "Layers"): None
    #: until the build resolves it (`base_epsilon_for`); recorded resolved.
    base_epsilon: float | None = None

    def validate(self) -> None:
        if not (0 <= self.level <= 6):
            raise PixelrayError(f"level {self.level} is out of range 0..6.")
        if not (8 <= self.image_px <= 8192):
            raise PixelrayError(f"image size {self.image_px} px must be 8..8192.")
        if not (0.0 <= self.epsilon <= 1.0):
            raise PixelrayError(f"epsilon {self.epsilon} must be in [0, 1] (normalised scalar units).")
        if self.sampling not in SAMPLINGS:
            raise PixelrayError(f"sampling '{self.sampling}' must be one of {', '.join(SAMPLINGS)}.")
        if not (0.01 <= self.step_vox <= 16):
            raise PixelrayError(f"step {self.step_vox} voxel must be in [0.01, 16].")
        if self.simplifier not in SIMPLIFIERS:
            raise PixelrayError(f"simplifier '{self.simplifier}' must be one of {', '.join(SIMPLIFIERS)}.")
        if self.tile_px not in (8, 16, 32, 64, 128):
            raise PixelrayError(f"tile size {self.tile_px} px must be 8, 16, 32, 64 or 128.")
        if self.base not in ("icosahedron", "octahedron", "tetrahedron"):
            raise PixelrayError(f"base solid '{self.base}' must be icosahedron, octahedron or tetrahedron.")
        if not (8 <= self.brick <= 4096):
            raise PixelrayError(f"brick size {self.brick} cells must be 8..4096.")
        if self.base_epsilon is not None and not (0.0 <= self.base_epsilon <= 1.0):
            raise PixelrayError(f"base layer epsilon {self.base_epsilon} must be in [0, 1] (normalised scalar units).")
        if self.quality_db is not None and not (20.0 <= self.quality_db <= 90.0):
            raise PixelrayError(f"quality {self.quality_db} dB must be 20..90 dB.")

    def cast_kwargs(self) -> dict:
        return {"image_px": self.image_px, "sampling": self.sampling, "step_vox": self.step_vox, "simplifier": self.simplifier,
                "epsilon": self.epsilon, "tile_px": self.tile_px, "peaks": self.peaks, "pin_extrema": self.peaks, "exact_mm": self.exact_mm}


def auto_brick(shape: tuple[int, int, int]) -> int:
    """The default brick edge for a `(z, y, x)` grid: `DEFAULT_BRICK`, doubled while the volume
    would have more than `AUTO_BRICKS` bricks, at most `MAX_AUTO_BRICK`."""
    b = DEFAULT_BRICK
    while b < MAX_AUTO_BRICK and math.prod(-(-max(1, n - 1) // b) for n in shape) > AUTO_BRICKS:
        b *= 2
    return b


def brick_boxes(shape: tuple[int, int, int], brick: int) -> list[Box]:
    """The bricks of a `(z, y, x)` grid: `brick` cells per axis, each box holding its far face's
    points too (the next brick's first), in z, y, x order."""
    def cuts(n: int) -> list[tuple[int, int]]:
        if n == 1:
            return [(0, 1)]
        return [(i * brick, min((i + 1) * brick, n - 1) + 1) for i in range(-(-(n - 1) // brick))]

    return [Box(z0, z1, y0, y1, x0, x1) for z0, z1 in cuts(shape[0]) for y0, y1 in cuts(shape[1]) for x0, x1 in cuts(shape[2])]


def _owned(box: Box, shape: tuple[int, int, int]) -> tuple[slice, slice, slice]:
    """The points of a brick's array that no later brick holds (each grid point counted once)."""
    def own(lo: int, hi: int, n: int) -> slice:
        return slice(0, hi - lo if hi >= n else hi - lo - 1)

    return (own(box.z0, box.z1, shape[0]), own(box.y0, box.y1, shape[1]), own(box.x0, box.x1, shape[2]))


@dataclass(frozen=True)
class ViewSpec:
    view_id: int
    direction: tuple[float, float, float]
    up: tuple[float, float, float]
    #: A closer sample of a region (on demand): `(full_px, x0, y0)`, the image is pixels `x0 ..`,
    #: rows `y0 ..` of the view at `full_px` pixels; None for the whole view.
    window: tuple[int, int, int] | None = None
    #: The view's own ε and base layer ε (the quality target's calibration, per view); None:
    #: the build's.
    epsilon: float | None = None
    base_epsilon: float | None = None

    def cast_kwargs(self, build: BuildRequest) -> dict:
        """The build's cast options for this view."""
        kw = build.cast_kwargs()
        return kw if self.epsilon is None else {**kw, "epsilon": self.epsilon}


@dataclass(frozen=True)
class BrickRequest:
    """One Dask task: read brick `box` once and cast the parts of every view of the pass in it."""

    source_key: str
    volume_open: tuple  # (path, kwargs items) to reopen the volume on a remote worker
    box: Box
    shape: tuple[int, int, int]
    spacing: tuple[float, float, float]
    value_range: tuple[float, float]
    views: tuple[ViewSpec, ...]
    build: BuildRequest
    histogram: bool
    #: The store's quantiser `(scalar_bits, t_quantum, t_dtype)` for the parts' knots (`Part`),
    #: or None to keep them as floats (a build that simplifies after the merge).
    quant: tuple | None = None


@dataclass(frozen=True)
class ViewWrite:
    """One Dask task: merge view `view_id`'s tiles from its bricks' parts and write it."""

    store: str
    view_id: int
    build: BuildRequest
    #: The view's own ε and base layer ε (`ViewSpec`); None: the build's.
    epsilon: float | None = None
    base_epsilon: float | None = None


# Sources opened by this process, by key (a remote worker fills it on first use).
_SOURCES: dict[str, Any] = {}
_SOURCES_LOCK = threading.Lock()


def _open_source(key: str, open_args: tuple) -> VolumeSource:
    """The source `key` of this process, opened from `open_args` (path, options) on first use."""
    with _SOURCES_LOCK:
        src = _SOURCES.get(key)
        if src is None:
            path, kwargs = open_args
            src = _SOURCES[key] = open_volume(path, **dict(kwargs))
        return src


def _source(req: BrickRequest) -> VolumeSource:
    return _open_source(req.source_key, req.volume_open)


def normalise(a: np.ndarray, value_range: tuple[float, float]) -> np.ndarray:
    """Scalars of any supported dtype as float32 in [0, 1] by `value_range`; NaN/inf become 0."""
    lo, hi = value_range
    scale = 1.0 / (hi - lo) if hi > lo else 0.0
    v = (a.astype(np.float64, copy=False) - lo) * scale
    if a.dtype.kind == "f":
        v[~np.isfinite(v)] = 0.0
    np.clip(v, 0.0, 1.0, out=v)
    return v.astype(np.float32)


def _volume_of(raw: np.ndarray, req: BrickRequest, stats: dict) -> Any:
    """Brick `req.box`'s points `raw` (in the source's dtype) normalised, as a core volume;
    `stats` gains the normalisation's time and, when asked, the histogram of the points the
    brick owns."""
    t0 = time.perf_counter()
    data = normalise(raw, req.value_range)
    stats["seconds"]["normalise"] = stats["seconds"].get("normalise", 0.0) + time.perf_counter() - t0
    if req.histogram:
        h, _ = np.histogram(data[_owned(req.box, req.shape)], bins=HISTOGRAM_BINS, range=(0.0, 1.0))
        stats["histogram"] = h.astype(np.int64)
    return _core.Volume(np.ascontiguousarray(data), req.spacing)


def _brick_volume(req: BrickRequest, planes: bool = False) -> tuple[Any, dict]:
    """Brick `req.box` read from the source at once, its far faces included (a probed brick,
    the on-demand server's cache), as a core volume; and what was read (with its own first
    `planes` in its dtype, the far faces of the bricks before it, when asked)."""
    t0 = time.perf_counter()
    raw = _source(req).read(req.box)
    stats: dict[str, Any] = {"bytes_read": int(raw.nbytes), "seconds": {"read": time.perf_counter() - t0}}
    if planes:
        stats["planes"] = _planes(raw[_owned(req.box, req.shape)])
    return _volume_of(raw, req, stats), stats


def core_box(box: Box, shape: tuple[int, int, int]) -> Box:
    """The points of brick `box` that no other brick holds: the box less its far faces, where
    the next brick along starts (`_owned` as a box)."""
    z, y, x = _owned(box, shape)
    return Box(box.z0, box.z0 + z.stop, box.y0, box.y0 + y.stop, box.x0, box.x0 + x.stop)


def _done(_: Any) -> None:
    return None


def _read_core(req: BrickRequest, *_after: Any) -> dict:
    """One Dask task: brick `req.box`'s own points (`core_box`), read from the source in its
    dtype. The far faces come from the next bricks' reads (`_planes`), so that a source whose
    chunks align with the bricks has every chunk read and decoded once. (`_after`: the casts
    it waits for.)"""
    t0 = time.perf_counter()
    raw = _source(req).read(core_box(req.box, req.shape))
    return {"raw": raw, "bytes_read": int(raw.nbytes), "seconds": {"read": time.perf_counter() - t0}}


def _planes(core: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A brick's first plane of points across z, y and x (copies): the far faces of the bricks
    before it."""
    return (np.array(core[0]), np.array(core[:, 0]), np.array(core[:, :, 0]))


def _planes_of(read: dict) -> tuple:
    return _planes(read["raw"])


#: The bricks after a brick whose first points are its far faces, as (dz, dy, dx).
_AFTER = [(dz, dy, dx) for dz in (0, 1) for dy in (0, 1) for dx in (0, 1) if dz or dy or dx]


def _ghosted(core: np.ndarray, after: dict[tuple[int, int, int], tuple]) -> np.ndarray:
    """Brick points from its own `core` and the planes of the bricks `after` it (by offset):
    the core with its far faces, edges and corner appended where those bricks exist."""
    gz, gy, gx = ((1, 0, 0) in after), ((0, 1, 0) in after), ((0, 0, 1) in after)
    cz, cy, cx = core.shape
    out = np.empty((cz + gz, cy + gy, cx + gx), core.dtype)
    out[:cz, :cy, :cx] = core
    for (dz, dy, dx), (pz, py, px) in after.items():
        if dz and not dy and not dx:
            out[cz, :cy, :cx] = pz
        elif dy and not dz and not dx:
            out[:cz, cy, :cx] = py
        elif dx and not dz and not dy:
            out[:cz, :cy, cx] = px
        elif dz and dy and not dx:
            out[cz, cy, :cx] = pz[0, :]
        elif dz and dx and not dy:
            out[cz, :cy, cx] = pz[:, 0]
        elif dy and dx and not dz:
            out[:cz, cy, cx] = py[:, 0]
        else:
            out[cz, cy, cx] = pz[0, 0]
    return out


def _cast_core(req: BrickRequest, read: dict, offsets: tuple, after: list) -> dict:
    """One Dask task: brick `req`'s own points (`_read_core`) and the first planes of the
    bricks after it (`offsets`, `after`) joined, normalised and cast for every view of the pass."""
    stats: dict[str, Any] = {"bytes_read": read["bytes_read"], "seconds": dict(read["seconds"])}
    raw = _ghosted(read["raw"], dict(zip(offsets, after)))
    vol = _volume_of(raw, req, stats)
    del raw
    stats["parts"] = _cast_parts(vol, req, seconds=stats["seconds"])
    return stats


def _cast_parts(vol: Any, req: BrickRequest, pack: bool = True, seconds: dict | None = None) -> dict[Any, Any]:
    """The parts of every view's rays in one brick (its core volume `vol`): packed, one `Part`
    by view id (what a build holds until the merge), or as arrays by (view id, tile).
    `seconds` gains the time spent casting (with the in-brick simplification) and packing."""
    t_cast = t_pack = 0.0
    b = req.box
    dims = [req.shape[2], req.shape[1], req.shape[0]]
    origin = [b.x0, b.y0, b.z0]
    n, tp = req.build.image_px, req.build.tile_px
    nt = -(-n // tp)
    parts: dict[Any, Any] = {}
    for v in req.views:
        t0 = time.perf_counter()
        c = _core.cast_brick(vol, origin, dims, list(v.direction), list(v.up), presimplify=req.build.presimplify, window=v.window,
                             **v.cast_kwargs(req.build))
        t1 = time.perf_counter()
        t_cast += t1 - t0
        pix = c["pixels"]
        if pix.size == 0:
            continue
        tiles = (pix // n // tp) * nt + (pix % n) // tp
        starts = np.flatnonzero(np.r_[True, tiles[1:] != tiles[:-1]])
        ends = np.r_[starts[1:], pix.size]
        koff = np.concatenate(([0], np.cumsum(c["counts"], dtype=np.int64)))
        raw_total = int(c["raw_knots"])
        if pack:
            # One packed part for the brick's rays of the view, all its tiles.
            knots: tuple = (c["knots"],)
            if req.quant is not None:
                q = Quantiser(*req.quant)
                knots = (q.encode_t(c["knots"][:, 0], c["counts"]), q.encode_s(c["knots"][:, 1]))
            parts[v.view_id] = Part.pack(pix, c["counts"], knots, c["mm"], raw_total, req.quant, tiles[starts], starts)
        else:
            if req.quant is not None:
                q = Quantiser(*req.quant)
                c["knots"] = q.decode_knots(q.encode_t(c["knots"][:, 0], c["counts"]), q.encode_s(c["knots"][:, 1]), c["counts"])
            for a, e in zip(starts, ends):
                # The brick's raw knot count for the view rides on its first tile's part.
                parts[(v.view_id, int(tiles[a]))] = (pix[a:e], c["counts"][a:e], c["knots"][int(koff[a]):int(koff[e])], c["mm"][a:e], raw_total)
                raw_total = 0
        t_pack += time.perf_counter() - t1
    if seconds is not None:
        seconds["cast"] = seconds.get("cast", 0.0) + t_cast
        seconds["pack"] = seconds.get("pack", 0.0) + t_pack
    return parts


def _cast_brick(req: BrickRequest) -> dict:
    """The parts of every view's rays in one brick, by (view id, tile), its histogram and its
    first planes, from one read of the whole brick (a probed brick)."""
    vol, out = _brick_volume(req, planes=True)
    out["parts"] = _cast_parts(vol, req, seconds=out["seconds"])
    return out


@dataclass(frozen=True)
class Part:
    """One brick's part of one view tile, packed: its pixel indices (as differences), knot
    counts, knots and ranges, each Blosc-compressed (zstd level 1 over shuffled bytes). With the
    store's quantiser (`quant`, a presimplified build), the knots are packed as the store's codes
    (depth differences along each ray, scalar codes): the merge joins presimplified parts as
    they are, so the store gets the same codes as from float knots, in a third of the bytes.
    The parts of a pass are what a build holds in memory between the casts and the merges
    (docs/scale.md), so their size sets the views a pass can take."""

    rays: int
    knots: int
    raw_knots: int
    blobs: tuple[bytes, ...]
    quant: tuple | None
    #: The image tiles the rays fall in, and each tile's first ray (the rays are tile-major).
    tiles: tuple[int, ...]
    tile_starts: tuple[int, ...]

    @staticmethod
    def pack(pixels: np.ndarray, counts: np.ndarray, knots: tuple, mm: np.ndarray, raw_knots: int, quant: tuple | None,
             tiles: np.ndarray, tile_starts: np.ndarray) -> "Part":
        """`knots`: `(t_codes, s_codes)` in the store's codes under `quant`, else `(knots,)`
        as float32 (K, 2)."""
        pixels = np.asarray(pixels, np.uint32)
        fields = [np.diff(pixels, prepend=np.uint32(0)), np.asarray(counts, np.uint32), *knots, np.ascontiguousarray(mm, np.float32)]
        return Part(int(pixels.size), int(knots[0].shape[0]), int(raw_knots), tuple(bytes(_PART_CODEC.encode(np.ascontiguousarray(f))) for f in fields),
                    quant, tuple(int(t) for t in tiles), tuple(int(a) for a in tile_starts))

    def by_tile(self) -> dict[int, tuple]:
        """The part unpacked, split by tile: `{tile: (pixels, counts, knots (K, 2) float32, mm
        (R, 2), raw_knots)}` (the brick's raw knot count rides on its first tile's)."""
        f = self.fields()
        pixels, counts, mm = f[0], f[1], f[-1].reshape(-1, 2)
        if self.quant is not None:
            q = Quantiser(*self.quant)
            knots = q.decode_knots(f[2], f[3], counts)
        else:
            knots = f[2].reshape(-1, 2)
        koff = np.concatenate(([0], np.cumsum(counts, dtype=np.int64)))
        ends = (*self.tile_starts[1:], self.rays)
        out, raw = {}, self.raw_knots
        for t, a, e in zip(self.tiles, self.tile_starts, ends):
            out[t] = (pixels[a:e], counts[a:e], knots[int(koff[a]):int(koff[e])], mm[a:e], raw)
            raw = 0
        return out

    def fields(self) -> list[np.ndarray]:
        """The packed arrays: pixels, counts, then `(t_codes, s_codes)` or the float knots, mm."""
        r, k = self.rays, self.knots
        q = Quantiser(*self.quant) if self.quant is not None else None
        specs = [(np.uint32, r), (np.uint32, r)] + ([(q.t_dtype, k), (q.s_dtype, k)] if q else [(np.float32, 2 * k)]) + [(np.float32, 2 * r)]
        out = []
        for blob, (dtype, n) in zip(self.blobs, specs):
            a = np.frombuffer(_PART_CODEC.decode(blob), dtype)
            if a.size != n:
                raise ValueError("a packed part's buffers do not hold its rays and knots")
            out.append(a)
        out[0] = np.cumsum(out[0], dtype=np.uint32)
        return out

    @property
    def nbytes(self) -> int:
        return sum(len(b) for b in self.blobs)


_PART_CODEC = Blosc(cname="zstd", clevel=1, shuffle=Blosc.SHUFFLE)


def _take_view(brick_out: dict, view_id: int) -> Any:
    """A brick's parts of one view: its `Part`, or its parts by tile."""
    parts = brick_out["parts"]
    if view_id in parts:
        return parts[view_id]
    return {t: p for k, p in parts.items() if isinstance(k, tuple) and k[0] == view_id for t in (k[1],)}


def _take_stats(brick_out: dict) -> dict:
    return {k: brick_out[k] for k in ("bytes_read", "histogram", "seconds") if k in brick_out}


def _take_planes(brick_out: dict) -> tuple:
    return brick_out["planes"]


def _part_nbytes(p: Any) -> int:
    return p.nbytes if isinstance(p, Part) else int(sum(a.nbytes for a in p[:4]))


def _part_bytes(brick_out: dict) -> dict[int, int]:
    """A brick's part bytes by view (what the pass sizing measures)."""
    out: dict[int, int] = {}
    for k, p in brick_out["parts"].items():
        vid = k[0] if isinstance(k, tuple) else k
        out[vid] = out.get(vid, 0) + _part_nbytes(p)
    return out


def _merge_tile(parts: list, tile: int, build: BuildRequest, epsilon: float | None = None) -> dict:
    """One tile of a view from its bricks' parts (packed or as arrays): its rays joined and
    simplified at `epsilon` (default the build's; a store holds no RLS-PRI since format 2)."""
    held = sum(_part_nbytes(p) for p in parts)
    raw = sum(int(p[4]) for p in parts)
    # Parts that crossed a network arrive as unaligned views of the message: aligned copies then.
    live = [tuple(np.require(a, dt, "CA") for a, dt in zip(p[:4], (np.uint32, np.uint32, np.float32, np.float32))) for p in parts if p[0].size]
    t = _core.merge_tile(live, image_px=build.image_px, tile=tile, tile_px=build.tile_px, simplifier=build.simplifier,
                         epsilon=build.epsilon if epsilon is None else epsilon, pin_extrema=build.peaks, presimplified=build.presimplify, rls=False)
    t["raw_knots"] = raw
    t["part_bytes"] = held
    return t


def assemble_view(tiles: dict[int, dict], image_px: int, tile_px: int) -> dict:
    """A view's arrays from its tiles (row-major tile index → a `merge_tile` result, or its
    `StoreWriter.encode`d codes; tiles no brick reaches are empty): per-pixel arrays placed in
    the image, knot lists concatenated tile by tile (the store's tile-major order)."""
    n, tp = image_px, tile_px
    nt = -(-n // tp)
    like: dict = next(iter(tiles.values()), {})
    encoded = bool(like.get("encoded"))
    layered = "ls_refine_t" in like
    lists = ("ls_t", "ls_s", "rls_t", "rls_s", *(("ls_refine_t", "ls_refine_s") if layered else ())) if encoded else ("ls_knots", "rls_knots")
    if encoded:
        mm = np.zeros((n, n, 2), like["mm"].dtype)
        mm[..., 0] = np.iinfo(like["mm"].dtype).max  # an empty pixel's code (min > max)
    else:
        mm = np.empty((n, n, 2), np.float32)
        mm[..., 0], mm[..., 1] = np.inf, -np.inf
    ls_counts = np.zeros((n, n), np.uint32)
    rls_counts = np.zeros((n, n), np.uint32)
    refine_counts = np.zeros((n, n), np.uint32)
    out_lists: dict[str, list] = {k: [] for k in (*lists, "rls_run_start")}
    raw = hit = part_bytes = 0
    for tile in sorted(tiles):
        t = tiles[tile]
        ty, tx = divmod(tile, nt)
        ys, xs = slice(ty * tp, min(n, (ty + 1) * tp)), slice(tx * tp, min(n, (tx + 1) * tp))
        mm[ys, xs] = t["mm"]
        ls_counts[ys, xs] = t["ls_counts"]
        rls_counts[ys, xs] = t["rls_counts"]
        if layered:
            refine_counts[ys, xs] = t["ls_refine_counts"]
        for k in out_lists:
            out_lists[k].append(t[k])
        raw += int(t["raw_knots"])
        hit += int(t["rays_hit"])
        part_bytes += int(t["part_bytes"])
    # (Without tiles the view is raw and empty.)
    empty = {"ls_knots": np.zeros((0, 2), np.float32), "rls_knots": np.zeros((0, 2), np.float32), "rls_run_start": np.zeros(0, np.uint8)}
    out = {k: np.concatenate(v) if v else empty[k] for k, v in out_lists.items()}
    return {"mm": mm, "ls_counts": ls_counts, "rls_counts": rls_counts, **({"ls_refine_counts": refine_counts} if layered else {}),
            **out, "raw_knots": raw, "rays_hit": hit, "part_bytes": part_bytes,
            **({"encoded": True} if encoded else {})}


def _write_view(req: ViewWrite, bricks_parts: list, writer: StoreWriter | None = None) -> tuple:
    """One view from the parts its bricks made (each brick's by tile): each tile merged, then
    encoded before the next, so that raw knots exist one tile at a time; the view written."""
    w = writer or StoreWriter.reopen(req.store)
    by_tile: dict[int, list] = {}
    held = 0
    for d in bricks_parts:
        if isinstance(d, Part):
            held += d.nbytes
            d = d.by_tile()
        for t, p in d.items():
            by_tile.setdefault(t, []).append(p)
    tiles = {}
    t_merge = t_encode = 0.0
    for t in sorted(by_tile):
        t0 = time.perf_counter()
        m = _merge_tile(by_tile.pop(t), t, req.build, req.epsilon)
        t1 = time.perf_counter()
        tiles[t] = w.encode(m, epsilon=req.epsilon, base_epsilon=req.base_epsilon)
        t_merge, t_encode = t_merge + t1 - t0, t_encode + time.perf_counter() - t1
    t0 = time.perf_counter()
    pri = assemble_view(tiles, req.build.image_px, req.build.tile_px)
    del tiles
    sizes = w.write_view(req.view_id, pri)
    seconds = {"merge": t_merge, "encode": t_encode, "write": time.perf_counter() - t0}
    # The bytes its parts held until now: packed where they came packed.
    return ("view", req.view_id, req.build.image_px ** 2, int(sum(sizes.values())), held or pri["part_bytes"], seconds)


def _sum_seconds(parts) -> dict[str, float]:
    out: dict[str, float] = {}
    for d in parts:
        for k, v in d.items():
            out[k] = out.get(k, 0.0) + float(v)
    return out


def _sum_stats(stats: list) -> dict:
    out = {"bytes_read": sum(s["bytes_read"] for s in stats), "seconds": _sum_seconds(s.get("seconds", {}) for s in stats)}
    hs = [s["histogram"] for s in stats if "histogram" in s]
    if hs:
        out["histogram"] = np.sum(hs, axis=0)
    return out


def view_table(dims, spacing, base: str, level: int, image_px: int, antipodes: bool) -> tuple[list[dict], float]:
    """The store's view table (`{id, level, direction, up[, antipode_of]}` per view sample of
    the geodesic sphere up to `level`) and the cameras' depth (the bounding sphere's diameter)."""
    cams = [(i, lv, _core.camera(list(dims), list(spacing), [-float(c) for c in v], None, image_px))
            for i, (v, lv) in enumerate(zip(*_core.view_sphere(base, level)[:2]))]
    views = [{"id": i, "level": int(lv), "direction": [round(c, 12) for c in cam["direction"]], "up": [round(c, 12) for c in cam["up"]]}
             for i, lv, cam in cams]
    if antipodes:
        pair_antipodes(views)
    return views, 2 * cams[0][2]["radius"]


def build(
    source: VolumeSource | str | os.PathLike,
    *,
    out: str | os.PathLike,
    level: int = 2,
    image_px: int = 512,
    epsilon: float | None = None,
    quality_db: float | None = None,
    quality_tfs: tuple[str, ...] | list[str] | None = None,
    sampling: str = BUILD["sampling"],
    step_vox: float = BUILD["step_vox"],
    simplifier: str = BUILD["simplifier"],
    tile_px: int = BUILD["tile_px"],
    base: str = "icosahedron",
    scalar_bits: int | None = None,
    overwrite: bool = False,
    scheduler: Any = None,
    progress: bool = True,
    ortho3: bool = False,
    peaks: bool = True,
    exact_mm: bool = False,
    brick: int | None = None,
    presimplify: bool = True,
    threads: int | None = None,
    memory_budget_bytes: int | None = None,
    antipodes: bool = True,
    base_epsilon: float | None = None,
) -> Path:
    """Build (or resume) the store `out` for every view sample of geodesic `level`; with
    `ortho3`, also the three orthogonal LS-PRIs along the volume axes (seed ch. 9, built slab
    by slab). With `peaks` (default), each ray also gets a knot at the true peak of the
    trilinear field next to each local maximum of its samples that rises more than
    `epsilon / 2` above it, and the simplifier keeps the ray's significant extrema (swings of
    at least `2 * epsilon`) at their exact values. The MM-PRI holds each ray's knots' min and
    max; with `exact_mm`, the exact extrema of the trilinear field along the ray instead.

    The volume is read in bricks of `brick` cells (default `auto_brick`: 128, or 256 for a
    volume of more than 4096 such bricks; docs/scale.md); `presimplify` simplifies
    each ray's part in its brick (ends kept exactly), else the joined ray is simplified.
    `threads` (local threads; default every core) and `memory_budget_bytes` (the parts one
    pass may hold; default a quarter of this machine's memory, or half the workers' limits
    of a `distributed.Client`) size the work.

    ε (`epsilon`, normalised scalar units) is chosen for the quality target `quality_db`
    (default `quality.DEFAULT_QUALITY_DB`): the emission–absorption PSNR against the fine-step
    oracle under each of `quality_tfs` (presets or TF files; default every preset), calibrated
    on a few low-resolution views before the build (precompute/quality.py). An `epsilon` given
    overrides the target (then `quality_db` must be None).

    With `antipodes` (default) only one view of each antipodal pair is cast and stored: the
    other sees the same rays reversed, and readers derive it (docs/store-format.md), which
    halves the build and the store on the icosahedral and octahedral spheres.

    Each view's LS-PRI is stored in two layers (docs/store-format.md, "Layers"): a base layer,
    each spline re-simplified at `base_epsilon` (default `base_epsilon_for(epsilon)`), that a
    client draws first, and the refinement, the other knots.

    Returns the store path. Raises `PixelrayError` for bad parameters or an incompatible
    existing store.
    """
    if epsilon is not None and quality_db is not None:
        raise PixelrayError("give a quality target or an epsilon, not both.")
    if Path(out).exists() and not Path(out).is_dir():
        raise PixelrayError(f"{out}: exists and is not a folder (the store is a folder; choose another --out).")
    quality = None if epsilon is not None else float(DEFAULT_QUALITY_DB if quality_db is None else quality_db)
    tfs = tuple(str(t) for t in (quality_tfs or PRESETS)) if quality is not None else ()
    req = BuildRequest(int(level), int(image_px), float(epsilon if epsilon is not None else 0.0), str(sampling), float(step_vox), str(simplifier),
                       int(tile_px), str(base), bool(ortho3), bool(peaks), bool(exact_mm), DEFAULT_BRICK if brick is None else int(brick),
                       bool(presimplify), quality, tfs, bool(antipodes), None if base_epsilon is None else float(base_epsilon))
    req.validate()
    tf_objs = _quality_tfs(tfs)
    src = open_volume(source) if isinstance(source, (str, os.PathLike)) else source
    levels = getattr(src, "levels", None)
    if levels and "source_level" not in getattr(src, "open_kwargs", {}):
        # An OME-Zarr pyramid: cast the level that matches the image's pixels, not the finest.
        pick = pick_source_level(levels, req.image_px)
        if pick != src.level:
            src = open_volume(src.path, **{**src.open_kwargs, "source_level": pick})
    if brick is None:
        req = replace(req, brick=auto_brick(tuple(int(v) for v in src.shape)))
    if scalar_bits is None:
        scalar_bits = 8 if src.dtype.itemsize == 1 and src.dtype.kind in "ui" else 16
    if scalar_bits not in (8, 16):
        raise PixelrayError(f"scalar bits {scalar_bits} must be 8 or 16.")
    if threads is not None and not (1 <= int(threads) <= 1024):
        raise PixelrayError(f"threads {threads} must be 1..1024.")
    shape = tuple(int(v) for v in src.shape)
    dims = [shape[2], shape[1], shape[0]]
    spacing = tuple(float(s) for s in src.spacing)
    t0 = time.perf_counter()
    stats: dict = {"bytes_read": 0, "passes": 0, "seconds": {}}
    key = f"{os.path.abspath(src.path)}:{id(src)}"
    open_args = (src.path, tuple(sorted(getattr(src, "open_kwargs", {}).items())))
    run = _Runner(scheduler, threads, memory_budget_bytes)
    lo, hi = _value_range(src, key, open_args, req, run, progress, stats)
    if not hi > lo:
        warnings.warn(f"{src.path}: the volume is constant (every value is {lo:g}): every image shows that one value.")
    h = req.step_vox * min(spacing) if req.sampling == "uniform" else min(spacing)
    t_quantum = h / 8 if req.sampling == "uniform" else h / 64
    try:
        views, depth = view_table(dims, spacing, req.base, req.level, req.image_px, req.antipodes)
    except ValueError as e:
        raise PixelrayError(f"{src.path}: {e}.") from e
    stored = [v for v in views if "antipode_of" not in v]
    calibration = None
    if quality is not None:
        calibration = _calibrate(src, out, overwrite, req, tf_objs, (lo, hi), Quantiser(scalar_bits, t_quantum, "<u4"), views, progress, stats)
        req = replace(req, epsilon=float(calibration["epsilon"]))
    # Each view's own ε where the calibration chose it per view (else the build's), and its
    # base layer's: the one given, else `base_epsilon_for` its ε.
    own_eps = view_epsilons(calibration)
    base_given = req.base_epsilon
    if req.base_epsilon is None:
        req = replace(req, base_epsilon=base_epsilon_for(req.epsilon))
    spacing_deg = _core.view_sphere(req.base, req.level)[2]
    t_dtype = "<u2" if depth / t_quantum < 65000 else "<u4"
    meta = {
        "volume": {"source": Path(src.path).name, "dims": dims, "spacing": list(spacing), "dtype": src.dtype.name,
                   "value_range": [float(lo), float(hi)], "histogram": None,
                   **({"orientation": {"space": "LPS", "axes": src.orientation}} if getattr(src, "orientation", None) else {}),
                   **({"source_level": int(src.level), "source_levels": len(levels)} if levels else {})},
        "build": {**asdict(req), "quality_tfs": list(req.quality_tfs), "calibration": calibration,
                  "angular_spacing_deg": [list(s) for s in spacing_deg]},
        "quantisation": Quantiser(scalar_bits, t_quantum, t_dtype, knot_step_for(scalar_bits, req.epsilon)).to_attrs(),
        "views": views,
    }
    writer = StoreWriter(out, meta=meta, overwrite=overwrite)
    # Where `pixelray serve --volume` finds the source again, and how to open it (a hidden file:
    # the server's paths are not for its clients).
    writer.record_source(os.path.abspath(src.path), {k: list(v) if isinstance(v, tuple) else v for k, v in getattr(src, "open_kwargs", {}).items()})
    done = writer.done_views()
    if writer.resumed and done:
        # A resumed store's finished views are checked against their manifests: a damaged
        # one is set aside and built again, not counted as done.
        bad = set_aside(writer.path, damaged_views(writer.path, sorted(done & {v["id"] for v in stored})))
        if bad:
            warnings.warn(f"{writer.path}: {len(bad)} built views are damaged ({', '.join(map(str, bad[:8]))}"
                          f"{' ...' if len(bad) > 8 else ''}); they are built again.")
            done -= set(bad)
    _SOURCES[key] = src
    todo = []
    for v in stored:
        if v["id"] in done:
            continue
        e = own_eps.get(int(v["id"]))
        own = e is not None and e != req.epsilon
        todo.append(ViewSpec(v["id"], tuple(v["direction"]), tuple(v["up"]), None, e if own else None,
                             base_epsilon_for(e) if own and base_given is None else None))
    try:
        hist = writer.histogram()
        _compute(todo, writer, req, src, key, open_args, (float(lo), float(hi)), len(stored), len(done), run, progress, stats, need_hist=hist is None,
                 quant=part_quant(req, dict(meta["quantisation"])))
        hist = stats.get("histogram", hist)
    except BaseException:
        writer.close()
        raise
    finally:
        _SOURCES.pop(key, None)
    extra = {}
    if req.ortho3:
        try:
            if writer.resumed and writer.has_ortho3() and set_aside_ortho3(writer.path):
                warnings.warn(f"{writer.path}: the orthogonal LS-PRIs are damaged; they are built again.")
            if not writer.has_ortho3():
                _build_ortho3(src, key, open_args, (lo, hi), writer, req, run, progress)
        except BaseException:
            writer.close()
            raise
        extra["ortho3_bytes"] = int(sum(f.stat().st_size for f in (writer.path / "ortho3").rglob("*") if f.is_file()))
    seconds = time.perf_counter() - t0
    total = sum(f.stat().st_size for f in (writer.path / "views").rglob("*") if f.is_file())
    if hist is not None:
        writer.set_histogram([int(v) for v in hist])
        _warn_if_outliers_set_the_range(src.path, np.asarray(hist), (float(lo), float(hi)))
    # `bytes_per_view`: the store's bytes over every view it serves (a derived antipode costs
    # none); `bytes_per_stored_view`: what one view group holds, and a client downloads.
    writer.finalize({"views": len(views), "stored_views": len(stored), "stored_bytes": int(total),
                     "bytes_per_view": int(total / max(1, len(views))), "bytes_per_stored_view": int(total / max(1, len(stored))),
                     "last_build_seconds": round(seconds, 3), "last_build_bytes_read": int(stats["bytes_read"]),
                     "last_build_passes": int(stats["passes"]),
                     # Of the bytes read, the quality target's calibration crop (read once more).
                     "last_build_calibration_bytes_read": int(stats.get("calibration_bytes_read", 0)),
                     # Task seconds by stage, summed over threads and workers (docs/scale.md).
                     "last_build_stage_seconds": {k: round(v, 3) for k, v in stats["seconds"].items()}, **extra})
    return writer.path


def _quality_tfs(names: tuple[str, ...]) -> dict:
    """The quality target's TFs by name (presets or files); PixelrayError for one that does not load."""
    out = {}
    for n in names:
        try:
            out[n] = TransferFunction.load(n)
        except (OSError, ValueError) as e:
            raise PixelrayError(f"quality TF {n!r}: {e}") from e
    return out


def _recorded_calibration(out: str | os.PathLike, overwrite: bool, req: BuildRequest) -> dict | None:
    """The calibration of the store at `out` being resumed, where it was built with `req` (but
    for ε, which the calibration chose): a resume does not calibrate again."""
    root = Path(out) / "zarr.json"
    if overwrite or not root.exists():
        return None
    try:
        old = json.loads(root.read_text())["attributes"]["pixelray"]["build"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    now = {**asdict(req), "quality_tfs": list(req.quality_tfs)}
    if req.base_epsilon is None:
        del now["base_epsilon"]  # resolved from ε after the calibration
    cal = old.get("calibration") if isinstance(old, dict) else None
    if not isinstance(cal, dict) or any(old.get(k) != v for k, v in now.items() if k not in ("epsilon", "ortho3")):
        return None
    return cal if old.get("epsilon") == cal.get("epsilon") else None


def _calibrate(src: VolumeSource, out, overwrite: bool, req: BuildRequest, tfs: dict, value_range: tuple[float, float], quant: Quantiser,
               views: list[dict], progress: bool, stats: dict) -> dict:
    """Each stored view's ε for `req.quality_db` on the central crop of `src`
    (precompute/quality.py); the calibration's record for the store. Its seconds are the
    `calibrate` stage."""
    was = _recorded_calibration(out, overwrite, req)
    if was is not None:
        return was
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    t0 = time.perf_counter()
    shape = tuple(int(v) for v in src.shape)
    (z0, z1), (y0, y1), (x0, x1) = quality.central_crop(shape)
    served = {int(v["antipode_of"]) for v in views if "antipode_of" in v}
    todo = [quality.CalibrationView(int(v["id"]), tuple(v["direction"]), tuple(v["up"]), int(v["id"]) in served)
            for v in views if "antipode_of" not in v]
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]
    with Progress(*columns, disable=not progress, transient=True) as bar:
        task = bar.add_task(f"calibrating epsilon for {req.quality_db:g} dB", total=len(todo))
        raw = src.read(Box(z0, z1, y0, y1, x0, x1))
        stats["bytes_read"] += int(raw.nbytes)
        stats["calibration_bytes_read"] = int(raw.nbytes)
        data = normalise(raw, value_range)
        if min(data.shape) < 2:
            # A volume one point thick has no cells to cast: nothing to calibrate.
            cal = quality.Calibration(float(req.quality_db), quality.LOWEST, False, {}, 0, 0, [int(n) for n in data.shape[::-1]],
                                      list(req.quality_tfs))
        else:
            cast = {k: v for k, v in req.cast_kwargs().items() if k not in ("image_px", "epsilon")}
            cal = quality.calibrate(data, tuple(float(s) for s in src.spacing), quality_db=float(req.quality_db), cast=cast, quant=quant,
                                    tfs=tfs, views=todo, on_view=lambda: bar.update(task, advance=1))
    stats["seconds"]["calibrate"] = time.perf_counter() - t0
    return cal.to_attrs()


def _range_of(key: str, open_args: tuple, box: Box, fences: tuple[float, float] | None) -> RangeStats:
    """One Dask task: the `RangeStats` of the points of `box` (within `fences`, where given)."""
    return range_stats(_open_source(key, open_args).read(box), fences)


def _value_range(src: VolumeSource, key: str, open_args: tuple, req: BuildRequest, run: "_Runner", progress: bool, stats: dict) -> tuple[float, float]:
    """The volume's value range: as given (or measured before), else measured by the build's
    own workers, brick by brick, each point read once, and a float volume's points read again
    where it has outliers, to find the range of the rest (its seconds are the `range` stage)."""
    # A source that cannot be told its range measures it itself.
    known = src.known_range if hasattr(src, "known_range") and hasattr(src, "set_range") else src.value_range
    if known is not None:
        return float(known[0]), float(known[1])
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    shape = tuple(int(v) for v in src.shape)
    boxes = [core_box(b, shape) for b in brick_boxes(shape, req.brick)]
    t0 = time.perf_counter()
    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]

    def measure(what: str, fences: tuple[float, float] | None) -> RangeStats:
        dsk = {(what, i): (_range_of, key, open_args, b, fences) for i, b in enumerate(boxes)}
        with Progress(*columns, disable=not progress, transient=True) as bar:
            task = bar.add_task(what, total=len(boxes))
            return merge_range_stats(run.map(dsk, list(dsk), lambda _: bar.update(task, advance=1)))

    _SOURCES[key] = src
    try:
        whole = measure("measuring the value range", None)
        fences = outlier_fences(whole)
        inner = measure("leaving out its outliers", fences) if fences else None
    finally:
        _SOURCES.pop(key, None)
    lo, hi = (inner.lo, inner.hi) if inner is not None and inner.count else (whole.lo, whole.hi)
    if whole.count and not np.isfinite(float(hi) - float(lo)):
        raise PixelrayError(f"{src.path}: its values span [{lo:g}, {hi:g}], wider than a float holds; pass --value-range LO,HI.")
    src.set_range(whole, inner)  # type: ignore[attr-defined]
    stats["seconds"]["range"] = time.perf_counter() - t0
    return src.known_range  # type: ignore[attr-defined,return-value]


def _warn_if_outliers_set_the_range(path: str, hist: np.ndarray, value_range: tuple[float, float]) -> None:
    """Warn where all but a few of the volume's points fall in one bin (1/256) of its value
    range: a few outliers (one 1e30 in a float field) then set the range, and every image
    shows the rest as one value."""
    total, top = int(hist.sum()), int(hist.max(initial=0))
    rest = total - top
    if total and 0 < rest <= max(16, total // 100_000):
        warnings.warn(f"{path}: all but {rest} of its {total} points lie in 1/{hist.size} of its value range "
                      f"[{value_range[0]:g}, {value_range[1]:g}]: a few outliers set the range and the images show little; "
                      "pass --value-range LO,HI.")


def part_quant(req: BuildRequest, quantisation: dict) -> tuple | None:
    """The quantiser the parts of a build with `req` carry their knots in (`Part`): the store's
    own, where the merge joins presimplified parts as they are; None where it simplifies them."""
    if not req.presimplify:
        return None
    q = Quantiser.from_attrs(quantisation)
    return (q.scalar_bits, q.t_quantum, q.t_dtype.str)


#: Voxels of one slab of the orthogonal LS-PRIs' build (its float32 copy and the core's: 8 bytes
#: per voxel, 0.5 GB).
ORTHO3_SLAB_VOXELS = 1 << 26


def ortho3_slabs(shape: tuple[int, int, int]) -> list[tuple[Box, tuple[int, ...]]]:
    """The slabs the orthogonal LS-PRIs are built from, in the order they are stored, with the
    axes each gives whole: z-slabs hold whole rays along x and y (rows of z), then y-slabs
    whole rays along z (rows of y). Each slab has at most `ORTHO3_SLAB_VOXELS` voxels (at
    least one plane)."""
    nz, ny, nx = shape
    zs = max(1, ORTHO3_SLAB_VOXELS // (ny * nx))
    ys = max(1, ORTHO3_SLAB_VOXELS // (nz * nx))
    return ([(Box(z, min(nz, z + zs), 0, ny, 0, nx), (0, 1)) for z in range(0, nz, zs)]
            + [(Box(0, nz, y, min(ny, y + ys), 0, nx), (2,)) for y in range(0, ny, ys)])


def _ortho3_slab(key: str, open_args: tuple, box: Box, axes: tuple[int, ...], value_range, spacing, meta: dict, scalar_bits: int,
                 simplifier: str, epsilon: float) -> dict:
    """One Dask task: the rays along `axes` of one slab of the volume, as the store's codes
    `{axis: (counts, t codes, s codes)}`."""
    vol = _core.Volume(np.ascontiguousarray(normalise(_open_source(key, open_args).read(box), value_range)), list(spacing))
    out = {}
    for a in axes:
        counts, knots = _core.ortho3_axis(vol, a, simplifier=simplifier, epsilon=epsilon)
        out[a] = (counts, *ortho3_codes(meta, scalar_bits, a, counts, knots))
    return out


def _build_ortho3(src: VolumeSource, key: str, open_args: tuple, value_range, writer: StoreWriter, req: BuildRequest, run: "_Runner",
                  progress: bool) -> None:
    """The three orthogonal LS-PRIs (seed ch. 9), slab by slab on the build's workers (reading
    the volume twice: z-slabs, then y-slabs), written as they arrive, a few slabs per task
    slot in memory at a time."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    shape = tuple(int(v) for v in src.shape)
    slabs = ortho3_slabs(shape)
    o3 = writer.ortho3_writer(simplifier=req.simplifier, epsilon=req.epsilon)
    meta = {"volume": writer.meta["volume"]}
    columns = [TextColumn("[bold]orthogonal LS-PRIs"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]
    _SOURCES[key] = src
    try:
        with Progress(*columns, disable=not progress, transient=False) as bar:
            task = bar.add_task("ortho3", total=len(slabs))
            step = max(1, run.slots)
            for i in range(0, len(slabs), step):
                batch = slabs[i:i + step]
                dsk = {("ortho3", i + k): (_ortho3_slab, key, open_args, box, axes, value_range, tuple(src.spacing), meta, writer.quant.scalar_bits,
                                           req.simplifier, req.epsilon) for k, (box, axes) in enumerate(batch)}
                for out in run.map(dsk, list(dsk), lambda _: bar.update(task, advance=1)):
                    for a, (counts, t, s) in sorted(out.items()):
                        o3.append(a, counts, t, s)
        o3.commit()
    except BaseException:
        o3.abort()
        raise
    finally:
        _SOURCES.pop(key, None)


class _Runner:
    """Where the graph runs: local threads (`threads`, default every core) or a
    `distributed.Client`, and the memory one pass's parts may take."""

    def __init__(self, scheduler: Any, threads: int | None, budget: int | None):
        self.client = scheduler if hasattr(scheduler, "submit") else None
        self.scheduler = None if self.client is not None else scheduler
        self.threads = int(threads) if threads else (os.cpu_count() or 1)
        #: Tasks that run at once.
        self.slots = self.threads
        workers = list(self.client.scheduler_info().get("workers", {}).values()) if self.client is not None else []
        if self.client is not None:
            self.slots = max(1, sum(int(w.get("nthreads") or 1) for w in workers))
        if budget is None:
            if self.client is not None:
                limits = [w.get("memory_limit") or 0 for w in workers]
                budget = int(sum(limits) * 0.5) if limits and all(limits) else None
            if budget is None:
                try:
                    budget = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") * 0.25)
                except (ValueError, OSError, AttributeError):
                    budget = 2 << 30
        self.budget = max(1, int(budget))

    def probe(self, reqs: dict[int, BrickRequest]) -> tuple[dict[int, Any], dict[int, int]]:
        """Cast the bricks `reqs` (brick index → request) now: what stands for each in a later
        graph (a future on a cluster, the result here), and their part bytes by view."""
        dsk: dict = {}
        for bi, r in reqs.items():
            dsk[("probe", bi)] = (_cast_brick, r)
            dsk[("probe-size", bi)] = (_part_bytes, ("probe", bi))
        size_keys = [("probe-size", bi) for bi in reqs]
        sizes: dict[int, int] = {}
        if self.client is not None:
            futures = self.client.get(dsk, [("probe", bi) for bi in reqs] + size_keys, sync=False)
            held = dict(zip(reqs, futures[:len(reqs)]))
            per = self.client.gather(futures[len(reqs):])
        else:
            out = self._get(dsk, [("probe", bi) for bi in reqs])
            held = {bi: (_held, _Held(o)) for bi, o in zip(reqs, out)}
            per = [_part_bytes(o) for o in out]
        for d in per:
            for vid, b in d.items():
                sizes[vid] = sizes.get(vid, 0) + b
        return held, sizes

    def run(self, dsk: dict, keys: list, on_done) -> list:
        if self.client is not None:
            from distributed import as_completed

            futures = self.client.get(dsk, keys, sync=False)
            results = []
            for fut in as_completed(futures):
                r = fut.result()
                on_done(r)
                results.append(r)
            return results
        with _TaskCallback(lambda key, result: on_done(result) if isinstance(key, tuple) and key[0] == "view" else None):
            return self._get(dsk, keys)

    def map(self, dsk: dict, keys: list, on_each) -> list:
        """`keys` of a graph of independent tasks, in order, calling `on_each` as each ends."""
        if self.client is not None:
            from distributed import as_completed

            futures = self.client.get(dsk, keys, sync=False)
            for _ in as_completed(futures):
                on_each(None)
            return [f.result() for f in futures]
        with _TaskCallback(lambda key, _: on_each(key)):
            return self._get(dsk, keys)

    def _get(self, dsk: dict, keys: list) -> list:
        """`keys` of `dsk` on the local scheduler (threads, or the one named)."""
        import dask
        import dask.threaded

        if self.scheduler is None:
            return list(dask.threaded.get(dsk, keys, num_workers=self.threads))
        with dask.config.set(scheduler=self.scheduler):
            return list(dask.get(dsk, keys)) if self.scheduler == "sync" else list(dask.base.get_scheduler(scheduler=self.scheduler)(dsk, keys))


class _Held:
    """A value computed before its graph (a probed brick), carried through it untouched."""

    def __init__(self, value: Any):
        self.value = value


def _held(h: _Held) -> Any:
    return h.value


class _TaskCallback(Callback):
    """Calls `on_task(key, result)` as each task of a local graph ends."""

    def __init__(self, on_task):
        super().__init__()
        self._on_task = on_task

    def _posttask(self, key, result, dsk, state, worker_id):
        self._on_task(key, result)


def _graph(bricks: list[BrickRequest], views: list[ViewSpec], writer: StoreWriter, req: BuildRequest, shape, spacing, local: bool,
           cast=_cast_brick, window: int = 4, reach: np.ndarray | None = None) -> tuple[dict, list]:
    """The pass's task graph: brick reads and casts (or `cast(BrickRequest)` reading whole
    bricks), each brick's parts of each view that reaches it, one merge-and-write task per
    view. `bricks` come last first (`brick_boxes` reversed); `window`: reads ahead of casts;
    `reach`: `tiles_reached` of these bricks and views, where known."""
    if reach is None:
        reach = tiles_reached([br.box for br in bricks], views, shape, spacing, req)
    hit = (reach > 0).tolist()
    dsk: dict = {}
    of_view: dict[int, list] = {v.view_id: [] for v in views}
    index = {(br.box.z0, br.box.y0, br.box.x0): bi for bi, br in enumerate(bricks)}
    for bi, br in enumerate(bricks):
        bk = ("brick", bi)
        b = br.box
        if cast is _cast_brick:
            # Each brick reads its own points; its far faces are the next bricks' first planes.
            # The bricks come last first (z, y, x descending), so that a brick's next bricks are
            # read before it, and a read waits for the cast `window` bricks before it: raw points
            # of a few bricks per task slot are alive, not a slab's.
            gate = [("cast-done", bi - window)] if bi >= window else []
            dsk[("read", bi)] = (_read_core, br, *gate)
            dsk[("planes", bi)] = (_planes_of, ("read", bi))
            after = {}
            for dz, dy, dx in _AFTER:
                j = index.get((b.z1 - 1 if dz else b.z0, b.y1 - 1 if dy else b.y0, b.x1 - 1 if dx else b.x0))
                if j is not None and j != bi:
                    after[(dz, dy, dx)] = ("planes", j)
            dsk[bk] = (_cast_core, br, ("read", bi), tuple(after), list(after.values()))
            dsk[("cast-done", bi)] = (_done, bk)
        else:
            dsk[bk] = (cast, br)
        for vj, v in enumerate(views):
            if hit[bi][vj]:
                pk = ("part", bi, v.view_id)
                dsk[pk] = (_take_view, bk, v.view_id)
                of_view[v.view_id].append(pk)
    keys = []
    for v in views:
        vk = ("view", v.view_id)
        write = ViewWrite(str(writer.path), v.view_id, req, v.epsilon, v.base_epsilon)
        dsk[vk] = (_write_view, write, of_view[v.view_id], writer) if local else (_write_view, write, of_view[v.view_id])
        keys.append(vk)
    # What the bricks read (and, in the first pass, their histograms), summed.
    dsk[("stats",)] = (_sum_stats, [("stats", bi) for bi in range(len(bricks))])
    for bi in range(len(bricks)):
        dsk[("stats", bi)] = (_take_stats, ("brick", bi))
    keys.append(("stats",))
    return dsk, keys


#: The share of bricks (at most `PROBE_MAX`) a build casts first for every view to measure the
#: parts a view makes before it sizes its first pass.
PROBE_SHARE = 1 / 8
PROBE_MAX = 256
#: Headroom on measured part bytes (the views of a pass differ; a tile's merge unpacks its parts).
PART_HEADROOM = 1.25


def tiles_reached(boxes: list[Box], views: list[ViewSpec], shape, spacing, req: BuildRequest) -> np.ndarray:
    """How many image tiles of each view each brick's rays reach: `(bricks, views)`, views in
    the order given (0 where the brick's rays miss the view)."""
    dims = [shape[2], shape[1], shape[0]]
    if not boxes or not views:
        return np.zeros((len(boxes), len(views)), np.uint32)
    corners = [([b.x0, b.y0, b.z0], [b.x1 - 1, b.y1 - 1, b.z1 - 1]) for b in boxes]
    return _core.tiles_reached(dims, list(spacing), [list(v.direction) for v in views], [list(v.up) for v in views], corners,
                               image_px=req.image_px, tile_px=req.tile_px, windows=[v.window for v in views])


def _estimate_parts(sizes: dict[int, int], probe: list[int], n_bricks: int, views: list[ViewSpec], reach: np.ndarray) -> float:
    """The packed parts of `views` in all bricks, estimated from the probed bricks' (`sizes`,
    by view): per view, the probed bytes per image tile a brick reaches, times the tiles every
    brick reaches (`reach`, `tiles_reached` of all bricks and `views`: a brick at a corner
    meets fewer rays than one at the centre)."""
    every = reach.sum(axis=0, dtype=np.int64)
    some = reach[np.asarray(probe, np.int64)].sum(axis=0, dtype=np.int64) if probe else np.zeros(len(views), np.int64)
    total = 0.0
    for j, v in enumerate(views):
        got = sizes.get(v.view_id, 0)
        total += got * int(every[j]) / int(some[j]) if some[j] else got * n_bricks / max(1, len(probe))
    return total


def probe_bricks(n_bricks: int, slots: int = 1) -> list[int]:
    """The bricks a build probes first: a fixed pseudo-random spread (corners and centre alike),
    so that their parts, scaled by the brick count, estimate a view's; at least one per task
    slot (`slots`: the threads of every worker), so that none waits while the probe runs."""
    m = max(1, min(n_bricks, max(int(slots), min(PROBE_MAX, math.ceil(n_bricks * PROBE_SHARE)))))
    return sorted(int(i) for i in np.random.default_rng(0).choice(n_bricks, m, replace=False))


def _compute(todo, writer, req, src, key, open_args, value_range, n_views, n_done, run: _Runner, progress, stats, need_hist: bool,
             quant: tuple | None = None):
    if not todo:
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    shape = tuple(int(v) for v in src.shape)
    spacing = tuple(float(s) for s in src.spacing)
    # Last first: see `_graph`.
    boxes = brick_boxes(shape, req.brick)[::-1]
    columns = [TextColumn("[bold]building views"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]
    t0 = time.perf_counter()
    rays = [0]
    seen = [0]

    def brick_req(b, views, first):
        return BrickRequest(key, open_args, b, shape, spacing, value_range, tuple(views), req, need_hist and first, quant)

    # Probe: a spread of bricks cast for every view to be built. Their parts measure what a view
    # makes (scaled by the brick count), which sizes the first pass; their results are the
    # first pass's casts of those bricks, so the probe reads nothing twice.
    held: dict[int, Any] = {}
    per_view = 1 << 20
    # Which tiles of which views each brick reaches: for the estimate and every pass's graph.
    reach = tiles_reached(boxes, todo, shape, spacing, req)
    if len(todo) > 1 or len(boxes) > 1:
        probe = probe_bricks(len(boxes), run.slots)
        held, sizes = run.probe({bi: brick_req(boxes[bi], todo, True) for bi in probe})
        per_view = max(1 << 16, int(PART_HEADROOM * _estimate_parts(sizes, probe, len(boxes), todo, reach) / len(todo)))
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task("build", total=n_views, completed=n_done, rate="")

        def on_done(result):
            if isinstance(result, tuple) and isinstance(result[0], str) and result[0] == "view":
                rays[0] += result[2]
                seen[0] = max(seen[0], int(PART_HEADROOM * int(result[4])))
                stats["seconds"] = _sum_seconds([stats["seconds"], result[5]])
                dt = max(1e-9, time.perf_counter() - t0)
                bar.update(task, advance=1, rate=f"{rays[0] / dt / 1e6:.2f} Mrays/s")

        i = 0
        while i < len(todo):
            count = max(1, min(len(todo) - i, run.budget // max(1, per_view)))
            views = todo[i:i + count]
            first = stats["passes"] == 0
            bricks = [brick_req(b, views, first) for b in boxes]
            dsk, keys = _graph(bricks, views, writer, req, shape, spacing, local=run.client is None, window=2 * run.slots, reach=reach[:, i:i + count])
            if first:
                # The probed bricks, already cast (for these views and more), and their planes.
                for bi, h in held.items():
                    dsk[("brick", bi)] = h
                    dsk[("planes", bi)] = (_take_planes, ("brick", bi))
                    dsk.pop(("read", bi), None)
            results = run.run(dsk, keys, on_done)
            held = {}
            for r in results:
                if isinstance(r, dict) and "bytes_read" in r:
                    stats["bytes_read"] += r["bytes_read"]
                    stats["seconds"] = _sum_seconds([stats["seconds"], r["seconds"]])
                    if "histogram" in r:
                        stats["histogram"] = r["histogram"]
            stats["passes"] += 1
            i += count
            if seen[0]:
                # Later passes are sized by the largest view's parts measured so far.
                per_view = seen[0]
            if writer.closed:
                break
