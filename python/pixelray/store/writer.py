"""Writing a store: root metadata first, then each view atomically, then the final summary.

Each view is written as a complete Zarr group under `.partial/` and renamed into `views/`
in one step, so a view directory is either absent or complete. A build that stops (crash,
Ctrl-C, power) leaves only finished views behind; running it again with the same
parameters skips them.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import zarr

from .. import _atomic, _core, _lock
from ..errors import PixelrayError
from .manifest import file_manifest
from .shards import AppendArray, write_array
from .format import (FORMAT_NAME, FORMAT_VERSION, KNOT_CHUNK, READ_VERSIONS, ONDEMAND_BASE, T_ESCAPE, ZSTD_LEVEL, Quantiser, knot_step_for, split_depths,
                     view_key, view_path)


def _group_json(attrs: dict) -> dict:
    return {"zarr_format": 3, "node_type": "group", "attributes": attrs}


class StoreWriter:
    def __init__(self, path: str | os.PathLike, *, meta: dict, overwrite: bool = False):
        self.path = Path(path)
        self.meta = meta
        self.quant = Quantiser.from_attrs(meta["quantisation"])
        self.closed = False
        self._lock = None
        self.version = FORMAT_VERSION
        root_json = self.path / "zarr.json"
        aside, old_lock = None, None
        if self.path.exists() and overwrite:
            if not root_json.exists() and _entries(self.path):
                raise PixelrayError(f"{self.path}: exists and is not a pixelray store; refusing to delete it.")
            # The old store's lock first (a build writing it keeps it), then it is moved aside
            # in one rename and deleted last, once this build holds the new store's lock.
            old_lock = take_lock(self.path, f"{self.path}: another build is writing this store right now; --overwrite does not delete it.")
            aside = self.path.with_name(f".{self.path.name}.overwritten-{uuid.uuid4().hex[:8]}")
            if _lock.fcntl is None:
                # Windows renames no folder holding an open file: the lock ends just before the rename.
                old_lock.close()
                old_lock = None
            os.rename(self.path, aside)
        try:
            if self.path.exists() and not root_json.exists() and _entries(self.path):
                raise PixelrayError(f"{self.path}: exists, is not empty and is not a pixelray store; choose another --out.")
            self.path.mkdir(parents=True, exist_ok=True)
            # One build at a time per store: the lock is taken before anything is read or
            # written, and held until close().
            self._lock = take_lock(self.path, f"{self.path}: another build is writing this store right now.")
            try:
                self._open_or_create(root_json)
            except BaseException:
                self.close()
                raise
        finally:
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)
            if old_lock is not None:
                old_lock.close()
        shutil.rmtree(self.path / ".partial", ignore_errors=True)

    def _open_or_create(self, root_json: Path) -> None:
        """Check the store being resumed against this build, or write a new store's root."""
        if root_json.exists():
            try:
                attrs = zarr.open_group(str(self.path), mode="r").attrs.asdict()
            except Exception as e:  # noqa: BLE001 - any unreadable store is the same user error
                raise PixelrayError(f"{self.path}: exists but is not a readable Zarr store ({e}).") from e
            old = attrs.get("pixelray", {})
            if old.get("format") != FORMAT_NAME:
                raise PixelrayError(f"{self.path}: exists and is not a pixelray store; choose another --out or pass --overwrite.")
            if old.get("format_version") != FORMAT_VERSION:
                raise PixelrayError(f"{self.path}: was built in store format {old.get('format_version')} (this pixelray builds format "
                                    f"{FORMAT_VERSION}); pass --overwrite to rebuild it, or build into another folder.")
            for key in ("volume", "build", "quantisation"):
                # Adding the orthogonal LS-PRIs to a finished store is a resume, not a rebuild.
                was, now = old.get(key), self.meta[key]
                if key == "build" and isinstance(was, dict):
                    was, now = {k: v for k, v in was.items() if k != "ortho3"}, {k: v for k, v in now.items() if k != "ortho3"}
                if key == "volume" and isinstance(was, dict):
                    # The histogram is measured while building (by the bricks' first pass).
                    self._old_histogram = was.get("histogram")
                    was, now = {k: v for k, v in was.items() if k != "histogram"}, {k: v for k, v in now.items() if k != "histogram"}
                if was != now:
                    raise PixelrayError(f"{self.path}: was built with different {key} settings; pass --overwrite to rebuild it, or build into another folder.")
            if old.get("views") != self.meta["views"]:
                raise PixelrayError(f"{self.path}: was built with a different view table; pass --overwrite to rebuild it.")
            self.resumed = True
            if not (self.path / "views" / "zarr.json").exists():
                # A build killed between writing the root and the views group left no group.
                _atomic.write_json(self.path / "views" / "zarr.json", _group_json({}))
        else:
            self.resumed = False
            self._write_root(status="building", summary=None)
            _atomic.write_json(self.path / "views" / "zarr.json", _group_json({}))

    def record_source(self, path: str, open_kwargs: dict) -> None:
        """Write `.source.json`: the source volume's path and the options that opened it."""
        _atomic.write_json(self.path / SOURCE_FILE, {"path": path, "open": open_kwargs})

    def histogram(self) -> list | None:
        """The histogram of the store being resumed, if an earlier build measured it."""
        return getattr(self, "_old_histogram", None)

    def set_histogram(self, hist: list) -> None:
        """Record the volume's histogram (written into the root by `finalize`)."""
        self.meta["volume"]["histogram"] = list(hist)

    def close(self) -> None:
        """Stop accepting views (tasks still running discard theirs) and release the lock."""
        self.closed = True
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    @classmethod
    def reopen(cls, path: str | os.PathLike) -> "StoreWriter":
        """A writer for views of an existing store (used by remote Dask workers)."""
        attrs = zarr.open_group(str(path), mode="r").attrs.asdict()["pixelray"]
        w = cls.__new__(cls)
        w.path = Path(path)
        w.meta = {k: attrs[k] for k in ("volume", "build", "quantisation", "views")}
        w.quant = Quantiser.from_attrs(w.meta["quantisation"])
        # An on-demand view of an older store is written in that store's format.
        w.version = int(attrs.get("format_version", FORMAT_VERSION))
        if w.version not in READ_VERSIONS:
            raise PixelrayError(f"{path}: store format version {w.version} is not supported.")
        w.resumed = True
        w.closed = False
        w._lock = None
        return w

    def _write_root(self, *, status: str, summary: dict | None) -> None:
        attrs = {"pixelray": {"format": FORMAT_NAME, "format_version": self.version, "status": status, **self.meta}}
        if summary is not None:
            attrs["pixelray"]["summary"] = summary
        _atomic.write_json(self.path / "zarr.json", _group_json(attrs))

    def done_views(self) -> set[int]:
        d = self.path / "views"
        return {int(p.name) for p in d.iterdir() if p.is_dir() and p.name.isdigit() and (p / "zarr.json").exists()} if d.exists() else set()

    def encode(self, pri: dict, order: np.ndarray | None = None, *, epsilon: float | None = None, base_epsilon: float | None = None) -> dict:
        """A view's (or one tile's) arrays as `_core.cast_view` / `merge_tile` return them, in the
        store's codes: scalar codes for the MM-PRI and the knots, depth codes as differences along
        each pixel's knot list. `order`: the pixels (row-major indices) in the order of their
        knots, tile-major for a view; `None`, row-major (one tile). Codes of a view's tiles,
        concatenated tile by tile, are the codes of the view. `epsilon`, `base_epsilon`: the
        view's own (its knot scalar step and base layer; the quality target's per-view ε),
        default the build's."""
        q = self.quant
        if epsilon is not None:
            q = q.with_knot_step(knot_step_for(q.scalar_bits, epsilon))
        out = {"encoded": True, "mm": q.encode_mm(pri["mm"])}
        for prefix in ("ls", "rls"):
            counts = np.asarray(pri[f"{prefix}_counts"], np.uint32)
            knots = pri[f"{prefix}_knots"]
            if prefix == "rls" and self.version >= 2:
                # Format 2 holds no RLS-PRI (readers derive it from the LS-PRI).
                counts, knots = np.zeros_like(counts), knots[:0]
            in_order = counts.ravel() if order is None else counts.ravel()[order]
            out[f"{prefix}_counts"] = counts
            out[f"{prefix}_t"] = q.encode_t(knots[:, 0], in_order)
            out[f"{prefix}_s"] = q.encode_knot_s(knots[:, 1])
        if self.version >= 4:
            out.update(self._layers(out, pri["ls_knots"], order, base_epsilon))
        out["rls_run_start"] = np.asarray(pri["rls_run_start"] if self.version < 2 else pri["rls_run_start"][:0], np.uint8)
        for k in ("raw_knots", "rays_hit", "part_bytes"):
            out[k] = int(pri.get(k, 0))
        return out

    def _layers(self, codes: dict, knots: np.ndarray, order: np.ndarray | None, base_epsilon: float | None = None) -> dict:
        """Format 4: the LS-PRI's codes split into its base layer (`ls_*`: each pixel's spline
        re-simplified at `base_epsilon`, default the build's, a subset of its knots) and the
        refinement layer (`ls_refine_*`: the other knots), each coded as an LS-PRI
        (docs/store-format.md)."""
        b = self.meta["build"]
        eps = float(b["base_epsilon"] if base_epsilon is None else base_epsilon)
        counts = codes["ls_counts"]
        in_order = counts.ravel() if order is None else counts.ravel()[order]
        base, refine = _core.split_layers(np.ascontiguousarray(knots, np.float32), np.ascontiguousarray(in_order, np.uint32),
                                          np.ascontiguousarray(codes["ls_t"], np.uint32), codes["ls_s"], epsilon=eps,
                                          pin_swing=2 * eps if b.get("peaks") else None)
        out = {}
        for prefix, (c, t, s) in (("ls", base), ("ls_refine", refine)):
            row_major = c if order is None else np.empty_like(c)
            if order is not None:
                row_major[order] = c
            out[f"{prefix}_counts"] = row_major.reshape(counts.shape)
            out[f"{prefix}_t"] = t.astype(self.quant.t_dtype, copy=False)
            out[f"{prefix}_s"] = s
        return out

    def write_view(self, view_id: int, pri: dict) -> dict:
        """Encode (unless `pri` is `encode`d already) and write one view's arrays; returns its
        stored sizes."""
        final = self.path / view_path(view_id)
        if final.exists() or self.closed:
            return {}
        n = int(pri["mm"].shape[0])
        tile = int(self.meta["build"]["tile_px"])
        if not pri.get("encoded"):
            # The knots of a whole view come in tile-major order.
            pri = self.encode(pri, np.asarray(_core.tile_order(n, tile)))
        # On-demand views are staged in their own group: a build starting meanwhile clears `.partial/`.
        staging = self.path / ("ondemand/.partial" if view_id >= ONDEMAND_BASE else ".partial")
        tmp = staging / f"{final.name}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir(parents=True)
        try:
            counts, rls_counts = pri["ls_counts"], pri["rls_counts"]
            layered = self.version >= 4
            refine_counts = pri["ls_refine_counts"] if layered else None
            # `ls_knots`: the spline's knots (in format 4 both layers', `ls_base_knots` the base's).
            attrs = {"view_id": view_id, "raw_knots": int(pri["raw_knots"]), "rays_hit": int(pri["rays_hit"]),
                     "ls_knots": int(counts.sum()) + (int(refine_counts.sum()) if layered else 0),
                     **({"ls_base_knots": int(counts.sum())} if layered else {}),
                     **({"rls_knots": int(rls_counts.sum())} if self.version < 2 else {})}
            nshard = -(-n // tile) * tile
            arrays: list[tuple[str, np.ndarray, tuple[int, ...], tuple[int, ...] | None, list[str]]] = [
                ("mm", pri["mm"], (tile, tile, 2), (nshard, nshard, 2), ["y", "x", "min_max"])]
            layers = (("ls", counts), ("rls", rls_counts))[: 2 if self.version < 2 else 1] + ((("ls_refine", refine_counts),) if layered else ())
            for prefix, cnt in layers:
                arrays.append((f"{prefix}_counts", cnt.astype("<u2") if cnt.max(initial=0) < 65536 else cnt, (tile, tile), (nshard, nshard), ["y", "x"]))
                offsets = _tile_offsets(cnt, n, tile)
                t = pri[f"{prefix}_t"]
                if self.version >= 5:
                    # Depth codes a byte each, those that do not fit whole beside; each tile's
                    # first whole code is its offsets' second column (docs/store-format.md).
                    t, wide = split_depths(t, self.quant.t_dtype)
                    escaped = np.concatenate(([0], np.cumsum(t == T_ESCAPE, dtype=np.uint64)))
                    offsets = np.stack([offsets, escaped[offsets.astype(np.int64)]], axis=1).astype(np.uint64)
                    arrays.append((f"{prefix}_t_wide", wide, (KNOT_CHUNK,), (_knot_shard(wide.size),), ["code"]))
                arrays.append((f"{prefix}_tile_offsets", offsets, offsets.shape, None, ["tile", "start"][: offsets.ndim]))
                arrays.append((f"{prefix}_t", t, (KNOT_CHUNK,), (_knot_shard(t.size),), ["knot"]))
                arrays.append((f"{prefix}_s", pri[f"{prefix}_s"], (KNOT_CHUNK,), (_knot_shard(pri[f"{prefix}_s"].size),), ["knot"]))
            if self.version < 2:
                arrays.append(("rls_run_start", pri["rls_run_start"], (KNOT_CHUNK,), (_knot_shard(pri["rls_run_start"].size),), ["knot"]))
            # Inside the staging group, which is renamed into place whole: plain writes suffice.
            for name, data, chunks, shards, dims in arrays:
                write_array(tmp / name, data, chunks=chunks, shards=shards, zstd_level=ZSTD_LEVEL, dimension_names=dims)
            # The group's metadata last, with the list of every file written (store/manifest.py).
            attrs["files"] = file_manifest(tmp)
            (tmp / "zarr.json").write_text(json.dumps(_group_json(attrs), indent=2))
            sizes = _dir_sizes(tmp)
            missing = set(VIEW_ARRAYS[self.version]) - set(sizes)
            if missing or self.closed:
                shutil.rmtree(tmp, ignore_errors=True)
                if missing:
                    raise RuntimeError(f"view {view_id} lost arrays {sorted(missing)} while being written")
                return {}
            try:
                os.rename(tmp, final)
            except OSError:
                if not (final / "zarr.json").exists():
                    raise
                shutil.rmtree(tmp, ignore_errors=True)
            return sizes
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def ondemand_views(self) -> list[dict]:
        """The on-demand views listed in `ondemand/zarr.json` (docs/store-format.md)."""
        return read_ondemand(self.path)

    def add_ondemand(self, direction, up, window=None) -> tuple[int, "_OndemandSlot"]:
        """Reserve the next on-demand view id for `direction`/`up` (and `window`, a closer sample
        of a region: `(full_px, x0, y0)`): `(id, slot)`; write the view with `write_view(id, ...)`,
        then `slot.commit()` lists it (or `slot.release()`)."""
        return _OndemandSlot.reserve(self.path, direction, up, window)

    def has_ortho3(self) -> bool:
        return (self.path / "ortho3" / "zarr.json").exists()

    def ortho3_writer(self, *, simplifier: str, epsilon: float) -> "Ortho3Writer":
        """A writer of the three orthogonal LS-PRIs (group `ortho3/`), fed slab by slab."""
        return Ortho3Writer(self, simplifier=simplifier, epsilon=epsilon)

    def finalize(self, summary: dict) -> None:
        shutil.rmtree(self.path / ".partial", ignore_errors=True)
        # Views `pixelray verify --repair` (or a resumed build) set aside are built again now.
        shutil.rmtree(self.path / ".damaged", ignore_errors=True)
        self._write_root(status="complete", summary=summary)
        self.close()
        (self.path / ".build.lock").unlink(missing_ok=True)


def ortho3_t_dtype(dims: list, axis: int) -> str:
    """The dtype of the voxel-index codes (and the counts) of rays along `axis`: a ray has at
    most one knot per voxel along it."""
    return "<u2" if dims[axis] < 65536 else "<u4"


def ortho3_codes(meta: dict, scalar_bits: int, axis: int, counts: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`StoreWriter.ortho3_codes` for a store of root attributes `meta` (a worker's task)."""
    spacing, dims = meta["volume"]["spacing"], meta["volume"]["dims"]
    h = float(spacing[axis])
    idx = np.rint(knots[:, 0].astype(np.float64) / h)
    if idx.size and np.abs(idx * h - knots[:, 0]).max() > 1e-3 * h:
        raise RuntimeError(f"ortho3 axis {'xyz'[axis]}: a knot is not on a voxel")
    q = Quantiser(scalar_bits, h, ortho3_t_dtype(dims, axis))
    return q.encode_t(knots[:, 0], np.asarray(counts, np.uint32).ravel()), q.encode_s(knots[:, 1])


class Ortho3Writer:
    """The group `ortho3/` written as its rays arrive, slab by slab: for each axis `x`, `y`, `z`
    (attributes `axis`, `t_unit`, `t_coding`, `knots`) the arrays `counts` (rows, cols), `t`
    and `s` (knots, in shards of `ORTHO3_SHARD_KNOTS`), appended in row order (`append`), never
    whole in memory; staged in `.partial/` and renamed into place by `commit`."""

    def __init__(self, store: StoreWriter, *, simplifier: str, epsilon: float):
        self.store = store
        self.final = store.path / "ortho3"
        self.tmp = store.path / ".partial" / f"ortho3-{uuid.uuid4().hex[:8]}"
        self.tmp.mkdir(parents=True)
        self.attrs = {"simplifier": simplifier, "epsilon": float(epsilon), "axes": ["x", "y", "z"]}
        dims = store.meta["volume"]["dims"]
        s_dtype = "u1" if store.quant.scalar_bits == 8 else "<u2"
        self.arrays = []
        self.knots = [0, 0, 0]
        for a in range(3):
            ua, va = _PLANE_AXES[a]
            cols = int(dims[ua])
            t_dtype = ortho3_t_dtype(dims, a)
            rchunk = max(1, min(int(dims[va]), (1 << 16) // max(1, cols)))
            g = self.tmp / "xyz"[a]
            knot = dict(chunks=(KNOT_CHUNK,), shards=(ORTHO3_SHARD_KNOTS,), zstd_level=ZSTD_LEVEL, dimension_names=["knot"], row_shape=())
            self.arrays.append({
                "counts": AppendArray(g / "counts", t_dtype, row_shape=(cols,), chunks=(rchunk, cols), shards=None,
                                      zstd_level=ZSTD_LEVEL, dimension_names=["row", "col"]),
                "t": AppendArray(g / "t", t_dtype, **knot),  # type: ignore[arg-type]
                "s": AppendArray(g / "s", s_dtype, **knot),  # type: ignore[arg-type]
            })

    def append(self, axis: int, counts: np.ndarray, t_codes: np.ndarray, s_codes: np.ndarray) -> None:
        """The next rows of rays along `axis`: their counts `(rows, cols)` and knot codes."""
        arr = self.arrays[axis]
        arr["counts"].append(counts)
        arr["t"].append(t_codes)
        arr["s"].append(s_codes)
        self.knots[axis] += int(t_codes.size)

    def commit(self) -> dict:
        """Close the arrays and put the group in place: bytes on disk per axis."""
        dims, spacing = self.store.meta["volume"]["dims"], self.store.meta["volume"]["spacing"]
        for a, arr in enumerate(self.arrays):
            ua, va = _PLANE_AXES[a]
            if arr["counts"].rows != dims[va]:
                raise RuntimeError(f"ortho3 axis {'xyz'[a]}: {arr['counts'].rows} rows written of {dims[va]}")
            for x in arr.values():
                x.close()
            attrs = {"axis": a, "t_unit": float(spacing[a]), "t_coding": "voxel_index_delta_per_pixel", "knots": self.knots[a]}
            (self.tmp / "xyz"[a] / "zarr.json").write_text(json.dumps(_group_json(attrs), indent=2))
        (self.tmp / "zarr.json").write_text(json.dumps(_group_json({**self.attrs, "files": file_manifest(self.tmp)}), indent=2))
        sizes = {n: sum(f.stat().st_size for f in (self.tmp / n).rglob("*") if f.is_file()) for n in "xyz"}
        os.rename(self.tmp, self.final)
        return sizes

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


#: The two axes spanning the image of the LS-PRI along each axis: `(columns, rows)`
#: (`ortho3::plane_axes`).
_PLANE_AXES = ((1, 2), (0, 2), (0, 1))
#: Knots per shard of the orthogonal LS-PRIs' knot arrays (64 chunks).
ORTHO3_SHARD_KNOTS = 64 * KNOT_CHUNK


#: The source volume's path and open options (hidden: never served).
SOURCE_FILE = ".source.json"


def read_source(path: str | os.PathLike) -> dict | None:
    """`{path, open}` of the volume a store was built from, if it records one."""

    try:
        rec = json.loads((Path(path) / SOURCE_FILE).read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("path"), str) else None


def read_ondemand(path: str | os.PathLike) -> list[dict]:
    """The listing of a store's on-demand views (`[]` when it has none)."""

    try:
        attrs = json.loads((Path(path) / "ondemand" / "zarr.json").read_text())["attributes"]
    except (OSError, ValueError, KeyError):
        return []
    views = attrs.get("views", [])
    return views if isinstance(views, list) else []


class _OndemandSlot:
    """One on-demand view being computed. Its id is claimed under `ondemand/.lock` (one more
    than any id listed, written or claimed; the claim is a hidden file, so two servers on one
    store never share an id), and the listing gains it in one atomic write."""

    def __init__(self, path: Path, entry: dict):
        self.path = path
        self.entry = entry

    @staticmethod
    def _locked(path: Path):
        d = path / "ondemand"
        if not (d / "zarr.json").exists():
            d.mkdir(exist_ok=True)
            _atomic.write_json(d / "zarr.json", _group_json({"views": []}))
        return _lock.lock(d / ".lock", wait=True)

    def _claim(self) -> Path:
        return self.path / "ondemand" / f".claim-{view_key(self.entry['id'] - ONDEMAND_BASE)}"

    @classmethod
    def reserve(cls, path: Path, direction, up, window=None) -> tuple[int, "_OndemandSlot"]:
        path = Path(path)
        with cls._locked(path):
            ids = [int(v["id"]) for v in read_ondemand(path)]
            for p in (path / "ondemand").iterdir():
                name = p.name.removeprefix(".claim-")
                if name.isdigit():
                    ids.append(ONDEMAND_BASE + int(name))
            vid = max([ONDEMAND_BASE - 1, *ids]) + 1
            entry = {"id": vid, "level": -1, "direction": [round(float(c), 12) for c in direction], "up": [round(float(c), 12) for c in up]}
            if window is not None:
                entry["window"] = [int(c) for c in window]
            slot = cls(path, entry)
            slot._claim().touch()
        return vid, slot

    def commit(self) -> dict:
        with self._locked(self.path):
            views = [v for v in read_ondemand(self.path) if int(v["id"]) != self.entry["id"]] + [self.entry]
            _atomic.write_json(self.path / "ondemand" / "zarr.json", _group_json({"views": sorted(views, key=lambda v: int(v["id"]))}))
            self._claim().unlink(missing_ok=True)
        return self.entry

    def release(self) -> None:
        self._claim().unlink(missing_ok=True)


#: A view's arrays by store format version.
VIEW_ARRAYS = {1: ("mm", "ls_counts", "ls_tile_offsets", "ls_t", "ls_s", "rls_counts", "rls_tile_offsets", "rls_t", "rls_s", "rls_run_start"),
               2: ("mm", "ls_counts", "ls_tile_offsets", "ls_t", "ls_s")}
#: Format 3 changes the view table (`antipode_of`), not a view group; format 4 adds the LS-PRI's
#: refinement layer (its `ls_*` arrays are the base layer).
VIEW_ARRAYS[3] = VIEW_ARRAYS[2]
VIEW_ARRAYS[4] = VIEW_ARRAYS[2] + ("ls_refine_counts", "ls_refine_tile_offsets", "ls_refine_t", "ls_refine_s")
#: Format 5 stores each layer's depth codes a byte each, with the codes that do not fit beside.
VIEW_ARRAYS[5] = VIEW_ARRAYS[4] + ("ls_t_wide", "ls_refine_t_wide")


def _entries(path: Path) -> bool:
    """Whether the folder holds anything besides a build lock."""
    return any(p.name != ".build.lock" for p in path.iterdir())


def take_lock(path: Path, busy: str):
    """The open, exclusively locked `path/.build.lock`; `PixelrayError(busy)` if another holds it."""
    f = _lock.lock(path / ".build.lock", wait=False)
    if f is None:
        raise PixelrayError(busy)
    return f


def _knot_shard(k: int) -> int:
    """The shard of a knot array of `k` knots: whole chunks, at least one."""
    return max(1, -(-int(k) // KNOT_CHUNK)) * KNOT_CHUNK


def _tile_offsets(counts: np.ndarray, n: int, tile: int) -> np.ndarray:
    """First knot of each tile (row-major tiles) in the tile-major knot arrays, plus the total."""
    nt = -(-n // tile)
    per_tile = np.array([counts[ty * tile:(ty + 1) * tile, tx * tile:(tx + 1) * tile].sum() for ty in range(nt) for tx in range(nt)], dtype=np.uint64)
    return np.concatenate(([0], np.cumsum(per_tile))).astype(np.uint64)


def _dir_sizes(path: Path) -> dict:
    """Bytes on disk per array of a view group."""
    out: dict[str, int] = {}
    for p in path.iterdir():
        if p.is_dir():
            out[p.name] = sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    return out
