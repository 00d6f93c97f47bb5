"""Reading a store with stock zarr-python."""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import zarr

from .. import _core
from ..errors import PixelrayError
from .manifest import DamagedStoreError, check_files, read_group
from .format import FORMAT_NAME, READ_VERSIONS, Quantiser, join_depths, view_path
from .shards import ChunkError, read_arrays


@dataclass(frozen=True)
class View:
    """One view sample: its camera and its PRIs as numpy arrays. A view with `antipode_of`
    (format 3) has no group of its own: it is that view seen from the other side, its image
    mirrored left to right and each ray's spline reversed (`pixelray_core::pri::antipode_ls`)."""

    store: "Store"
    id: int
    level: int  # -1: an on-demand view (`pixelray serve --volume`)
    direction: tuple[float, float, float]
    up: tuple[float, float, float]
    antipode_of: int | None = None

    @property
    def stored_id(self) -> int:
        """The id of the view group that holds this view's data."""
        return self.id if self.antipode_of is None else self.antipode_of

    @property
    def _group(self):
        return self.store._root[view_path(self.stored_id)]

    @cached_property
    def _attrs(self) -> dict:
        """The stored group's attributes, once its `view_id` is checked against its folder."""
        a = read_group(self.store.path / view_path(self.stored_id))
        if a.get("view_id") != self.stored_id:
            raise DamagedStoreError(f"{self.store.path}: {view_path(self.stored_id)} holds the data of view {a.get('view_id')!r}, "
                                    f"not of view {self.stored_id}; run `pixelray verify {self.store.path}`.")
        return a

    def _checked(self, names) -> Path:
        """The stored group's folder, once the files of `names` pass the manifest's cheap check."""
        d = self.store.path / view_path(self.stored_id)
        check_files(d, self._attrs.get("files"), list(names), f"{self.store.path}: view {self.stored_id}", self.store.path)
        return d

    def _array(self, name: str) -> np.ndarray:
        """One of the view's stored arrays, whole ([`read_array`]: chunks decoded in parallel)."""
        return self._arrays(name)[name]

    def _arrays(self, *names: str) -> dict[str, np.ndarray]:
        """Several of the view's stored arrays, their chunks decoded together."""
        d = self._checked(names)
        try:
            return dict(zip(names, read_arrays([d / n for n in names])))
        except ChunkError as e:
            raise DamagedStoreError(f"{self.store.path}: view {self.stored_id} is damaged: {e}; run `pixelray verify {self.store.path}`.") from e

    @property
    def camera(self) -> dict:
        """Direction, up, right, pixel size, depth, centre, radius and image size."""
        c = self.store.camera_params
        right = np.cross(self.direction, self.up)
        return {"direction": self.direction, "up": self.up, "right": tuple(float(v) for v in right), **c}

    def mm(self) -> np.ndarray:
        """MM-PRI `(N, N, 2)` float32 (min, max); NaN where the ray misses the volume."""
        mm = self.store.quant.decode_mm(self._array("mm"))
        return mm if self.antipode_of is None else np.ascontiguousarray(mm[:, ::-1])

    def _list_arrays(self, prefix: str) -> tuple[str, ...]:
        """The stored arrays of one knot list: counts, depth codes (format 5: a byte each, and
        those that do not fit whole, `_t_wide`) and scalar codes."""
        return tuple(f"{prefix}_{x}" for x in ("counts", "t", "s", *(("t_wide",) if self.store.version >= 5 else ())))

    def _depths(self, a: dict[str, np.ndarray], prefix: str) -> np.ndarray:
        """A knot list's depth codes from its stored arrays `a` (`_list_arrays`)."""
        t = a[f"{prefix}_t"]
        if self.store.version < 5:
            return t
        try:
            return join_depths(t, a[f"{prefix}_t_wide"], self.store.quant.t_dtype)
        except ValueError as e:
            raise DamagedStoreError(f"{self.store.path}: view {self.stored_id} is damaged: {prefix}_t: {e}; "
                                    f"run `pixelray verify {self.store.path}`.") from e

    def _spline(self, prefix: str) -> tuple[np.ndarray, np.ndarray]:
        a = self._arrays(*self._list_arrays(prefix))
        counts = a[f"{prefix}_counts"].astype(np.uint32)
        order = _core.tile_order(counts.shape[0], self.store.tile_px)
        in_order = counts.ravel()[order]
        return counts, self.store.quant.decode_knots(self._depths(a, prefix), a[f"{prefix}_s"], in_order)

    @property
    def _layered(self) -> bool:
        """Format 4: the LS-PRI is held in a base and a refinement layer (`ls_*`, `ls_refine_*`)."""
        return self.store.version >= 4

    def ls_base(self) -> tuple[np.ndarray, np.ndarray]:
        """The LS-PRI's base layer (format 4; docs/store-format.md, "Layers"): each spline at
        the build's `base_epsilon`, a subset of its knots; for older formats, the LS-PRI."""
        counts, knots = self._spline("ls")
        if self.antipode_of is None:
            return counts, knots
        return _core.antipode_ls(counts, knots, tile_px=self.store.tile_px, depth=float(self.store.camera_params["depth"]))

    def ls(self) -> tuple[np.ndarray, np.ndarray]:
        """LS-PRI: knot counts `(N, N)` and tile-major knots `(K, 2)` of (t, s)."""
        counts, knots = self._spline("ls")
        if self._layered:
            rc, rk = self._spline("ls_refine")
            order = _core.tile_order(counts.shape[0], self.store.tile_px)
            knots = _core.merge_layers(knots, counts.ravel()[order], rk, rc.ravel()[order])
            counts = counts + rc
        if self.antipode_of is None:
            return counts, knots
        return _core.antipode_ls(counts, knots, tile_px=self.store.tile_px, depth=float(self.store.camera_params["depth"]))

    def rls(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RLS-PRI: counts, knots and a run-start flag per knot (from format 2 on: derived from the LS-PRI)."""
        if self.store.version >= 2:
            c, k, rs = _core.rls_of_ls(*self.ls(), tile_px=self.store.tile_px)
            return c, k, rs.astype(bool, copy=False)
        c, k = self._spline("rls")
        return c, k, self._array("rls_run_start").astype(bool, copy=False)

    def sample(self, *, splines: bool = True) -> "_core.ViewSample":
        """The view's PRIs decoded into the core once (kept on the view), ready to render in
        any mode: a TF edit then only rebuilds tables."""
        key = "_sample_full" if splines else "_sample_mm"
        cached = self.__dict__.get(key) or (self.__dict__.get("_sample_full") if not splines else None)
        if cached is not None:
            return cached
        q = self.store.quant
        kw: dict = {"tile_px": self.store.tile_px, "diameter": float(self.store.camera_params["depth"])}
        if splines:
            # Every array of the view at once (their chunks decode together), the knots
            # decoded from their codes in the core.
            # decoded from their codes in the core. The RLS-PRI is derived from the LS-PRI by the
            # first render that reads it (format 1's stored copy is not read).
            prefixes = ("ls", "ls_refine") if self._layered else ("ls",)
            a = self._arrays("mm", *(n for p in prefixes for n in self._list_arrays(p)))

            def codes(p: str) -> tuple:
                t = self._depths(a, p)
                return a[f"{p}_counts"].astype(np.uint32), t if t.dtype in (np.uint16, np.uint32) else t.astype(np.uint32), a[f"{p}_s"]
            vs = _core.ViewSample.from_codes(q.decode_mm(a["mm"]), ls=codes("ls"), ls_refine=codes("ls_refine") if self._layered else None,
                                             quantum=q.t_quantum, scalar_bits=q.scalar_bits, antipode=self.antipode_of is not None, **kw)
        else:
            vs = _core.ViewSample(self.mm(), levels=1 << q.scalar_bits, **kw)
        object.__setattr__(self, key, vs)
        return vs

    def pixel_knots(self, ix: int, iy: int) -> np.ndarray:
        """The LS-PRI knots `(K, 2)` of one pixel (column ix, row iy), read from its tile alone:
        the tile's counts and its knot range `[ls_tile_offsets[i], ls_tile_offsets[i + 1])`."""
        prefixes = ("ls", "ls_refine") if self._layered else ("ls",)
        self._checked([n for p in prefixes for n in (*self._list_arrays(p), f"{p}_tile_offsets")])
        g = self._group
        n, tp = int(g["ls_counts"].shape[0]), self.store.tile_px
        if not (0 <= ix < n and 0 <= iy < n):
            raise PixelrayError(f"pixel ({ix}, {iy}) is outside the {n}² view")
        if self.antipode_of is not None:
            # The mirror pixel of the stored view, its spline reversed.
            k = self.store.view(self.antipode_of).pixel_knots(n - 1 - ix, iy)[::-1].copy()
            k[:, 0] = np.maximum(np.float32(self.store.camera_params["depth"]) - k[:, 0], 0)
            return k
        x0, y0 = ix // tp * tp, iy // tp * tp
        tile = (iy // tp) * -(-n // tp) + ix // tp

        def tile_lists(prefix: str) -> tuple[np.ndarray, np.ndarray]:
            off = g[f"{prefix}_tile_offsets"][tile:tile + 2]
            lo, hi = (int(v) for v in (off[:, 0] if off.ndim == 2 else off))
            c = g[f"{prefix}_counts"][y0:min(y0 + tp, n), x0:min(x0 + tp, n)].astype(np.uint32)
            a = {f"{prefix}_t": g[f"{prefix}_t"][lo:hi]}
            if off.ndim == 2:
                # Format 5: the tile's codes stored whole are its range of `_t_wide`.
                a[f"{prefix}_t_wide"] = g[f"{prefix}_t_wide"][int(off[0, 1]):int(off[1, 1])]
            return c, self.store.quant.decode_knots(self._depths(a, prefix), g[f"{prefix}_s"][lo:hi], c.ravel())
        counts, knots = tile_lists("ls")
        if self._layered:
            rc, rk = tile_lists("ls_refine")
            knots = _core.merge_layers(knots, counts.ravel(), rk, rc.ravel())
            counts = counts + rc
        p = (iy - y0) * counts.shape[1] + (ix - x0)
        start = int(counts.ravel()[:p].sum())
        return knots[start:start + int(counts.ravel()[p])]

    @property
    def stats(self) -> dict:
        """The stored view group's attributes (`antipode_of` added for a derived view)."""
        a = {k: v for k, v in self._attrs.items() if k != "files"}
        return a if self.antipode_of is None else {**a, "view_id": self.id, "antipode_of": self.antipode_of}

    def stored_bytes(self) -> dict[str, int]:
        """Bytes on disk per array of the group that holds the view (shared with its antipode)."""
        d = self.store.path / view_path(self.stored_id)
        return {p.name: sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) for p in d.iterdir() if p.is_dir()}


class Store:
    def __init__(self, path: Path, root):
        self.path = path
        self._root = root
        meta = dict(root.attrs).get("pixelray")
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise PixelrayError(f"{path}: is a Zarr store but not a pixelray store.")
        if meta.get("format_version") not in READ_VERSIONS:
            raise PixelrayError(f"{path}: store format version {meta.get('format_version')} is not supported "
                                f"(this pixelray reads {', '.join(map(str, READ_VERSIONS))}).")
        self.version = int(meta["format_version"])
        self.meta = meta
        self.quant = Quantiser.from_attrs(meta["quantisation"])
        b = meta["build"]
        self.image_px = int(b["image_px"])
        self.tile_px = int(b["tile_px"])
        present = {int(p.name) for p in (path / "views").iterdir() if p.is_dir() and p.name.isdigit()}
        # A derived antipode (format 3) is present when the view it is derived from is.
        self.views = [View(self, int(v["id"]), int(v["level"]), tuple(v["direction"]), tuple(v["up"]),
                           None if v.get("antipode_of") is None else int(v["antipode_of"]))
                      for v in meta["views"] if int(v.get("antipode_of", v["id"])) in present]
        # On-demand views (listed once written): after the geodesic ones.
        from .writer import read_ondemand

        ondemand = [v for v in read_ondemand(path) if (path / view_path(int(v["id"])) / "zarr.json").exists()]
        self.views += [View(self, int(v["id"]), -1, tuple(v["direction"]), tuple(v["up"])) for v in ondemand if "window" not in v]
        #: Closer samples of regions of views (on demand, `window` [full_px, x0, y0]): not views of
        #: the whole volume, so not among `views` (nor warped to other cameras).
        self.regions = {int(v["id"]): (View(self, int(v["id"]), -1, tuple(v["direction"]), tuple(v["up"])), tuple(v["window"]))
                        for v in ondemand if "window" in v}

    @property
    def complete(self) -> bool:
        return self.meta.get("status") == "complete"

    @property
    def volume(self) -> dict:
        return self.meta["volume"]

    @property
    def build_params(self) -> dict:
        return self.meta["build"]

    @cached_property
    def camera_params(self) -> dict:
        v = self.meta["volume"]
        ext = [(d - 1) * s for d, s in zip(v["dims"], v["spacing"])]
        radius = 0.5 * float(np.linalg.norm(ext))
        return {"pixel_size": 2 * radius / self.image_px, "depth": 2 * radius, "center": tuple(0.5 * e for e in ext), "radius": radius, "image_px": self.image_px}

    @property
    def has_ortho3(self) -> bool:
        return (self.path / "ortho3" / "zarr.json").exists()

    def ortho3_arrays(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The three orthogonal LS-PRIs: `[(counts (rows, cols) uint32, knots (K, 2) float32)]`
        for the x, y and z axes, `t` in world units along the axis."""
        if not self.has_ortho3:
            raise PixelrayError(f"{self.path}: has no orthogonal LS-PRIs; build it with --ortho3.")
        o3 = self.path / "ortho3"
        check_files(o3, read_group(o3).get("files"), ["x", "y", "z"], f"{self.path}: the orthogonal LS-PRIs", self.path)
        out = []
        for name in "xyz":
            g = self._root[f"ortho3/{name}"]
            counts = g["counts"][...].astype(np.uint32)
            q = Quantiser(self.quant.scalar_bits, float(g.attrs["t_unit"]), g["t"].dtype.str)
            out.append((counts, q.decode_knots(g["t"][...], g["s"][...], counts.ravel())))
        return out

    @cached_property
    def ortho3(self) -> "_core.Ortho3":
        """The three orthogonal LS-PRIs in the core, ready to render any view."""
        v = self.meta["volume"]
        return _core.Ortho3(v["dims"], v["spacing"], self.ortho3_arrays())

    def view(self, view_id: int) -> View:
        for v in self.views:
            if v.id == view_id:
                return v
        if view_id in self.regions:
            return self.regions[view_id][0]
        ids = [v.id for v in self.views]
        raise PixelrayError(f"{self.path}: has no view {view_id} (views {min(ids)}..{max(ids)})." if ids else f"{self.path}: has no views yet.")

    def __repr__(self) -> str:
        return f"<Store {self.path} {len(self.views)} views {self.image_px}px {self.meta.get('status')}>"


def open_store(path: str | os.PathLike) -> Store:
    p = Path(path)
    if not (p / "zarr.json").exists():
        raise PixelrayError(f"{p}: not a store (no zarr.json).")
    try:
        root = zarr.open_group(str(p), mode="r")
    except Exception as e:  # noqa: BLE001 - any unreadable store is the same user error
        raise PixelrayError(f"{p}: cannot be opened as a Zarr store ({e}).") from e
    return Store(p, root)
