"""`build`: cast every view sample of a geodesic level and write the store.

Work is sent to Dask as frozen, picklable `ViewRequest`s, one task per view; each task casts
its view in the Rust core (parallel over tiles, GIL released) and writes it atomically. The
default scheduler is local threads; `scheduler=` takes any Dask scheduler, e.g. a
`distributed.Client` (workers reopen the volume from its path, so they need the same files).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import dask
import numpy as np
from dask.callbacks import Callback

from .. import _core
from ..errors import PixelrayError
from ..store.format import Quantiser
from ..store.writer import StoreWriter
from ..volume_io import VolumeSource, load_normalised, open_volume

SAMPLINGS = ("uniform", "faces")
SIMPLIFIERS = ("bottom_up", "bottom_up_ordered", "lokovic_veach", "srivastava", "colinear", "min_knots")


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


@dataclass(frozen=True)
class ViewRequest:
    """One Dask task: cast view `view_id` and write it into `store`."""

    store: str
    volume_key: str
    volume_open: tuple  # (path, kwargs items) to reopen the volume on a remote worker
    view_id: int
    direction: tuple[float, float, float]
    up: tuple[float, float, float]
    build: BuildRequest


# Normalised volumes held by this process, by key (a remote worker fills it on first use).
_VOLUMES: dict[str, Any] = {}
_VOLUMES_LOCK = threading.Lock()


def _core_volume(req: ViewRequest):
    with _VOLUMES_LOCK:
        vol = _VOLUMES.get(req.volume_key)
        if vol is None:
            path, kwargs = req.volume_open
            src = open_volume(path, **dict(kwargs))
            vol = _core.Volume(load_normalised(src), src.spacing)
            _VOLUMES[req.volume_key] = vol
        return vol


def _run_view(req: ViewRequest, writer: StoreWriter | None = None) -> tuple[int, int, int]:
    vol = _core_volume(req)
    b = req.build
    pri = _core.cast_view(vol, list(req.direction), list(req.up), image_px=b.image_px, sampling=b.sampling, step_vox=b.step_vox,
                          simplifier=b.simplifier, epsilon=b.epsilon, tile_px=b.tile_px, peaks=b.peaks, pin_extrema=b.peaks, exact_mm=b.exact_mm)
    w = writer or StoreWriter.reopen(req.store)
    sizes = w.write_view(req.view_id, pri)
    return req.view_id, b.image_px * b.image_px, int(sum(sizes.values()))


def _histogram(data: np.ndarray) -> list[int]:
    h, _ = np.histogram(data, bins=256, range=(0.0, 1.0))
    return [int(v) for v in h]


def build(
    source: VolumeSource | str | os.PathLike,
    *,
    out: str | os.PathLike,
    level: int = 2,
    image_px: int = 512,
    epsilon: float = 0.005,
    sampling: str = "uniform",
    step_vox: float = 0.5,
    simplifier: str = "lokovic_veach",
    tile_px: int = 64,
    base: str = "icosahedron",
    scalar_bits: int | None = None,
    overwrite: bool = False,
    scheduler: Any = None,
    progress: bool = True,
    ortho3: bool = False,
    peaks: bool = True,
    exact_mm: bool = False,
) -> Path:
    """Build (or resume) the store `out` for every view sample of geodesic `level`; with
    `ortho3`, also the three orthogonal LS-PRIs along the volume axes (seed ch. 9). With
    `peaks` (default), each ray also gets a knot at the true peak of the trilinear field next
    to each local maximum of its samples that rises more than `epsilon / 2` above it, and the
    simplifier keeps the ray's significant extrema (swings of at least `2 * epsilon`) at their
    exact values. The MM-PRI holds each ray's knots' min and max; with `exact_mm`, the exact
    extrema of the trilinear field along the ray instead (a fifth to a third more cast time).

    Returns the store path. Raises `PixelrayError` for bad parameters or an incompatible
    existing store.
    """
    req = BuildRequest(int(level), int(image_px), float(epsilon), str(sampling), float(step_vox), str(simplifier), int(tile_px), str(base), bool(ortho3), bool(peaks), bool(exact_mm))
    req.validate()
    src = open_volume(source) if isinstance(source, (str, os.PathLike)) else source
    if scalar_bits is None:
        scalar_bits = 8 if src.dtype.itemsize == 1 and src.dtype.kind in "ui" else 16
    if scalar_bits not in (8, 16):
        raise PixelrayError(f"scalar bits {scalar_bits} must be 8 or 16.")
    lo, hi = src.value_range
    data = load_normalised(src, (lo, hi))
    try:
        vol = _core.Volume(data, src.spacing)
    except ValueError as e:
        raise PixelrayError(f"{src.path}: {e}.") from e
    dims = [int(src.shape[2]), int(src.shape[1]), int(src.shape[0])]
    dirs, levels, spacing_deg = _core.view_sphere(req.base, req.level)
    views = []
    for i, (v, lv) in enumerate(zip(dirs, levels)):
        d = [-float(c) for c in v]
        cam = vol.camera(d, None, req.image_px)
        views.append({"id": i, "level": int(lv), "direction": [round(c, 12) for c in cam["direction"]], "up": [round(c, 12) for c in cam["up"]]})
    h = req.step_vox * min(src.spacing) if req.sampling == "uniform" else min(src.spacing)
    t_quantum = h / 8 if req.sampling == "uniform" else h / 64
    depth = 2 * vol.camera([0.0, 0.0, 1.0], None, req.image_px)["radius"]
    t_dtype = "<u2" if depth / t_quantum < 65000 else "<u4"
    meta = {
        "volume": {"source": Path(src.path).name, "dims": dims, "spacing": [float(s) for s in src.spacing], "dtype": src.dtype.name,
                   "value_range": [float(lo), float(hi)], "histogram": _histogram(data)},
        "build": {**asdict(req), "angular_spacing_deg": [list(s) for s in spacing_deg]},
        "quantisation": Quantiser(scalar_bits, t_quantum, t_dtype).to_attrs(),
        "views": views,
    }
    writer = StoreWriter(out, meta=meta, overwrite=overwrite)
    done = writer.done_views()
    key = f"{os.path.abspath(src.path)}:{id(src)}"
    _VOLUMES[key] = vol
    open_args = (src.path, tuple(sorted(getattr(src, "open_kwargs", {}).items())))
    todo = [ViewRequest(str(writer.path), key, open_args, v["id"], tuple(v["direction"]), tuple(v["up"]), req) for v in views if v["id"] not in done]
    t0 = time.perf_counter()
    try:
        _compute(todo, writer, len(views), len(done), req.image_px, progress, scheduler)
    except BaseException:
        writer.close()
        raise
    finally:
        _VOLUMES.pop(key, None)
    extra = {}
    if req.ortho3:
        try:
            if not writer.has_ortho3():
                _build_ortho3(vol, writer, req, progress)
        except BaseException:
            writer.close()
            raise
        extra["ortho3_bytes"] = int(sum(f.stat().st_size for f in (writer.path / "ortho3").rglob("*") if f.is_file()))
    seconds = time.perf_counter() - t0
    total = sum(f.stat().st_size for f in (writer.path / "views").rglob("*") if f.is_file())
    writer.finalize({"views": len(views), "stored_bytes": int(total), "bytes_per_view": int(total / max(1, len(views))),
                     "last_build_seconds": round(seconds, 3), **extra})
    return writer.path


def _build_ortho3(vol, writer: StoreWriter, req: BuildRequest, progress: bool) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("[bold]orthogonal LS-PRIs"), BarColumn(), TimeElapsedColumn(), disable=not progress, transient=False) as bar:
        task = bar.add_task("ortho3", total=2)
        o3 = _core.Ortho3.build(vol, simplifier=req.simplifier, epsilon=req.epsilon)
        bar.update(task, advance=1)
        writer.write_ortho3(o3.axes(), simplifier=req.simplifier, epsilon=req.epsilon)
        bar.update(task, advance=1)


class _ProgressCallback(Callback):
    def __init__(self, on_done):
        super().__init__()
        self._on_done = on_done

    def _posttask(self, key, result, dsk, state, worker_id):
        if isinstance(result, tuple) and len(result) == 3:
            self._on_done(result)


def _compute(todo, writer, n_views, n_done, image_px, progress, scheduler):
    if not todo:
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("[bold]building views"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
               TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn()]
    t0 = time.perf_counter()
    rays = [0]
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task("build", total=n_views, completed=n_done, rate="")

        def on_done(result):
            rays[0] += result[1]
            dt = max(1e-9, time.perf_counter() - t0)
            bar.update(task, advance=1, rate=f"{rays[0] / dt / 1e6:.2f} Mrays/s")

        if scheduler is None:
            tasks = [dask.delayed(_run_view, pure=False)(r, writer) for r in todo]
            with _ProgressCallback(on_done):
                dask.compute(*tasks, scheduler="threads", num_workers=2)
        elif hasattr(scheduler, "submit"):
            # A distributed.Client: workers reopen the volume and the store by path.
            from distributed import as_completed

            futures = [scheduler.submit(_run_view, r, None, pure=False) for r in todo]
            for fut in as_completed(futures):
                on_done(fut.result())
        else:
            tasks = [dask.delayed(_run_view, pure=False)(r, None) for r in todo]
            with _ProgressCallback(on_done):
                dask.compute(*tasks, scheduler=scheduler)
