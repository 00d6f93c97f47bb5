"""Writing and reading Zarr v3 arrays synchronously, without zarr-python's asynchronous codec
pipeline.

A view is ten small arrays of about 500 inner chunks in all. zarr-python encodes each inner
chunk as its own asynchronous task, which costs about 0.6 ms a chunk on top of the compression:
a 512² view took 0.22–0.29 s to write against 0.07 s of zstd (bench/RESULTS.md). This module
does the same encoding synchronously and with the same libraries: the array metadata is
zarr-python's own (`ArrayV3Metadata`), chunks are compressed by numcodecs' zstd and checksummed
by google-crc32c (the implementations zarr-python's codecs call). What is written here is only
the shard layout of the Zarr v3 sharding specification: the encoded inner chunks one after
another, then the index (offset and length of each inner chunk, in C order, as little-endian
u64; both 2^64 − 1 for a chunk that is all fill value, which is not stored) and its crc32c.
Stock zarr-python and zarrita read the result (checked in tests/test_store.py).

`write_array` writes an array held whole; `AppendArray` one that grows along its first axis
and is never whole in memory (the orthogonal LS-PRIs of a volume larger than memory).

`read_array` reads a whole array back the same way: checksums checked by google-crc32c, then
every inner chunk of the arrays read together decompressed by libzstd on the core's threads
without the GIL, in place where a chunk is one run of its array (`_core.zstd_decode_into`;
numcodecs' zstd holds the GIL, so a thread pool of it decoded one chunk at a time). A view's
decode is then bounded by zstd, not by a task per chunk (a 512² view's reads took 0.16 s
through zarr-python). It reads the layouts `write_array` writes and hands any other array to
zarr-python.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import google_crc32c
import numcodecs
import numpy as np
from zarr.codecs import BytesCodec, Crc32cCodec, ShardingCodec, ShardingCodecIndexLocation, ZstdCodec
from zarr.core.buffer import default_buffer_prototype
from zarr.core.dtype import parse_dtype
from zarr.core.metadata.v3 import ArrayV3Metadata

from .. import _core
from ..errors import PixelrayError

#: An empty inner chunk's offset and length in a shard index.
_EMPTY = np.uint64(2**64 - 1)


def _checked(data: bytes) -> bytes:
    """`data` followed by its crc32c (the `crc32c` codec: four bytes, little endian)."""
    return data + int(google_crc32c.value(data)).to_bytes(4, "little")


def _stored_dtype(dtype: np.dtype) -> np.dtype:
    return dtype.newbyteorder("<") if dtype.itemsize > 1 else dtype


def _metadata(shape: tuple[int, ...], dtype: np.dtype, chunks: tuple[int, ...], shards: tuple[int, ...] | None,
              zstd_level: int, dimension_names: list[str]) -> bytes:
    """The array's `zarr.json`, as zarr-python writes it."""
    byte_codec = BytesCodec(endian="little" if dtype.itemsize > 1 else None)
    inner: list[Any] = [byte_codec, ZstdCodec(level=zstd_level), Crc32cCodec()]
    outer = tuple(shards) if shards is not None else tuple(chunks)
    if any(o % c for o, c in zip(outer, chunks)):
        raise ValueError(f"shard {outer} is not a multiple of the chunk {chunks}")
    codecs: list[Any] = [ShardingCodec(chunk_shape=tuple(chunks), codecs=inner)] if shards is not None else inner
    meta = ArrayV3Metadata(
        shape=shape, data_type=parse_dtype(dtype, zarr_format=3),
        chunk_grid={"name": "regular", "configuration": {"chunk_shape": list(outer)}},
        chunk_key_encoding={"name": "default", "configuration": {"separator": "/"}},
        fill_value=0, codecs=codecs, attributes={}, dimension_names=dimension_names)
    return meta.to_buffer_dict(default_buffer_prototype())["zarr.json"].to_bytes()


