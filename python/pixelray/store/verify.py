"""`pixelray verify STORE [--repair]`: every check a store can be put to, per view.

- the root: a pixelray store of a version this pixelray reads, its view table the one its
  build parameters give (the geodesic directions, ups and antipode pairs);
- per stored view: its folder present (in a complete store), its group's `view_id` its own,
  every file of its manifest present with its size and crc32c and no file added
  (store/manifest.py), every array decoding (chunk checksums, sizes), of the shape and dtype
  the store's image size and quantisation give, its knot arrays as long as its counts and
  tile offsets say and as its attributes record;
- the orthogonal LS-PRIs, when built: their manifest and their arrays;
- no folder in `views/` the view table does not name.

`repair` moves each damaged view's folder into `.damaged/` (hidden: never served) and marks
the store as building, so running its build again recomputes exactly those views.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _atomic
from ..errors import PixelrayError
from .format import T_ESCAPE, view_key
from .manifest import problems, read_group
from .reader import open_store
from .shards import read_arrays
from .writer import VIEW_ARRAYS, take_lock

#: Where `repair` moves damaged view folders (inside the store, hidden from the server).
DAMAGED_DIR = ".damaged"


@dataclass
class Report:
    path: Path
    checked: int = 0
    missing: list[int] = field(default_factory=list)
    #: per view id (or "store", "ortho3", a stray folder's name): what is wrong
    damage: dict = field(default_factory=dict)
    #: views an older build wrote without a manifest (their files could only be decoded)
    unlisted: int = 0
    complete: bool = True

    @property
    def ok(self) -> bool:
        return not self.damage and not (self.complete and self.missing)

    def add(self, key, msg: str) -> None:
        self.damage.setdefault(key, []).append(msg)

    def lines(self) -> list[str]:
        out = []
        for key, msgs in sorted(self.damage.items(), key=lambda kv: (not isinstance(kv[0], str), str(kv[0]).zfill(9))):
            name = f"view {key}" if isinstance(key, int) else key
            out += [f"{name}: {m}" for m in msgs]
        if self.missing:
            ids = ", ".join(map(str, self.missing[:12])) + (" ..." if len(self.missing) > 12 else "")
            out.append(f"{len(self.missing)} views {'are missing' if self.complete else 'are not built yet'}: {ids}")
        return out


def _expect(name: str, shape: tuple, dtype: np.dtype, want_shape: tuple, want_dtypes: tuple) -> str | None:
    if tuple(shape) != tuple(want_shape):
        return f"array {name} has shape {tuple(shape)}, not {tuple(want_shape)}"
    if np.dtype(dtype) not in [np.dtype(d) for d in want_dtypes]:
        return f"array {name} has dtype {np.dtype(dtype).name}, not {' or '.join(np.dtype(d).name for d in want_dtypes)}"
    return None


def _check_view(store, vid: int, rep: Report) -> None:
    g = store.path / "views" / view_key(vid)
    try:
        attrs = read_group(g)
    except PixelrayError as e:
        rep.add(vid, str(e))
        return
    if attrs.get("view_id") != vid:
        rep.add(vid, f"its folder holds the data of view {attrs.get('view_id')!r}")
        return
    manifest = attrs.get("files")
    if manifest is None:
        rep.unlisted += 1
    else:
        for msg in problems(g, manifest, None, checksums=True):
            rep.add(vid, msg)
    names = VIEW_ARRAYS[store.version]
    missing = [n for n in names if not (g / n / "zarr.json").is_file()]
    if missing:
        rep.add(vid, f"arrays {', '.join(missing)} are missing")
        return
    try:
        a = dict(zip(names, read_arrays([g / n for n in names])))
    except (PixelrayError, OSError, ValueError, KeyError, TypeError) as e:
        rep.add(vid, f"does not decode: {e}")
        return
    n, tile, q = store.image_px, store.tile_px, store.quant
    tiles = (-(-n // tile)) ** 2
    checks = [_expect("mm", a["mm"].shape, a["mm"].dtype, (n, n, 2), (q.s_dtype,))]
    knots = 0
    bytes_t = store.version >= 5
    for prefix in [p for p in ("ls", "rls", "ls_refine") if f"{p}_counts" in a]:
        c, off, t, s = (a[f"{prefix}_{x}"] for x in ("counts", "tile_offsets", "t", "s"))
        checks.append(_expect(f"{prefix}_counts", c.shape, c.dtype, (n, n), ("<u2", "<u4")))
        # Format 5: each tile's first knot and first code of `_t_wide`.
        want_off = (tiles + 1, 2) if bytes_t else (tiles + 1,)
        checks.append(_expect(f"{prefix}_tile_offsets", off.shape, off.dtype, want_off, ("<u8",)))
        total = int(c.sum(dtype=np.uint64))
        for arr, x, dts in ((t, "t", ("|u1",) if bytes_t else (q.t_dtype,)), (s, "s", (q.s_dtype,))):
            checks.append(_expect(f"{prefix}_{x}", arr.shape, arr.dtype, (total,), dts))
        escaped = np.concatenate(([0], np.cumsum(t == T_ESCAPE, dtype=np.uint64))) if bytes_t and t.shape == (total,) else None
        if escaped is not None:
            w = a[f"{prefix}_t_wide"]
            checks.append(_expect(f"{prefix}_t_wide", w.shape, w.dtype, (int(escaped[-1]),), (q.t_dtype,)))
        if off.shape == want_off:
            starts = off[:, 0] if bytes_t else off
            if int(starts[0]) != 0 or int(starts[-1]) != total or np.any(np.diff(starts.astype(np.int64)) < 0):
                checks.append(f"{prefix}_tile_offsets do not run from 0 to the {total} knots of {prefix}_counts")
            elif escaped is not None and not np.array_equal(escaped[starts.astype(np.int64)], off[:, 1]):
                checks.append(f"{prefix}_tile_offsets do not give each tile's first code of {prefix}_t_wide")
        if prefix != "rls":
            knots += total
        if prefix == "ls" and store.version >= 4 and attrs.get("ls_base_knots") != total:
            checks.append(f"holds {total} base knots, its attributes say {attrs.get('ls_base_knots')}")
    if attrs.get("ls_knots") != knots:
        checks.append(f"holds {knots} knots, its attributes say {attrs.get('ls_knots')}")
    for msg in checks:
        if msg:
            rep.add(vid, msg)


def verify_store(path: str | os.PathLike, progress=None) -> Report:
    """Check the store at `path` (see the module's docstring); `progress(done, total)` is
    called after each view."""
    from ..precompute.build import view_table

    p = Path(path)
    rep = Report(p)
    try:
        store = open_store(p)
    except PixelrayError as e:
        rep.add("store", str(e))
        return rep
    rep.complete = store.complete
    b, v = store.build_params, store.volume
    try:
        views, _ = view_table(v["dims"], v["spacing"], b["base"], int(b["level"]), int(b["image_px"]), bool(b.get("antipodes", store.version >= 3)))
        if json.loads(json.dumps(views)) != store.meta["views"]:
            rep.add("store", "its view table is not the one its build parameters give (directions, ups or antipode pairs differ)")
    except (ValueError, KeyError, TypeError) as e:
        rep.add("store", f"its build parameters do not give a view table ({e})")
    stored = [int(x["id"]) for x in store.meta["views"] if x.get("antipode_of") is None]
    for k, vid in enumerate(stored):
        if (p / "views" / view_key(vid)).is_dir():
            rep.checked += 1
            _check_view(store, vid, rep)
        else:
            rep.missing.append(vid)
        if progress is not None:
            progress(k + 1, len(stored))
    names = {view_key(vid) for vid in stored}
    for d in sorted((p / "views").iterdir()):
        if d.is_dir() and not d.name.startswith(".") and d.name not in names:
            rep.add(f"views/{d.name}", "a folder the view table does not name")
    if store.has_ortho3:
        o3 = p / "ortho3"
        try:
            manifest = read_group(o3).get("files")
            for msg in problems(o3, manifest, None, checksums=True) if manifest is not None else []:
                rep.add("ortho3", msg)
            store.ortho3_arrays()
        except PixelrayError as e:
            if not rep.damage.get("ortho3"):
                rep.add("ortho3", str(e))
    return rep


@contextlib.contextmanager
def build_lock(path: Path):
    """The store's build lock (`.build.lock`), held for the block; refused while a build holds it."""
    f = take_lock(path, f"{path}: a build is writing this store right now; repair it once the build ends.")
    try:
        yield
    finally:
        f.close()


def _mark_building(path: Path) -> None:
    root = path / "zarr.json"
    doc = json.loads(root.read_bytes())
    doc["attributes"]["pixelray"]["status"] = "building"
    _atomic.write_json(root, doc)


def _move_aside(path: Path, src: Path) -> None:
    aside = path / DAMAGED_DIR
    aside.mkdir(exist_ok=True)
    os.rename(src, aside / f"{src.name}-{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:6]}")


def set_aside(path: Path, view_ids) -> list[int]:
    """Move the folders of `view_ids` into `.damaged/` and mark the store as building (the
    caller holds the build lock). Returns the ids moved."""
    moved = []
    for vid in sorted(view_ids):
        d = path / "views" / view_key(vid)
        if d.is_dir():
            _move_aside(path, d)
            moved.append(vid)
    if moved:
        _mark_building(path)
    return moved


def damaged_views(path: Path, view_ids) -> list[int]:
    """Of the built views `view_ids`, those whose folder fails its `view_id` or its manifest
    (every file's size and crc32c): what a build that resumes the store recomputes."""
    bad = []
    for vid in view_ids:
        g = path / "views" / view_key(vid)
        try:
            attrs = read_group(g)
        except PixelrayError:
            bad.append(vid)
            continue
        manifest = attrs.get("files")
        if attrs.get("view_id") != vid or (manifest is not None and problems(g, manifest, None, checksums=True)):
            bad.append(vid)
    return bad


def set_aside_ortho3(path: Path) -> bool:
    """Move a damaged `ortho3/` group (its manifest fails) into `.damaged/`; True if moved."""
    o3 = path / "ortho3"
    try:
        manifest = read_group(o3).get("files")
        bad = manifest is not None and bool(problems(o3, manifest, None, checksums=True))
    except PixelrayError:
        bad = True
    if bad:
        _move_aside(path, o3)
        _mark_building(path)
    return bad


def repair(rep: Report) -> tuple[list[int], list[str]]:
    """Set the damaged views of `rep` aside (and a damaged ortho3 group, or stray view folders):
    `(view ids moved, other things moved)`. The store's own damage cannot be repaired."""
    if "store" in rep.damage:
        raise PixelrayError(f"{rep.path}: the store's root is damaged ({rep.damage['store'][0]}); it cannot be repaired: rebuild it with --overwrite.")
    with build_lock(rep.path):
        views = set_aside(rep.path, [k for k in rep.damage if isinstance(k, int)])
        others = [k for k in rep.damage if isinstance(k, str) and (rep.path / k).is_dir()]
        for key in others:
            _move_aside(rep.path, rep.path / key)
        if others and not views:
            _mark_building(rep.path)
    return views, others


def remove_damaged(path: Path) -> None:
    """Delete what `repair` set aside (a build calls it once the store is complete again)."""
    shutil.rmtree(path / DAMAGED_DIR, ignore_errors=True)
