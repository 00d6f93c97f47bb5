"""Store layout constants and the quantisers (docs/store-format.md)."""

from __future__ import annotations

import math

import numpy as np

from .. import _core

#: The format this pixelray writes, and those it reads (docs/store-format.md): version 2 holds
#: no RLS-PRI, which readers derive from the LS-PRI; version 3 holds one view of each
#: antipodal pair, from which readers derive the other (`antipode_of`); version 4 holds each
#: LS-PRI in two layers, a coarse base (`ls_*`) and its refinement (`ls_refine_*`); version 5
#: stores each depth code in a byte, the codes that do not fit whole beside (`split_depths`).
FORMAT_VERSION = 5
READ_VERSIONS = (1, 2, 3, 4, 5)
FORMAT_NAME = "pixelray-pri-store"
#: Knots per chunk of the 1-D knot arrays.
KNOT_CHUNK = 131072
#: zstd level of every chunk. Level 1 against 3 on a 512² view of a 16-bit volume (22.8 MB of
#: codes): 1.2 % more bytes, half the encoding time (0.11 s against 0.22 s on one core).
ZSTD_LEVEL = 1


#: Format 5's byte of a depth code that is stored whole in `{prefix}_t_wide` (docs/store-format.md,
#: "Depth codes"): most codes are a step's multiple below 255 (at a 0.5-voxel step, 8 codes a
#: step), and zstd codes a byte stream of them in about 1 bit a knot less than 16-bit codes on CT
#: and MRI views (bench/RESULTS.md, "Knot coding").
T_ESCAPE = 255


