"""Store layout constants and the quantisers (docs/store-format.md)."""

from __future__ import annotations

import numpy as np

FORMAT_VERSION = 1
FORMAT_NAME = "pixelray-pri-store"
#: Knots per chunk of the 1-D knot arrays.
KNOT_CHUNK = 131072
#: zstd level of every chunk. Level 1 against 3 on a 512² view of a 16-bit volume (22.8 MB of
#: codes): 1.2 % more bytes, half the encoding time (0.11 s against 0.22 s on one core).
ZSTD_LEVEL = 1


#: On-demand view ids start here; view `ONDEMAND_BASE + k` is the group `ondemand/{k:06d}`.
ONDEMAND_BASE = 1_000_000


def view_key(view_id: int) -> str:
    return f"{view_id:06d}"


def view_path(view_id: int) -> str:
    """The group of a view in its store: `views/NNNNNN`, or `ondemand/NNNNNN` for an on-demand one."""
    if view_id >= ONDEMAND_BASE:
        return f"ondemand/{view_key(view_id - ONDEMAND_BASE)}"
    return f"views/{view_key(view_id)}"


class Quantiser:
    """Scalar codes `round(s * (2^bits - 1))`; depth codes `round(t / t_quantum)`, stored as
    differences along each pixel's knot list (the first knot absolute)."""

    def __init__(self, scalar_bits: int, t_quantum: float, t_dtype: str):
        if scalar_bits not in (8, 16):
            raise ValueError("scalar_bits must be 8 or 16")
        self.scalar_bits = scalar_bits
        self.s_max = (1 << scalar_bits) - 1
        self.s_dtype = np.dtype("u1" if scalar_bits == 8 else "<u2")
        self.t_quantum = float(t_quantum)
        self.t_dtype = np.dtype(t_dtype)

    def to_attrs(self) -> dict:
        return {"scalar_bits": self.scalar_bits, "scalar_scale": 1.0 / self.s_max, "scalar_offset": 0.0,
                "t_quantum": self.t_quantum, "t_dtype": self.t_dtype.str, "t_coding": "delta_per_pixel"}

    @staticmethod
    def from_attrs(a: dict) -> "Quantiser":
        return Quantiser(int(a["scalar_bits"]), float(a["t_quantum"]), a["t_dtype"])

    # scalars
    def encode_s(self, s: np.ndarray) -> np.ndarray:
        return np.rint(np.clip(s, 0.0, 1.0) * self.s_max).astype(self.s_dtype)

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

    # depths
    def encode_t(self, t: np.ndarray, counts_in_order: np.ndarray) -> np.ndarray:
        codes = np.rint(t.astype(np.float64) / self.t_quantum).astype(np.int64)
        if codes.size and (codes.min() < 0 or codes.max() > np.iinfo(self.t_dtype).max):
            raise ValueError("depth codes do not fit the depth dtype")
        d = np.diff(codes, prepend=0)
        starts = np.cumsum(counts_in_order, dtype=np.int64) - counts_in_order
        starts = starts[counts_in_order > 0]
        d[starts] = codes[starts]
        return d.astype(self.t_dtype)

    def decode_t(self, d: np.ndarray, counts_in_order: np.ndarray) -> np.ndarray:
        d = d.astype(np.int64)
        starts = (np.cumsum(counts_in_order) - counts_in_order)[counts_in_order > 0]
        # Reset the running sum at each pixel's first knot.
        c = np.cumsum(d)
        base = np.zeros_like(d)
        if starts.size:
            before = np.where(starts > 0, c[starts - 1], 0)
            base[starts] = before - np.concatenate(([0], before[:-1]))
        codes = c - np.cumsum(base)
        return (codes.astype(np.float64) * self.t_quantum).astype(np.float32)