def _padded(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """`a` padded with zeros (the fill value) up to `shape`, as edge chunks are stored."""
    if a.shape == shape:
        return a
    out = np.zeros(shape, a.dtype)
    out[tuple(slice(0, s) for s in a.shape)] = a
    return out


def _write_block(path: Path, key: tuple[int, ...], block: np.ndarray, chunks: tuple[int, ...], sharded: bool, zstd: Any) -> None:
    """Store one chunk (or shard) of the array at `path`: `block` has the full chunk (shard)
    shape. Nothing is stored for a block of fill value only."""
    body = _shard(block, chunks, zstd) if sharded else (_checked(zstd.encode(block)) if block.any() else None)
    if body is not None:
        f = path.joinpath("c", *map(str, key))
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(body)


def write_array(path: Path, data: np.ndarray, *, chunks: tuple[int, ...], shards: tuple[int, ...] | None,
                zstd_level: int, dimension_names: list[str]) -> None:
    """Write `data` as the Zarr v3 array at `path` (a new directory), fill value 0, with chunks
    `bytes → zstd(level) → crc32c`, sharded by `shards` (`None`: unsharded). Chunks equal to the
    fill value are not stored, as zarr-python does by default."""
    data = np.asarray(data)
    dtype = _stored_dtype(data.dtype)
    data = data.astype(dtype, copy=False)
    meta = _metadata(data.shape, dtype, tuple(chunks), shards, zstd_level, dimension_names)
    path.mkdir(parents=True)
    (path / "zarr.json").write_bytes(meta)
    outer = tuple(shards) if shards is not None else tuple(chunks)
    zstd = numcodecs.Zstd(level=zstd_level)
    grid = [-(-s // o) for s, o in zip(data.shape, outer)]
    for key in itertools.product(*(range(g) for g in grid)):
        part = data[tuple(slice(k * o, (k + 1) * o) for k, o in zip(key, outer))]
        _write_block(path, key, np.ascontiguousarray(_padded(part, outer)), tuple(chunks), shards is not None, zstd)


class AppendArray:
    """A Zarr v3 array written as it grows along its first axis (rows), each block of rows
    (`shards`, or `chunks` unsharded) stored once it is full; the metadata, with the final
    shape, is written by `close`. Blocks span the other axes whole."""

    def __init__(self, path: Path, dtype: Any, *, row_shape: tuple[int, ...], chunks: tuple[int, ...], shards: tuple[int, ...] | None,
                 zstd_level: int, dimension_names: list[str]):
        self.path, self.dtype = Path(path), _stored_dtype(np.dtype(dtype))
        self.row_shape = tuple(row_shape)
        self.chunks, self.shards = tuple(chunks), (tuple(shards) if shards is not None else None)
        outer = self.shards or self.chunks
        if tuple(outer[1:]) != self.row_shape:
            raise ValueError(f"blocks {outer} must span the rows {self.row_shape} whole")
        self.block_rows = int(outer[0])
        self.level, self.dims = zstd_level, dimension_names
        self.rows = 0
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._zstd = numcodecs.Zstd(level=zstd_level)
        self.path.mkdir(parents=True)

    def append(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows).astype(self.dtype, copy=False)
        if rows.shape[1:] != self.row_shape:
            raise ValueError(f"rows of shape {rows.shape[1:]} where {self.row_shape} is expected")
        if not rows.shape[0]:
            return
        self._pending.append(rows)
        self._pending_rows += rows.shape[0]
        while self._pending_rows >= self.block_rows:
            self._flush(self.block_rows)

    def _flush(self, n: int) -> None:
        """Store the next block from the first `n` pending rows (padded when fewer)."""
        block = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        head, rest = block[:n], block[n:]
        self._pending, self._pending_rows = ([rest] if rest.shape[0] else []), int(rest.shape[0])
        key = (self.rows // self.block_rows,) + (0,) * len(self.row_shape)
        outer = (self.block_rows, *self.row_shape)
        _write_block(self.path, key, np.ascontiguousarray(_padded(head, outer)), self.chunks, self.shards is not None, self._zstd)
        self.rows += int(head.shape[0])

    def close(self) -> None:
        """Store the last, partial block and the metadata."""
        if self._pending_rows:
            self._flush(self._pending_rows)
        meta = _metadata((self.rows, *self.row_shape), self.dtype, self.chunks, self.shards, self.level, self.dims)
        (self.path / "zarr.json").write_bytes(meta)


def _shard(part: np.ndarray, chunks: tuple[int, ...], zstd: Any) -> bytes | None:
    """One shard's bytes (index at the end), or `None` when every inner chunk is empty."""
    corners = list(itertools.product(*(range(0, s, c) for s, c in zip(part.shape, chunks))))
    index = np.full((len(corners), 2), _EMPTY, np.uint64)
    pieces: list[bytes] = []
    at = 0
    for i, corner in enumerate(corners):
        block = np.ascontiguousarray(part[tuple(slice(o, o + c) for o, c in zip(corner, chunks))])
        if not block.any():
            continue
        body = _checked(zstd.encode(block))
        index[i] = (at, len(body))
        pieces.append(body)
        at += len(body)
    if not pieces:
        return None
    pieces.append(_checked(index.astype("<u8").tobytes()))
    return b"".join(pieces)


class ChunkError(PixelrayError):
    """A stored chunk or shard that does not decode: its checksum, size or index is wrong."""


def _unchecked(body: bytes | memoryview, what: str) -> memoryview:
    """`body` less its crc32c, which must match."""
    m = memoryview(body)
    if len(m) < 4 or int(google_crc32c.value(m[:-4])) != int.from_bytes(m[-4:], "little"):
        raise ChunkError(f"{what}: checksum mismatch (the chunk is damaged)")
    return m[:-4]


def _plain_codecs(codecs: tuple) -> bool:
    return (len(codecs) == 3 and isinstance(codecs[0], BytesCodec) and isinstance(codecs[1], ZstdCodec)
            and isinstance(codecs[2], Crc32cCodec))


def _layout(meta: ArrayV3Metadata) -> tuple[tuple[int, ...], tuple[int, ...] | None] | None:
    """`(outer, inner)` chunk shapes of an array `write_array` could have written (`inner`
    `None`: unsharded), else `None`."""
    grid = getattr(meta.chunk_grid, "chunk_shape", None)
    enc = meta.chunk_key_encoding
    if grid is None or getattr(enc, "separator", None) != "/" or type(enc).__name__ != "DefaultChunkKeyEncoding":
        return None
    c = meta.codecs
    if len(c) == 1 and isinstance(c[0], ShardingCodec):
        sh = c[0]
        if (_plain_codecs(tuple(sh.codecs)) and sh.index_location == ShardingCodecIndexLocation.end
                and len(sh.index_codecs) == 2 and isinstance(sh.index_codecs[0], BytesCodec) and isinstance(sh.index_codecs[1], Crc32cCodec)):
            return tuple(grid), tuple(sh.chunk_shape)
        return None
    return (tuple(grid), None) if _plain_codecs(tuple(c)) else None


def read_array(path: Path) -> np.ndarray:
    """The whole Zarr v3 array at `path`. Damaged chunks raise `ChunkError`."""
    return read_arrays([path])[0]


def read_arrays(paths: list[Path]) -> list[np.ndarray]:
    """The whole Zarr v3 arrays at `paths` (a view's), every chunk's checksum checked, then
    all their chunks decoded together on the core's threads without the GIL
    (`_core.zstd_decode_into`): a whole chunk that is one run of its array straight into its
    place, any other (an edge chunk, a tile of a 2-D array) into a buffer copied in after."""
    plans = [_plan(Path(p)) for p in paths]
    frames: list[memoryview] = []
    places: list[tuple[int, int, int]] = []
    dests: list[np.ndarray] = []
    what: list[tuple[Path, tuple[int, ...], int]] = []  # per frame, for the error
    copies: list[tuple[np.ndarray, tuple[slice, ...], np.ndarray, np.dtype, tuple[int, ...]]] = []
    for out, path, dtype, stored, chunks in plans:
        flat = out.reshape(-1).view(np.uint8) if out.size else None
        whole = len(dests)
        if flat is not None:
            dests.append(flat)
        for corner, block, body in chunks:
            frames.append(_unchecked(body, f"{path} chunk at {corner}"))
            want = int(np.prod(block)) * stored.itemsize
            what.append((path, corner, want))
            sel = tuple(slice(c, min(c + b, n)) for c, b, n in zip(corner, block, out.shape))
            dest = out[sel]
            if flat is not None and dest.shape == tuple(block) and dest.flags.c_contiguous and dtype == stored:
                places.append((whole, dest.ctypes.data - out.ctypes.data, want))
            else:
                buf = np.empty(want, np.uint8)
                places.append((len(dests), 0, want))
                dests.append(buf)
                copies.append((out, sel, buf, stored, block))
    bad = _core.zstd_decode_into(frames, dests, places)
    if bad:
        path, corner, want = what[bad[0]]
        raise ChunkError(f"{path}: chunk at {corner} does not decode to {want} bytes")
    for out, sel, buf, stored, block in copies:
        out[sel] = buf.view(stored).reshape(block)[tuple(slice(0, x.stop - x.start) for x in sel)]
    return [p[0] for p in plans]


def _plan(path: Path) -> tuple[np.ndarray, Path, np.dtype, np.dtype, list[tuple[tuple[int, ...], tuple[int, ...], Any]]]:
    """The array at `path` as zeros to fill, its dtype and stored dtype, and its stored chunks
    as `(corner, block shape, bytes)` (an array in a layout this module does not write is read
    by zarr-python, with no chunks left)."""
    meta = ArrayV3Metadata.from_dict(json.loads((path / "zarr.json").read_bytes()))
    layout = _layout(meta)
    dtype = np.dtype(meta.dtype.to_native_dtype())
    if layout is None or meta.fill_value != 0 or not dtype.isnative and dtype.itemsize > 1 and dtype.byteorder != "<":
        import zarr

        return np.asarray(zarr.open_array(path, mode="r")[...]), path, dtype, dtype, []
    shape = tuple(int(x) for x in meta.shape)
    outer, inner = layout
    stored = dtype.newbyteorder("<") if dtype.itemsize > 1 else dtype
    out = np.zeros(shape, dtype)
    chunks: list[tuple[tuple[int, ...], tuple[int, ...], Any]] = []  # (corner, block shape, bytes)

    def inner_chunks(corner0: tuple[int, ...], body: bytes, f: Path) -> None:
        assert inner is not None
        per = [o // c for o, c in zip(outer, inner)]
        count = int(np.prod(per))
        if len(body) < 16 * count + 4:
            raise ChunkError(f"{f}: a shard of {len(body)} bytes cannot hold its index of {count} chunks")
        index = np.frombuffer(_unchecked(memoryview(body)[-(16 * count + 4):], f"{f} (index)"), "<u8").reshape(count, 2)
        for i, at in enumerate(itertools.product(*(range(p) for p in per))):
            off, n = index[i]
            if off == _EMPTY and n == _EMPTY:
                continue
            if off + n > len(body) - 16 * count - 4:
                raise ChunkError(f"{f}: chunk {i} lies outside the shard")
            corner = tuple(c0 + a * c for c0, a, c in zip(corner0, at, inner))
            if all(x < s for x, s in zip(corner, shape)):
                chunks.append((corner, inner, memoryview(body)[int(off):int(off + n)]))

    grid = [-(-s // o) for s, o in zip(shape, outer)]
    for key in itertools.product(*(range(g) for g in grid)):
        f = path.joinpath("c", *map(str, key))
        try:
            body = f.read_bytes()
        except FileNotFoundError:
            continue  # all fill value
        corner = tuple(k * o for k, o in zip(key, outer))
        if inner is None:
            chunks.append((corner, outer, body))
        else:
            inner_chunks(corner, body, f)

    return out, path, dtype, stored, chunks