def split_depths(codes: np.ndarray, wide_dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """Format 5's two arrays of depth codes: a byte per knot (`T_ESCAPE` where the code is
    `T_ESCAPE` or more) and, in knot order, the codes the bytes escape, whole."""
    codes = np.asarray(codes)
    wide = codes >= T_ESCAPE
    return np.minimum(codes, T_ESCAPE).astype(np.uint8), codes[wide].astype(wide_dtype)


def join_depths(narrow: np.ndarray, wide: np.ndarray, wide_dtype: np.dtype) -> np.ndarray:
    """The depth codes `split_depths` split (ValueError if the arrays disagree)."""
    esc = np.asarray(narrow) == T_ESCAPE
    n = int(np.count_nonzero(esc))
    if n != wide.size:
        raise ValueError(f"{n} depth codes are escaped but {wide.size} are stored whole")
    out = np.asarray(narrow).astype(np.dtype(wide_dtype).newbyteorder("="))
    out[esc] = wide
    return out


#: On-demand view ids start here; view `ONDEMAND_BASE + k` is the group `ondemand/{k:06d}`.
ONDEMAND_BASE = 1_000_000


def view_key(view_id: int) -> str:
    return f"{view_id:06d}"


def view_path(view_id: int) -> str:
    """The group of a view in its store: `views/NNNNNN`, or `ondemand/NNNNNN` for an on-demand one."""
    if view_id >= ONDEMAND_BASE:
        return f"ondemand/{view_key(view_id - ONDEMAND_BASE)}"
    return f"views/{view_key(view_id)}"


def pair_antipodes(views: list[dict]) -> int:
    """Mark each view whose antipode comes earlier in `views` (direction negated, same up: the
    same rays reversed, the image mirrored; `pixelray_core::pri::antipode_ls`) with
    `antipode_of`: that view's id, which is stored in its place. Returns the views marked.
    The icosahedral and octahedral spheres pair every view; the tetrahedron none."""
    first: dict[tuple, int] = {}
    marked = 0
    for v in views:
        key = tuple(round(float(c), 9) + 0.0 for c in (*v["direction"], *v["up"]))
        anti = tuple(round(-float(c), 9) + 0.0 for c in v["direction"]) + key[3:]
        j = first.get(anti)
        if j is not None:
            v["antipode_of"] = j
            marked += 1
        else:
            first.setdefault(key, int(v["id"]))
    return marked


#: A knot's scalar code is rounded to a multiple of the largest power of two at most
#: ε / KNOT_STEP_PER_EPSILON of the value range (`knot_step_for`): the spline is within ε of
#: the ray already, and the rounding adds at most ε / 16. A 16-bit store's codes below that
#: step are the data's noise, and zstd codes them at about a bit each (docs/store-format.md,
#: "Knot scalar codes").
KNOT_STEP_PER_EPSILON = 8


def knot_step_for(scalar_bits: int, epsilon: float) -> int:
    """The step (in scalar codes, a power of two, at least 1) of knot scalar codes at `epsilon`."""
    step = float(epsilon) * ((1 << scalar_bits) - 1) / KNOT_STEP_PER_EPSILON
    return 1 << int(math.floor(math.log2(step))) if step >= 2 else 1


class Quantiser:
    """Scalar codes `round(s * (2^bits - 1))` (a knot's rounded to a multiple of `knot_step`);
    depth codes `round(t / t_quantum)`, stored as differences along each pixel's knot list (the
    first knot absolute)."""

    def __init__(self, scalar_bits: int, t_quantum: float, t_dtype: str, knot_step: int = 1):
        if scalar_bits not in (8, 16):
            raise ValueError("scalar_bits must be 8 or 16")
        self.scalar_bits = scalar_bits
        self.s_max = (1 << scalar_bits) - 1
        self.s_dtype = np.dtype("u1" if scalar_bits == 8 else "<u2")
        self.t_quantum = float(t_quantum)
        self.t_dtype = np.dtype(t_dtype)
        if knot_step < 1 or knot_step & (knot_step - 1) or knot_step > self.s_max:
            raise ValueError(f"knot_step {knot_step} must be a power of two below 2^{scalar_bits}")
        self.knot_step = int(knot_step)

    def to_attrs(self) -> dict:
        return {"scalar_bits": self.scalar_bits, "scalar_scale": 1.0 / self.s_max, "scalar_offset": 0.0,
                "t_quantum": self.t_quantum, "t_dtype": self.t_dtype.str, "t_coding": "delta_per_pixel", "knot_scalar_step": self.knot_step}

    @staticmethod
    def from_attrs(a: dict) -> "Quantiser":
        return Quantiser(int(a["scalar_bits"]), float(a["t_quantum"]), a["t_dtype"], int(a.get("knot_scalar_step", 1)))

    def with_knot_step(self, knot_step: int) -> "Quantiser":
        return Quantiser(self.scalar_bits, self.t_quantum, self.t_dtype.str, knot_step)

    # scalars
    def encode_s(self, s: np.ndarray) -> np.ndarray:
        return np.rint(np.clip(s, 0.0, 1.0) * self.s_max).astype(self.s_dtype)

    def encode_knot_s(self, s: np.ndarray) -> np.ndarray:
        """Knot scalar codes: `encode_s` rounded to a multiple of `knot_step` (at most `s_max`)."""
        if self.knot_step == 1:
            return self.encode_s(s)
        k = self.knot_step
        c = np.rint(np.clip(np.asarray(s, np.float64), 0.0, 1.0) * (self.s_max / k)) * k
        return np.minimum(c, self.s_max).astype(self.s_dtype)

    def decode_s(self, c: np.ndarray) -> np.ndarray:
        return c.astype(np.float32) * np.float32(1.0 / self.s_max)

    def encode_mm(self, mm: np.ndarray) -> np.ndarray:
        """(N, N, 2) min/max; empty pixels (min > max) become (s_max, 0)."""
        empty = ~(mm[..., 0] <= mm[..., 1])
        c = self.encode_s(np.where(np.isfinite(mm), mm, 0.0))
        c[empty, 0] = self.s_max
        c[empty, 1] = 0
        return c

    def decode_mm(self, c: np.ndarray) -> np.ndarray:
        mm = self.decode_s(c)
        empty = c[..., 0] > c[..., 1]
        mm[empty] = np.nan
        return mm

    # depths (pixelray_core::quant: one implementation, no int64 temporaries)
    def encode_t(self, t: np.ndarray, counts_in_order: np.ndarray) -> np.ndarray:
        return _core.encode_depths(np.ascontiguousarray(t, np.float32), np.ascontiguousarray(counts_in_order, np.uint32),
                                   quantum=self.t_quantum, wide=self.t_dtype.itemsize > 2).astype(self.t_dtype, copy=False)

    def decode_knots(self, d: np.ndarray, s: np.ndarray, counts_in_order: np.ndarray) -> np.ndarray:
        """Knots `(K, 2)` of `(t, s)` from depth codes `d` and scalar codes `s` in one parallel
        pass of the core (`pixelray_core::quant::decode_knots`): depths `Σ d × t_quantum` along
        each pixel's list, scalars as `decode_s` gives them."""
        d = np.asarray(d)
        if d.dtype not in (np.uint16, np.uint32):
            d = d.astype(np.uint32)
        return _core.decode_knots(np.ascontiguousarray(d, d.dtype.newbyteorder("=")), np.ascontiguousarray(s, self.s_dtype.newbyteorder("=")),
                                  np.ascontiguousarray(counts_in_order, np.uint32), quantum=self.t_quantum, scalar_bits=self.scalar_bits)
