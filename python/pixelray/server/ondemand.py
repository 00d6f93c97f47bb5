"""View samples computed on demand near a user's view (seed Fig. 8a; docs/server.md).

`OnDemand` holds one store and its source volume. A request names a direction (and optionally
an up vector); the view sample is cast with the store's own build settings, by the same brick
graph as `pixelray build` (`precompute/build.py`), and written into the store's `ondemand/`
group in the same format: atomically, immutable once written, and listed in
`ondemand/zarr.json` so that every client can reuse it.

The queue: each client has at most one request waiting (a newer one drops the older, which is
stale: the user has moved on), at most `max_inflight` views are computed at once, and the next
one taken is the (newest, so only) waiting request of the client served longest ago. A direction within
`reuse_deg` of a view the store already has, or of one being computed, is answered with that
view. The bricks of the volume are kept in memory (normalised, as the cast reads them) up to
`cache_bytes`, so a request reads the source only for the bricks not held.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from .._vector import unit_vector
from ..errors import PixelrayError
from ..precompute.build import (BrickRequest, BuildRequest, ViewSpec, _brick_volume, _cast_parts, _graph, _SOURCES, base_epsilon_for, brick_boxes,
                                 part_quant)
from ..precompute.quality import neighbour_epsilon
from ..store.format import ONDEMAND_BASE
from ..store.writer import StoreWriter, read_ondemand, read_source
from ..volume_io import VolumeSource, open_volume

#: Most requests waiting at once (one per client); more get "busy".
MAX_QUEUED = 64
#: Jobs remembered after they end (their status stays readable for a while).
KEEP_ENDED = 256


@dataclass
class Job:
    id: int
    client: str
    direction: tuple[float, float, float]
    up: tuple[float, float, float]
    submitted: float
    status: str = "queued"  # queued, running, done, dropped, failed
    #: A closer sample of a region of the view: `(full_px, x0, y0)` (`ViewSpec.window`).
    window: tuple[int, int, int] | None = None
    view: dict | None = None
    error: str | None = None
    started: float | None = None
    finished: float | None = None
    waiters: set = field(default_factory=set)

    def public(self, position: int | None = None) -> dict:
        out: dict[str, Any] = {"job": self.id, "status": self.status, "direction": list(self.direction)}
        if self.window is not None:
            out["window"] = list(self.window)
        if position is not None:
            out["position"] = position
        if self.view is not None:
            out["view"] = self.view
        if self.error:
            out["error"] = self.error
        if self.finished is not None and self.started is not None:
            out["compute_seconds"] = round(self.finished - self.started, 3)
        return out


class RequestError(PixelrayError):
    """A request the server refuses (HTTP 400)."""


class Busy(PixelrayError):
    """The queue is full (HTTP 503)."""


def _unit(v: Any, what: str) -> tuple[float, float, float]:
    try:
        return tuple(float(c) for c in unit_vector(v, what))  # type: ignore[return-value]
    except PixelrayError as e:
        raise RequestError(str(e)) from None


class _BrickCache:
    """Normalised bricks as core volumes, least recently used dropped beyond `budget` bytes."""

    def __init__(self, budget: int):
        self.budget = int(budget)
        self.held: OrderedDict[Any, tuple[Any, int]] = OrderedDict()
        self.bytes = 0
        self.bytes_read = 0
        self.lock = threading.Lock()

    def get(self, req: BrickRequest):
        key = req.box
        with self.lock:
            hit = self.held.get(key)
            if hit is not None:
                self.held.move_to_end(key)
                return hit[0]
        vol, stats = _brick_volume(req)
        b = req.box
        size = 4 * (b.z1 - b.z0) * (b.y1 - b.y0) * (b.x1 - b.x0)
        with self.lock:
            self.bytes_read += stats["bytes_read"]
            if size <= self.budget and key not in self.held:
                self.held[key] = (vol, size)
                self.bytes += size
                while self.bytes > self.budget:
                    _, (_, s) = self.held.popitem(last=False)
                    self.bytes -= s
        return vol


class OnDemand:
    """On-demand view samples of the store at `store`, cast from `source` (a path, opened as the
    store's build opened it, or an open `VolumeSource` that matches the store)."""

    def __init__(self, store: str | Path, source: VolumeSource | str | Path | None = None, *, threads: int | None = None,
                 max_inflight: int = 2, cache_bytes: int | None = None, reuse_deg: float = 0.5, start: bool = True):
        import zarr

        self.path = Path(store)
        meta = zarr.open_group(str(self.path), mode="r").attrs.asdict()["pixelray"]
        self.meta = meta
        vol, b = meta["volume"], meta["build"]
        fields = {k: b[k] for k in BuildRequest.__dataclass_fields__ if k in b}
        self.req = BuildRequest(**fields)
        rec = read_source(self.path) or {}
        if source is None:
            source = rec.get("path")
            if not source:
                raise PixelrayError(f"{self.path}: the store does not record its source volume; give it with --volume PATH.")
        if isinstance(source, (str, Path)):
            opts = {k: tuple(v) if isinstance(v, list) else v for k, v in (rec.get("open") or {}).items()}
            opts["value_range"] = tuple(vol["value_range"])
            try:
                source = open_volume(source, **opts)
            except TypeError as e:
                raise PixelrayError(f"{self.path}: the recorded way to open its source is not understood ({e}).") from e
        self.src = source
        shape = tuple(int(v) for v in source.shape)
        dims = [shape[2], shape[1], shape[0]]
        spacing = [float(s) for s in source.spacing]
        if dims != list(vol["dims"]) or not np.allclose(spacing, vol["spacing"], rtol=1e-9, atol=0) or source.dtype.name != vol["dtype"]:
            raise PixelrayError(f"{source.path}: does not match the store {self.path.name} (volume dims {dims}, spacing {spacing}, "
                                f"{source.dtype.name}; the store was built from dims {vol['dims']}, spacing {vol['spacing']}, {vol['dtype']}).")
        self.shape, self.dims, self.spacing = shape, dims, tuple(spacing)
        self.value_range = (float(vol["value_range"][0]), float(vol["value_range"][1]))
        self.image_px = int(b["image_px"])
        self.reuse_cos = math.cos(math.radians(reuse_deg))
        self.max_inflight = max(1, int(max_inflight))
        self.key = f"ondemand:{self.path.resolve()}"
        _SOURCES[self.key] = source
        self.open_args = (source.path, tuple(sorted(getattr(source, "open_kwargs", {}).items())))
        self.boxes = brick_boxes(shape, self.req.brick)
        if cache_bytes is None:
            try:
                cache_bytes = int(0.25 * _physical_memory())
            except (ValueError, OSError, AttributeError):
                cache_bytes = 1 << 30
        self.cache = _BrickCache(cache_bytes)
        self.pool = ThreadPoolExecutor(max_workers=int(threads) if threads else None, thread_name_prefix="pixelray-cast")
        self.runners = ThreadPoolExecutor(max_workers=self.max_inflight, thread_name_prefix="pixelray-ondemand")
        self.writer = StoreWriter.reopen(self.path)
        self.lock = threading.Condition()
        self.jobs: OrderedDict[int, Job] = OrderedDict()
        self.queued: dict[str, Job] = {}
        self.running: dict[int, Job] = {}
        self.served_at: dict[str, float] = {}
        self.ids = itertools.count(1)
        self.started = start
        self.closed = False

    # -- views the store has --------------------------------------------------------------
    def views(self) -> list[dict]:
        """The store's on-demand views (as listed)."""
        return read_ondemand(self.path)

    def _known(self, d: tuple[float, float, float], window: tuple[int, int, int] | None = None) -> dict | None:
        """A written view (geodesic or on demand) within `reuse_deg` of direction `d` (of the
        same `window`: a region's sample answers only a request for that region)."""
        best, bc = None, self.reuse_cos
        if window is not None:
            for v in self.views():
                if tuple(v.get("window", ())) == window and float(np.dot(v["direction"], d)) >= bc:
                    best, bc = v, float(np.dot(v["direction"], d))
            return best
        present = self.writer.done_views()
        for v in self.meta["views"]:
            # A derived antipode (format 3) is written when the view it is derived from is.
            if int(v.get("antipode_of", v["id"])) in present:
                c = float(np.dot(v["direction"], d))
                if c >= bc:
                    best, bc = {**v}, c
        for v in self.views():
            c = float(np.dot(v["direction"], d))
            if c >= bc and "window" not in v:
                best, bc = v, c
        return best

    def _window(self, window: Any) -> tuple[int, int, int] | None:
        """A request's `window` [full_px, x0, y0], checked: a region of the view at `full_px`
        (more than the store's `image_px`, at most 16384) that holds `image_px` pixels."""
        if window is None:
            return None
        n = self.image_px
        if not (isinstance(window, (list, tuple)) and len(window) == 3 and all(isinstance(c, int) and not isinstance(c, bool) for c in window)):
            raise RequestError(f"window {window!r} must be [full_px, x0, y0]: whole numbers.")
        full, x0, y0 = window
        if not (n < full <= 16384):
            raise RequestError(f"window: full_px {full} must be above this store's {n} px (a closer sample) and at most 16384.")
        if not (0 <= x0 <= full - n and 0 <= y0 <= full - n):
            raise RequestError(f"window: ({x0}, {y0}) must be 0..{full - n}, so that its {n} px lie inside the view at {full} px.")
        return (full, x0, y0)

    # -- the queue --------------------------------------------------------------------------
    def submit(self, direction: Any, up: Any = None, image_px: Any = None, client: str = "anonymous", window: Any = None) -> dict:
        """Queue a view sample at `direction` (with `window` [full_px, x0, y0]: a closer sample of
        that region of the view, its pixels of the view at `full_px` pixels); returns the job's
        public state."""
        d = _unit(direction, "direction")
        win = self._window(window)
        if image_px is not None:
            if isinstance(image_px, bool) or not isinstance(image_px, int) or image_px != self.image_px:
                raise RequestError(f"image_px {image_px!r}: this store's view samples are {self.image_px} px, and so are its on-demand ones.")
        if up is not None:
            u = _unit(up, "up")
            if abs(float(np.dot(u, d))) > 0.999:
                raise RequestError("up must not be parallel to the direction.")
        try:
            cam = _core.camera(self.dims, list(self.spacing), list(d), None if up is None else list(u), self.image_px)
        except ValueError as e:
            raise RequestError(f"no camera for direction {list(d)!r}: {e}.") from None
        up_t = tuple(float(c) for c in cam["up"])
        client = str(client)[:64] or "anonymous"
        with self.lock:
            if self.closed:
                raise Busy("the server is stopping.")
            known = self._known(d, win)
            if known is not None:
                job = Job(next(self.ids), client, d, up_t, time.time(), status="done", view=known, finished=time.time(), window=win)
                self._remember(job)
                return job.public()
            for j in [*self.running.values(), *self.queued.values()]:
                if j.window == win and float(np.dot(j.direction, d)) >= self.reuse_cos:
                    j.waiters.add(client)
                    return j.public(self._position(j))
            old = self.queued.pop(client, None)
            if old is not None:
                # The client has moved on: its waiting request is stale, unless another client
                # (with nothing else waiting) asked for the same view.
                heir = next((c for c in sorted(old.waiters - {client}) if c not in self.queued), None)
                old.waiters.discard(client)
                if heir is not None:
                    old.client = heir
                    self.queued[heir] = old
                else:
                    old.status, old.error, old.finished = "dropped", "a newer request of the same client replaced it", time.time()
            if len(self.queued) >= MAX_QUEUED:
                raise Busy(f"{len(self.queued)} requests are waiting; try again in a moment.")
            job = Job(next(self.ids), client, d, up_t, time.time(), window=win)
            job.waiters.add(client)
            self.queued[client] = job
            self._remember(job)
            self._dispatch()
            return job.public(self._position(job))

    def status(self, job_id: int) -> dict | None:
        with self.lock:
            j = self.jobs.get(job_id)
            return None if j is None else j.public(self._position(j) if j.status == "queued" else None)

    def _remember(self, job: Job) -> None:
        self.jobs[job.id] = job
        while len(self.jobs) > KEEP_ENDED:
            oldest = next(iter(self.jobs.values()))
            if oldest.status in ("queued", "running"):
                break
            self.jobs.popitem(last=False)

    def _order(self) -> list[Job]:
        """Queued jobs (one per client, its newest) in the order they will run: the client served
        longest ago first, then the one waiting longest."""
        return sorted(self.queued.values(), key=lambda j: (self.served_at.get(j.client, 0.0), j.submitted))

    def _position(self, job: Job) -> int:
        """Views ahead of `job`: those computing, and those queued before it (0 while it runs)."""
        if job.status != "queued":
            return 0
        order = self._order()
        return len(self.running) + (order.index(job) if job in order else 0)

    def start(self) -> None:
        with self.lock:
            self.started = True
            self._dispatch()

    def _dispatch(self) -> None:
        # Called with the lock held.
        if not self.started:
            return
        while len(self.running) < self.max_inflight and self.queued:
            job = self._order()[0]
            del self.queued[job.client]
            job.status, job.started = "running", time.time()
            self.served_at[job.client] = job.started
            self.running[job.id] = job
            self.runners.submit(self._run, job)

    def _run(self, job: Job) -> None:
        try:
            view = self.compute(job.direction, job.up, job.window)
            status, err = "done", None
        except Exception as e:  # noqa: BLE001 - reported to the client; the server goes on
            view, status, err = None, "failed", f"{type(e).__name__}: {e}"
        with self.lock:
            job.status, job.view, job.error, job.finished = status, view, err, time.time()
            self.running.pop(job.id, None)
            self.lock.notify_all()
            self._dispatch()

    def wait(self, job_id: int, timeout: float = 60.0) -> dict:
        """Block until job `job_id` ends (tests, benchmarks)."""
        end = time.monotonic() + timeout
        with self.lock:
            while True:
                j = self.jobs[job_id]
                if j.status not in ("queued", "running"):
                    return j.public()
                left = end - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"job {job_id} is still {j.status}")
                self.lock.wait(left)

    # -- the computation ----------------------------------------------------------------------
    def compute(self, direction, up, window=None) -> dict:
        """Cast, merge and write one view sample (of the region `window`, where given); returns
        its listing entry."""
        import dask.threaded

        vid, slot = self.writer.add_ondemand(direction, up, window)
        try:
            # The camera as listed (rounded as a build rounds its views), so that the view equals
            # a build's of that direction.
            spec = ViewSpec(vid, tuple(slot.entry["direction"]), tuple(slot.entry["up"]), None if window is None else tuple(window),
                            *self.epsilon_for(slot.entry["direction"]))
            bricks = [BrickRequest(self.key, self.open_args, b, self.shape, self.spacing, self.value_range, (spec,), self.req, False,
                                   part_quant(self.req, self.meta["quantisation"]))
                      for b in self.boxes]
            dsk, keys = _graph(bricks, [spec], self.writer, self.req, self.shape, self.spacing, local=True, cast=self._cast)
            dask.threaded.get(dsk, keys, pool=self.pool)
            if not (self.path / "ondemand" / f"{vid - ONDEMAND_BASE:06d}" / "zarr.json").exists():
                raise RuntimeError(f"view {vid} was not written")
        except BaseException:
            slot.release()
            raise
        return slot.commit()

    def epsilon_for(self, direction) -> tuple[float | None, float | None]:
        """The ε and base layer ε of an on-demand view in `direction` (`ViewSpec`'s; None: the
        store's). Where the quality target chose ε view by view, the smallest of the stored
        views' around it (`quality.neighbour_epsilon`), and its base layer's as the build
        derives it, unless the build was given one."""
        b = self.meta["build"]
        spacing = b.get("angular_spacing_deg") or []
        level = int(b.get("level", 0))
        if level >= len(spacing):
            return None, None
        e = neighbour_epsilon(direction, self.meta["views"], b.get("calibration"), float(spacing[level][2]))
        if e is None or e == self.req.epsilon:
            return None, None
        derived = b.get("base_epsilon") == base_epsilon_for(self.req.epsilon)
        return e, base_epsilon_for(e) if derived else None

    def _cast(self, req: BrickRequest) -> dict:
        # Parts stay in this process for one view: unpacked, as the merge takes them.
        return {"bytes_read": 0, "parts": _cast_parts(self.cache.get(req), req, pack=False)}

    def warm(self) -> None:
        """Read the bricks into the cache (in the background at start), within its budget."""
        def one(box):
            if self.closed or self.cache.bytes >= self.cache.budget:
                return
            self.cache.get(BrickRequest(self.key, self.open_args, box, self.shape, self.spacing, self.value_range, (), self.req, False))

        for _ in self.pool.map(one, self.boxes):
            pass

    def close(self) -> None:
        with self.lock:
            self.closed = True
            for j in self.queued.values():
                j.status, j.error = "dropped", "the server stopped"
            self.queued.clear()
        self.runners.shutdown(wait=True, cancel_futures=True)
        self.pool.shutdown(wait=True)
        _SOURCES.pop(self.key, None)


def _physical_memory() -> int:
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
