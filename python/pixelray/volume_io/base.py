"""The `VolumeSource` protocol and the array-backed implementation all readers share."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import PixelrayError

#: The scalar types a volume may hold.
SUPPORTED_DTYPES = tuple(np.dtype(t) for t in ("u1", "i1", "u2", "i2", "u4", "i4", "f4", "f8"))

#: Voxels read per slab when scanning or loading a volume.
_SLAB_VOXELS = 1 << 24


@dataclass(frozen=True)
class Box:
    """A half-open voxel box `[z0, z1) × [y0, y1) × [x0, x1)`."""

    z0: int
    z1: int
    y0: int
    y1: int
    x0: int
    x1: int

    def slices(self) -> tuple[slice, slice, slice]:
        return (slice(self.z0, self.z1), slice(self.y0, self.y1), slice(self.x0, self.x1))


@runtime_checkable
class VolumeSource(Protocol):
    path: str
    #: numpy shape `(z, y, x)`.
    shape: tuple[int, int, int]
    #: world distance between grid points along `(x, y, z)`.
    spacing: tuple[float, float, float]
    dtype: np.dtype

    @property
    def value_range(self) -> tuple[float, float]: ...

    def read(self, box: Box) -> np.ndarray: ...


def check_dtype(path: str, dtype: Any) -> np.dtype:
    try:
        dt = np.dtype(dtype)
    except TypeError as e:
        raise PixelrayError(f"{path}: unknown data type {dtype!r}.") from e
    if dt.newbyteorder("=") not in SUPPORTED_DTYPES:
        names = ", ".join(d.name for d in SUPPORTED_DTYPES)
        raise PixelrayError(f"{path}: data type {dt.name} is not supported (use one of {names}).")
    return dt


def check_spacing(path: str, spacing: Any) -> tuple[float, float, float]:
    try:
        sp = tuple(float(v) for v in spacing)
    except (TypeError, ValueError) as e:
        raise PixelrayError(f"{path}: spacing {spacing!r} is not three numbers.") from e
    if len(sp) != 3 or not all(np.isfinite(v) and v > 0 for v in sp):
        raise PixelrayError(f"{path}: spacing {spacing!r} must be three positive numbers (x, y, z).")
    return sp  # type: ignore[return-value]


class ArrayVolume:
    """A `VolumeSource` over any array-like with numpy slicing (memmap, h5py, zarr, ...)."""

    def __init__(self, path: str, array: Any, spacing: Any, value_range: tuple[float, float] | None = None, transpose: bool = False):
        self.path = str(path)
        self._array = array
        self._transpose = transpose  # array is (x, y, z): read and reverse the axes
        shape = tuple(int(v) for v in array.shape)
        if len(shape) != 3:
            raise PixelrayError(f"{self.path}: expected a 3D array, found {len(shape)} dimensions {shape}.")
        if transpose:
            shape = shape[::-1]
        if min(shape) == 0:
            raise PixelrayError(f"{self.path}: the array is empty (shape {shape}).")
        if int(np.prod(shape)) < 2:
            raise PixelrayError(f"{self.path}: a volume of one voxel has no extent.")
        if min(shape) < 2:
            raise PixelrayError(f"{self.path}: a volume needs at least 2 points along every axis, this one is {shape[2]}x{shape[1]}x{shape[0]} "
                                f"(x, y, z): a single slice or line has no cells for a ray to cross.")
        self.shape = shape  # type: ignore[assignment]
        self.dtype = check_dtype(self.path, array.dtype)
        self.spacing = check_spacing(self.path, spacing)
        self._range = value_range
        self._nonfinite_warned = False

    def read(self, box: Box) -> np.ndarray:
        z, y, x = box.slices()
        if self._transpose:
            a = np.asarray(self._array[x, y, z]).transpose(2, 1, 0)
        else:
            a = np.asarray(self._array[z, y, x])
        return a

    def slabs(self):
        """Boxes of whole z-slabs covering the volume, each of about `_SLAB_VOXELS` voxels."""
        nz, ny, nx = self.shape
        step = max(1, _SLAB_VOXELS // (ny * nx))
        for z0 in range(0, nz, step):
            yield Box(z0, min(nz, z0 + step), 0, ny, 0, nx)

    @property
    def value_range(self) -> tuple[float, float]:
        """The scalar range mapped to [0, 1]: as given, or measured (a serial read of the whole
        volume here; `pixelray.build` measures it on its workers and calls `set_range`)."""
        if self._range is None:
            lo, hi, bad = np.inf, -np.inf, 0
            for box in self.slabs():
                a, b, n = finite_range(self.read(box))
                lo, hi, bad = min(lo, a), max(hi, b), bad + n
            self.set_range(lo, hi, bad)
        assert self._range is not None
        return self._range

    @property
    def known_range(self) -> tuple[float, float] | None:
        """The value range if it is given or already measured, else None."""
        return self._range

    def set_range(self, lo: float, hi: float, nonfinite: int = 0) -> None:
        """Record the measured range of the finite values (and how many were not finite)."""
        if not np.isfinite(lo):
            raise PixelrayError(f"{self.path}: the volume holds no finite values.")
        if nonfinite:
            self._warn_nonfinite(nonfinite)
        self._range = (float(lo), float(hi))

    def _warn_nonfinite(self, n: int) -> None:
        if not self._nonfinite_warned:
            self._nonfinite_warned = True
            warnings.warn(f"{self.path}: {n} NaN/inf voxels are treated as empty (the bottom of the value range).", stacklevel=3)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {Path(self.path).name} shape(z,y,x)={self.shape} {self.dtype.name} spacing(x,y,z)={self.spacing}>"


def finite_range(a: np.ndarray) -> tuple[float, float, int]:
    """`(min, max)` of the finite values of `a` (`(inf, -inf)` when there are none) and how many
    values are not finite."""
    bad = 0
    if a.dtype.kind == "f":
        finite = np.isfinite(a)
        bad = int(a.size - np.count_nonzero(finite))
        if bad:
            a = a[finite]
    if not a.size:
        return np.inf, -np.inf, bad
    return float(a.min()), float(a.max()), bad


def load_normalised(source: VolumeSource, value_range: tuple[float, float] | None = None) -> np.ndarray:
    """The whole volume as float32 `(z, y, x)` in [0, 1]; NaN/inf voxels become 0 (empty)."""
    lo, hi = value_range or source.value_range
    scale = 1.0 / (hi - lo) if hi > lo else 0.0
    out = np.empty(source.shape, dtype=np.float32)
    boxes = source.slabs() if hasattr(source, "slabs") else [Box(0, source.shape[0], 0, source.shape[1], 0, source.shape[2])]
    for box in boxes:
        a = source.read(box).astype(np.float64, copy=False)
        v = (a - lo) * scale
        if a.dtype.kind == "f":
            v[~np.isfinite(v)] = 0.0
        np.clip(v, 0.0, 1.0, out=v)
        out[box.slices()] = v
    return out
