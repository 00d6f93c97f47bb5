"""Writing one Zarr v3 array in one call, without zarr-python's asynchronous codec pipeline.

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
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import google_crc32c
import numcodecs
import numpy as np
from zarr.codecs import BytesCodec, Crc32cCodec, ShardingCodec, ZstdCodec
from zarr.core.buffer import default_buffer_prototype
from zarr.core.dtype import parse_dtype
from zarr.core.metadata.v3 import ArrayV3Metadata

#: An empty inner chunk's offset and length in a shard index.
_EMPTY = np.uint64(2**64 - 1)


def _checked(data: bytes) -> bytes:
    """`data` followed by its crc32c (the `crc32c` codec: four bytes, little endian)."""
    return data + int(google_crc32c.value(data)).to_bytes(4, "little")


def _blocks(a: np.ndarray, chunks: tuple[int, ...]):
    """The chunks of `a` (whose shape is a multiple of `chunks`) in C order, as C-contiguous arrays."""
    grid = [range(0, s, c) for s, c in zip(a.shape, chunks)]
    for corner in itertools.product(*grid):
        yield np.ascontiguousarray(a[tuple(slice(o, o + c) for o, c in zip(corner, chunks))])


def _padded(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """`a` padded with zeros (the fill value) up to `shape`, as edge chunks are stored."""
    if a.shape == shape:
        return a
    out = np.zeros(shape, a.dtype)
    out[tuple(slice(0, s) for s in a.shape)] = a
    return out


def write_array(path: Path, data: np.ndarray, *, chunks: tuple[int, ...], shards: tuple[int, ...] | None,
                zstd_level: int, dimension_names: list[str]) -> None:
    """Write `data` as the Zarr v3 array at `path` (a new directory), fill value 0, with chunks
    `bytes → zstd(level) → crc32c`, sharded by `shards` (`None`: unsharded). Chunks equal to the
    fill value are not stored, as zarr-python does by default."""
    data = np.asarray(data)
    dtype = data.dtype.newbyteorder("<") if data.dtype.itemsize > 1 else data.dtype
    data = data.astype(dtype, copy=False)
    byte_codec = BytesCodec(endian="little" if dtype.itemsize > 1 else None)
    inner: list[Any] = [byte_codec, ZstdCodec(level=zstd_level), Crc32cCodec()]
    outer = tuple(shards) if shards is not None else tuple(chunks)
    if any(o % c for o, c in zip(outer, chunks)):
        raise ValueError(f"shard {outer} is not a multiple of the chunk {chunks}")
    codecs: list[Any] = [ShardingCodec(chunk_shape=tuple(chunks), codecs=inner)] if shards is not None else inner
    meta = ArrayV3Metadata(
        shape=data.shape, data_type=parse_dtype(dtype, zarr_format=3),
        chunk_grid={"name": "regular", "configuration": {"chunk_shape": list(outer)}},
        chunk_key_encoding={"name": "default", "configuration": {"separator": "/"}},
        fill_value=0, codecs=codecs, attributes={}, dimension_names=dimension_names)
    path.mkdir(parents=True)
    (path / "zarr.json").write_bytes(meta.to_buffer_dict(default_buffer_prototype())["zarr.json"].to_bytes())
    zstd = numcodecs.Zstd(level=zstd_level)
    grid = [-(-s // o) for s, o in zip(data.shape, outer)]
    for key in itertools.product(*(range(g) for g in grid)):
        part = data[tuple(slice(k * o, (k + 1) * o) for k, o in zip(key, outer))]
        part = _padded(part, outer)
        if shards is None:
            body = _checked(zstd.encode(part)) if part.any() else None
        else:
            body = _shard(part, tuple(chunks), zstd)
        if body is not None:
            f = path.joinpath("c", *map(str, key))
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(body)


def _shard(part: np.ndarray, chunks: tuple[int, ...], zstd: numcodecs.Zstd) -> bytes | None:
    """One shard's bytes (index at the end), or `None` when every inner chunk is empty."""
    pieces: list[bytes] = []
    index = np.full((sum(1 for _ in _corners(part.shape, chunks)), 2), _EMPTY, np.uint64)
    at = 0
    for i, block in enumerate(_blocks(part, chunks)):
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


def _corners(shape: tuple[int, ...], chunks: tuple[int, ...]):
    return itertools.product(*(range(0, s, c) for s, c in zip(shape, chunks)))
